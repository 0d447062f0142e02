// Replay pipeline: producer thread -> moodycamel SPSC queue -> estimator thread -> NMEA.
#include "daemon/replay_pipeline.h"

#include <readerwriterqueue/readerwriterqueue.h>

#include <chrono>
#include <thread>

#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "drivers/nmea/nmea_writer.h"

namespace canyon {
namespace {

std::int64_t mono_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

}  // namespace

Result<bool> run_replay(const ReplayOptions& options, EstimatorStage* stage, std::FILE* out,
                        PipelineCounters* counters, void (*on_first_epoch)(void*), void* user) {
  auto nav = load_nav_files(options.nav_paths);
  if (!nav) return nav.error();
  const EphemerisStore ephemerides(std::move(nav).value());
  auto obs_text = read_file(options.obs_path);
  if (!obs_text) return obs_text.error();
  auto reader = RinexObsReader::open(*obs_text, options.obs_path);
  if (!reader) return reader.error();

  // Epoch slots are preallocated; the queue carries slot indices, so the estimator's hot path
  // never allocates for the epoch itself.
  const std::size_t slots = options.queue_capacity + 2;
  std::vector<ObsEpoch> pool(slots);
  for (auto& e : pool) e.sats.reserve(64);
  moodycamel::ReaderWriterQueue<std::size_t> full(options.queue_capacity);
  moodycamel::ReaderWriterQueue<std::size_t> free_slots(slots);
  for (std::size_t i = 0; i < slots; ++i) free_slots.try_enqueue(i);
  std::atomic<bool> producer_done{false};
  Error producer_error;
  std::atomic<bool> producer_failed{false};

  std::thread producer([&] {
    const std::int64_t t0_mono = mono_ns();
    bool have_t0 = false;
    GnssTime t0_gnss;
    ObsEpoch scratch;
    for (;;) {
      std::size_t slot = 0;
      bool have_slot = free_slots.try_dequeue(slot);
      // As fast as possible is a batch replay: wait for the estimator instead of dropping. In
      // real time the producer behaves like a live driver: it never blocks, it drops and counts.
      while (!have_slot && options.speed == 0.0) {
        std::this_thread::sleep_for(std::chrono::microseconds(100));
        have_slot = free_slots.try_dequeue(slot);
      }
      ObsEpoch* target = have_slot ? &pool[slot] : &scratch;
      auto more = reader->next(target);
      if (!more) {
        producer_error = more.error();
        producer_failed = true;
        break;
      }
      if (!*more) {
        if (target != &scratch) free_slots.try_enqueue(slot);
        break;
      }
      counters->epochs_read.fetch_add(1);
      if (options.speed > 0.0) {
        if (!have_t0) {
          t0_gnss = target->t;
          have_t0 = true;
        }
        const auto due =
            t0_mono + static_cast<std::int64_t>((target->t - t0_gnss) * 1e9 / options.speed);
        const std::int64_t wait = due - mono_ns();
        if (wait > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
      }
      bool queued = target != &scratch && full.try_enqueue(slot);
      while (!queued && target != &scratch && options.speed == 0.0) {
        std::this_thread::sleep_for(std::chrono::microseconds(100));
        queued = full.try_enqueue(slot);
      }
      if (!queued) {
        counters->epochs_dropped.fetch_add(1);
        if (target != &scratch) free_slots.try_enqueue(slot);
        continue;
      }
    }
    producer_done = true;
  });

  PositionSolution sol;
  sol.sats.reserve(64);
  bool first = true;
  for (;;) {
    std::size_t slot = 0;
    if (!full.try_dequeue(slot)) {
      if (producer_done.load() && full.size_approx() == 0) break;
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      continue;
    }
    const std::int64_t start = mono_ns();
    EpochContext ctx;
    ctx.rover = &pool[slot];
    ctx.ephemerides = &ephemerides;
    stage->process(ctx, &sol);
    const std::int64_t took = mono_ns() - start;
    if (took > counters->max_processing_ns.load()) counters->max_processing_ns = took;
    counters->epochs_processed.fetch_add(1);
    if (sol.status == SolutionStatus::kOk) {
      counters->solutions.fetch_add(1);
      const std::string nmea = format_nmea_epoch(sol);
      std::fwrite(nmea.data(), 1, nmea.size(), out);
    } else {
      counters->no_solution.fetch_add(1);
      const std::string body = "PCNYN," + std::to_string(pool[slot].t.week()) + "," +
                               std::to_string(pool[slot].t.tow_s()) + ",NOFIX," +
                               std::string(to_string(sol.status));
      const std::string line = nmea_sentence(body);
      std::fwrite(line.data(), 1, line.size(), out);
    }
    free_slots.try_enqueue(slot);
    if (first) {
      first = false;
      if (on_first_epoch != nullptr) on_first_epoch(user);
    }
  }
  producer.join();
  std::fflush(out);
  if (producer_failed) return producer_error;
  return true;
}

}  // namespace canyon
