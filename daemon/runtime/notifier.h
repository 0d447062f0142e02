// A wake-up between two threads that loses no signal and builds no count while nobody waits.
#pragma once

#include <readerwriterqueue/atomicops.h>

#include <atomic>
#include <cstdint>

namespace canyon::runtime {

// The waiter announces itself before it re-checks its condition, the notifier signals only an
// announced waiter (both sequentially consistent, so one of them sees the other).
class Notifier {
 public:
  void notify() {
    if (waiting_.load(std::memory_order_seq_cst)) sem_.signal();
  }
  template <typename Pred>
  void wait(Pred ready, std::int64_t timeout_us) {
    waiting_.store(true, std::memory_order_seq_cst);
    if (!ready()) sem_.wait(timeout_us);
    waiting_.store(false, std::memory_order_seq_cst);
  }

 private:
  moodycamel::spsc_sema::LightweightSemaphore sem_;
  std::atomic<bool> waiting_{false};
};

}  // namespace canyon::runtime
