// Heap allocations counted per thread role for the daemon tests that check the hot path: only
// operator new calls on a thread whose hook set its flag (the estimator thread, or a provider's
// worker thread), between start-up and exit, are counted. Pass estimator_hook / worker_hook to
// the runtime's thread hooks. Include in exactly one translation unit of the test executable, in
// place of allocation_hook.h.
#pragma once

#include <atomic>
#include <cstdint>

namespace {
thread_local int g_count_here = 0;  // 0: not counted, 1: estimator, 2: worker
std::atomic<std::uint64_t> g_estimator_allocations{0};
std::atomic<std::uint64_t> g_worker_allocations{0};
void estimator_hook(bool entering) { g_count_here = entering ? 1 : 0; }
void worker_hook(bool entering) { g_count_here = entering ? 2 : 0; }
}  // namespace

void count_allocation() {
  if (g_count_here == 1) g_estimator_allocations.fetch_add(1, std::memory_order_relaxed);
  if (g_count_here == 2) g_worker_allocations.fetch_add(1, std::memory_order_relaxed);
}

#include "allocation_hook.h"
