// The runtime with scripted sources: fixed latency and late inputs, drops without blocking,
// GNSS outage / hold / no-solution reasons, clock jumps, and a live UDP source that goes silent,
// carries garbage and comes back.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <pthread.h>
#include <sched.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/estimator/snapshot_stage.h"
#include "daemon/runtime/runtime.h"
#include "drivers/io/udp_source.h"
#include "test_data.h"

namespace canyon::runtime {
namespace {

constexpr std::int64_t kS = 1'000'000'000;
constexpr std::int64_t kMs = 1'000'000;

// Runs a script on its own thread; the script pushes into the channel, the worker ends it.
class ScriptWorker final : public SourceWorker {
 public:
  using Script = std::function<void(SourceChannel*, ReplayClock*)>;
  ScriptWorker(SourceChannel* ch, ReplayClock* clock, Script script)
      : ch_(ch), clock_(clock), script_(std::move(script)) {}
  Result<bool> prepare() override { return true; }
  void run() override {
    script_(ch_, clock_);
    ch_->end();
  }
  std::string describe() const override { return "script:" + ch_->name(); }
  SourceChannel* channel() override { return ch_; }

 private:
  SourceChannel* ch_;
  ReplayClock* clock_;
  Script script_;
};

ObsEpoch epoch_at(std::int64_t t_ns) {
  ObsEpoch e;
  e.t = GnssTime{t_ns};
  return e;
}

// A stage whose fix moves east at 10 m/s from a point in Hong Kong; it fails on listed epochs.
class FakeStage final : public SnapshotStage {
 public:
  explicit FakeStage(std::vector<std::int64_t> fail_at = {}, std::int64_t sleep_ns = 0)
      : SnapshotStage(MotionHoldOptions{}), fail_at_(std::move(fail_at)), sleep_ns_(sleep_ns) {}
  std::string_view name() const override { return "fake"; }
  int calls = 0;

 private:
  void reset_solver() override {}
  void solve(const EpochContext& ctx, PositionSolution* out) override {
    if (sleep_ns_ > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(sleep_ns_));
    out->t = ctx.rover->t;
    out->sats.clear();
    for (std::int64_t f : fail_at_) {
      if (f == ctx.rover->t.ns) {
        out->status = SolutionStatus::kTooFewSignals;
        return;
      }
    }
    out->status = SolutionStatus::kOk;
    out->quality = NavQuality::kSingle;
    // ECEF of 22.3 N 114.17 E on the ellipsoid (approximately) and the local east there.
    const Eigen::Vector3d p0(-2418000.0, 5385000.0, 2405000.0);
    const double lon = std::atan2(p0.y(), p0.x());
    const Eigen::Vector3d east(-std::sin(lon), std::cos(lon), 0.0);
    out->ecef_m = p0 + east * (10.0 * static_cast<double>(ctx.rover->t.ns) * 1e-9);
    out->vel_ecef_m_s = east * 10.0;
    out->has_velocity = true;
    out->cov_ecef_m2 = Eigen::Matrix3d::Identity();
    out->cov_enu_m2 = Eigen::Matrix3d::Identity();
    out->vel_cov_ecef_m2_s2 = Eigen::Matrix3d::Identity() * 0.01;
    out->n_used = 8;
    ++calls;
  }

  std::vector<std::int64_t> fail_at_;
  std::int64_t sleep_ns_;
};

// Records which scan (by its t_start_mono_ns) each epoch was given.
class RecordingAiding final : public AidingProvider {
 public:
  bool prepare(const ObsEpoch& epoch, const PointCloud* cloud, const ImuSample* /*imu*/,
               EpochContext* /*ctx*/) override {
    seen.emplace_back(epoch.t.ns, cloud != nullptr ? cloud->t_start_mono_ns : -1);
    return cloud != nullptr;
  }
  std::vector<std::pair<std::int64_t, std::int64_t>> seen;
};

class CollectSink final : public OutputSink {
 public:
  void on_solution(const PublishedSolution& s) override {
    std::lock_guard<std::mutex> lock(mu);
    solutions.push_back(s);
    solutions.back().solution.sats.clear();
    arrival_ns.push_back(mono_now_ns());
  }
  void on_health(const HealthSnapshot& h) override {
    std::lock_guard<std::mutex> lock(mu);
    health.push_back(h);
  }
  std::mutex mu;
  std::vector<PublishedSolution> solutions;
  std::vector<std::int64_t> arrival_ns;
  std::vector<HealthSnapshot> health;
};

TEST(RuntimeFaults, FixedLatencyUsesWhatArrivedAndCountsLateInputs) {
  RuntimeOptions o;
  o.mode = RunMode::kFast;
  o.estimator.latency_ns = 100 * kMs;
  o.estimator.max_cloud_age_s = 1.0;
  Runtime rt(o);
  ChannelOptions gnss{"gnss", ChannelKind::kGnssRover, 8};
  ChannelOptions lidar{"lidar", ChannelKind::kLidar, 8};
  lidar.delay_ns = 200 * kMs;  // a scan is received 200 ms after its measurement time
  lidar.max_cloud_points = 16;
  SourceChannel* g = rt.add_channel(gnss);
  SourceChannel* l = rt.add_channel(lidar);
  rt.add_worker(std::make_unique<ScriptWorker>(g, rt.clock(), [](SourceChannel* ch, ReplayClock*) {
    ch->push_epoch(epoch_at(10 * kS), 10 * kS);
    ch->push_epoch(epoch_at(11 * kS), 11 * kS);
  }));
  rt.add_worker(std::make_unique<ScriptWorker>(l, rt.clock(), [](SourceChannel* ch, ReplayClock*) {
    auto scan = [&](std::int64_t rx) {
      PointCloud c;
      c.t_start_mono_ns = rx;  // the scan's id in this test
      ch->push_cloud(c, rx);
    };
    scan(10 * kS + 50 * kMs);   // measured 9.85: in time for epoch 10 (due 10.1)
    scan(10 * kS + 150 * kMs);  // measured 9.95 <= 10 but received after 10.1: late
    scan(10 * kS + 500 * kMs);  // measured 10.3: for epoch 11
    scan(11 * kS + 250 * kMs);  // measured 11.05: after epoch 11, not late, not used
  }));
  FakeStage stage;
  RecordingAiding aiding;
  FakeStage fallback;
  rt.set_ladder({LadderStep{&stage, &aiding, "cr-fake"}, LadderStep{&fallback, nullptr, {}}});
  CollectSink sink;
  rt.add_sink(&sink);
  ASSERT_TRUE(rt.start().ok());
  rt.wait();
  ASSERT_EQ(aiding.seen.size(), 2u);
  EXPECT_EQ(aiding.seen[0], std::make_pair(10 * kS, 10 * kS + 50 * kMs));
  EXPECT_EQ(aiding.seen[1], std::make_pair(11 * kS, 10 * kS + 500 * kMs));
  const RuntimeSummary s = rt.summary();
  EXPECT_EQ(s.channels[1].late, 1u);
  EXPECT_EQ(s.late_inputs, 1u);
  ASSERT_EQ(sink.solutions.size(), 2u);
  for (const PublishedSolution& p : sink.solutions) {
    EXPECT_EQ(p.kind, OutputKind::kFix);
    EXPECT_EQ(p.step_name, "cr-fake");
    EXPECT_TRUE(p.used_lidar);
    EXPECT_EQ(p.due_mono_ns, p.rx_mono_ns + 100 * kMs);
  }
  EXPECT_EQ(fallback.calls, 0);
}

// Each source thread runs with its own kind's options (name, CPU), not one setting for all.
TEST(RuntimeFaults, SourceThreadsGetTheirOwnKindsOptions) {
  const long n_cpus = sysconf(_SC_NPROCESSORS_ONLN);
  if (n_cpus < 2) GTEST_SKIP() << "needs two CPUs to tell the pinning apart";
  RuntimeOptions o;
  o.mode = RunMode::kFast;
  o.source_threads[static_cast<std::size_t>(DecoderKind::kUbx)].cpu = 1;
  o.source_threads[static_cast<std::size_t>(DecoderKind::kXsens)].cpu = 0;
  Runtime rt(o);
  SourceChannel* g = rt.add_channel({"gnss", ChannelKind::kGnssRover, 8});
  SourceChannel* i = rt.add_channel({"imu", ChannelKind::kImu, 8});
  struct Seen {
    std::string name;
    std::vector<int> cpus;
  };
  std::mutex mu;
  Seen gnss_seen, imu_seen;
  auto observe = [&mu](Seen* out) {
    char name[16] = {};
    pthread_getname_np(pthread_self(), name, sizeof(name));
    cpu_set_t set;
    CPU_ZERO(&set);
    sched_getaffinity(0, sizeof(set), &set);
    std::lock_guard<std::mutex> lock(mu);
    out->name = name;
    for (int c = 0; c < CPU_SETSIZE; ++c) {
      if (CPU_ISSET(c, &set)) out->cpus.push_back(c);
    }
  };
  rt.add_worker(std::make_unique<ScriptWorker>(g, rt.clock(),
                                               [&](SourceChannel* ch, ReplayClock*) {
                                                 observe(&gnss_seen);
                                                 ch->push_epoch(epoch_at(10 * kS), 10 * kS);
                                               }),
                DecoderKind::kUbx);
  rt.add_worker(std::make_unique<ScriptWorker>(
                    i, rt.clock(), [&](SourceChannel*, ReplayClock*) { observe(&imu_seen); }),
                DecoderKind::kXsens);
  FakeStage stage;
  rt.set_ladder({LadderStep{&stage, nullptr, {}}});
  CollectSink sink;
  rt.add_sink(&sink);
  ASSERT_TRUE(rt.start().ok());
  rt.wait();
  EXPECT_EQ(gnss_seen.name, "canyon-ubx");
  EXPECT_EQ(gnss_seen.cpus, std::vector<int>{1});
  EXPECT_EQ(imu_seen.name, "canyon-xsens");
  EXPECT_EQ(imu_seen.cpus, std::vector<int>{0});
  const std::vector<std::string> warnings = rt.summary().warnings;
  EXPECT_TRUE(warnings.empty()) << warnings.front();
  EXPECT_EQ(stage.calls, 1);
}

// A keep-warm fallback processes every epoch the step above solved, after its publication, and
// its output is not published; a plain fallback is only asked when needed.
TEST(RuntimeFaults, KeepWarmFallbackSeesEveryEpochAfterPublication) {
  RuntimeOptions o;
  o.mode = RunMode::kFast;
  Runtime rt(o);
  SourceChannel* g = rt.add_channel({"gnss", ChannelKind::kGnssRover, 8});
  rt.add_worker(std::make_unique<ScriptWorker>(g, rt.clock(), [](SourceChannel* ch, ReplayClock*) {
    for (int k = 10; k < 15; ++k) ch->push_epoch(epoch_at(k * kS), k * kS);
  }));
  FakeStage top({12 * kS});  // fails on epoch 12: the warm fallback gives that fix
  FakeStage warm;
  FakeStage cold;
  rt.set_ladder({LadderStep{&top, nullptr, "top"}, LadderStep{&warm, nullptr, "warm", true},
                 LadderStep{&cold, nullptr, "cold"}});
  CollectSink sink;
  rt.add_sink(&sink);
  ASSERT_TRUE(rt.start().ok());
  rt.wait();
  ASSERT_EQ(sink.solutions.size(), 5u);
  for (const PublishedSolution& p : sink.solutions) {
    EXPECT_EQ(p.step_name, p.solution.t.ns == 12 * kS ? "warm" : "top");
  }
  EXPECT_EQ(top.calls, 4);
  EXPECT_EQ(warm.calls, 5);  // 4 kept warm + the one it solved
  EXPECT_EQ(cold.calls, 0);
}

TEST(RuntimeFaults, RealtimeEpochIsPublishedAtReceivePlusLatency) {
  RuntimeOptions o;
  o.mode = RunMode::kRealtime;
  o.estimator.latency_ns = 50 * kMs;
  Runtime rt(o);
  SourceChannel* g = rt.add_channel({"gnss", ChannelKind::kGnssRover, 8});
  rt.add_worker(
      std::make_unique<ScriptWorker>(g, rt.clock(), [](SourceChannel* ch, ReplayClock* clock) {
        for (int i = 0; i < 8; ++i) {
          const std::int64_t t = 100 * kS + i * 100 * kMs;
          ch->push_epoch(epoch_at(t), clock->deliver(t));  // paced: stamped with the arrival time
        }
      }));
  FakeStage stage;
  rt.set_ladder({LadderStep{&stage, nullptr, {}}});
  CollectSink sink;
  rt.add_sink(&sink);
  ASSERT_TRUE(rt.start().ok());
  rt.wait();
  ASSERT_EQ(sink.solutions.size(), 8u);
  for (std::size_t i = 0; i < sink.solutions.size(); ++i) {
    const PublishedSolution& p = sink.solutions[i];
    ASSERT_EQ(p.kind, OutputKind::kFix);
    const std::int64_t at = p.publish_mono_ns - p.rx_mono_ns;
    EXPECT_GE(at, 50 * kMs) << i;  // never before t + L
    EXPECT_LT(at, 65 * kMs) << i;  // and promptly after it
    EXPECT_GE(sink.arrival_ns[i] - p.rx_mono_ns, 50 * kMs);
  }
  EXPECT_EQ(rt.summary().deadline_misses, 0u);
}

TEST(RuntimeFaults, FullQueueDropsAndCountsWithoutBlocking) {
  RuntimeOptions o;
  o.mode = RunMode::kRealtime;
  o.estimator.latency_ns = 0;
  Runtime rt(o);
  SourceChannel* g = rt.add_channel({"gnss", ChannelKind::kGnssRover, 8});
  SourceChannel* imu = rt.add_channel({"imu", ChannelKind::kImu, 16});
  std::atomic<bool> epoch_pushed{false};
  rt.add_worker(std::make_unique<ScriptWorker>(g, rt.clock(), [&](SourceChannel* ch, ReplayClock*) {
    ch->push_epoch(epoch_at(5 * kS), mono_now_ns());
    epoch_pushed = true;
  }));
  int refused = 0;
  std::int64_t push_ns = 0;
  rt.add_worker(
      std::make_unique<ScriptWorker>(imu, rt.clock(), [&](SourceChannel* ch, ReplayClock*) {
        while (!epoch_pushed) std::this_thread::yield();
        // The estimator is now inside a 300 ms stage call: nobody drains this queue.
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        const std::int64_t t0 = mono_now_ns();
        for (int i = 0; i < 1000; ++i) {
          ImuSample s;
          s.rx_mono_ns = mono_now_ns();
          if (!ch->push_imu(s)) ++refused;
        }
        push_ns = mono_now_ns() - t0;
      }));
  FakeStage stage({}, 300 * kMs);
  rt.set_ladder({LadderStep{&stage, nullptr, {}}});
  CollectSink sink;
  rt.add_sink(&sink);
  ASSERT_TRUE(rt.start().ok());
  rt.wait();
  const RuntimeSummary s = rt.summary();
  EXPECT_EQ(refused, 1000 - 16);  // exactly the configured capacity was accepted
  EXPECT_EQ(s.channels[1].drops, static_cast<std::uint64_t>(refused));
  EXPECT_EQ(s.channels[1].messages, 16u);
  EXPECT_LT(push_ns, 50 * kMs) << "a producer blocked on a full queue";
  EXPECT_EQ(s.fixes, 1u);
}

TEST(RuntimeFaults, OutageHoldNoSolutionAndClockJumps) {
  RuntimeOptions o;
  o.mode = RunMode::kFast;
  o.estimator.latency_ns = 100 * kMs;
  o.estimator.output_rate_hz = 10.0;
  o.estimator.hold_max_s = 2.0;
  o.estimator.gnss_timeout_s = 1.5;
  Runtime rt(o);
  SourceChannel* g = rt.add_channel({"gnss", ChannelKind::kGnssRover, 8});
  rt.add_worker(std::make_unique<ScriptWorker>(g, rt.clock(), [](SourceChannel* ch, ReplayClock*) {
    for (int t = 100; t <= 110; ++t) ch->push_epoch(epoch_at(t * kS), t * kS);
    for (int t = 120; t <= 134; ++t) ch->push_epoch(epoch_at(t * kS), t * kS);
    ch->push_epoch(epoch_at(135 * kS), 133 * kS);  // receive clock steps back: clamped to 134
    for (int t = 3734; t <= 3736; ++t) ch->push_epoch(epoch_at(t * kS), t * kS);  // +1 h jump
  }));
  FakeStage stage({105 * kS, 130 * kS, 131 * kS, 132 * kS, 133 * kS});
  rt.set_ladder({LadderStep{&stage, nullptr, {}}});
  CollectSink sink;
  rt.add_sink(&sink);
  ASSERT_TRUE(rt.start().ok());
  rt.wait();

  auto epoch_output = [&](std::int64_t t) -> const PublishedSolution* {
    for (const PublishedSolution& p : sink.solutions) {
      if (p.kind != OutputKind::kPredicted && p.reason != NoFixReason::kGnssOutage &&
          p.rx_mono_ns == t)
        return &p;
    }
    return nullptr;
  };
  // A failed epoch within hold_max: the last fix propagated, flagged predicted.
  const PublishedSolution* p105 = epoch_output(105 * kS);
  ASSERT_NE(p105, nullptr);
  EXPECT_EQ(p105->kind, OutputKind::kHold);
  EXPECT_TRUE(p105->predicted);
  EXPECT_DOUBLE_EQ(p105->prediction_s, 1.0);
  // Propagated with the last velocity: 10 m east of the 104 s fix, as the fake stage says.
  const PublishedSolution* p104 = epoch_output(104 * kS);
  ASSERT_NE(p104, nullptr);
  EXPECT_NEAR((p105->solution.ecef_m - p104->solution.ecef_m).norm(), 10.0, 1e-6);
  EXPECT_EQ(epoch_output(130 * kS)->kind, OutputKind::kHold);
  EXPECT_EQ(epoch_output(131 * kS)->kind, OutputKind::kHold);
  for (std::int64_t t : {132 * kS, 133 * kS}) {
    const PublishedSolution* p = epoch_output(t);
    ASSERT_NE(p, nullptr);
    EXPECT_EQ(p->kind, OutputKind::kNoSolution);
    EXPECT_EQ(p->reason, NoFixReason::kHoldExpired);
    EXPECT_EQ(p->stage_status, SolutionStatus::kTooFewSignals);
    EXPECT_EQ(p->solution.ecef_m, Eigen::Vector3d::Zero());
  }
  // GNSS outage 110 -> 120: the 2 s hold first (ticks to 112.0 s), then reports every second
  // while it lasts; never both at once.
  int outage_in_gap = 0, predicted_in_gap = 0;
  for (const PublishedSolution& p : sink.solutions) {
    if (p.reason == NoFixReason::kGnssOutage && p.rx_mono_ns > 110 * kS && p.rx_mono_ns < 120 * kS)
      ++outage_in_gap;
    if (p.kind == OutputKind::kPredicted) {
      EXPECT_LE(p.prediction_s, 2.0 + 1e-9);
      if (p.rx_mono_ns > 110 * kS && p.rx_mono_ns < 120 * kS) ++predicted_in_gap;
    }
    EXPECT_TRUE(p.solution.ecef_m.allFinite());
  }
  EXPECT_EQ(outage_in_gap, 8);
  // 10 Hz ticks from 110.2 s while the 110 s fix is at most 2 s old: 110.2 ... 112.0.
  EXPECT_EQ(predicted_in_gap, 19);
  const RuntimeSummary s = rt.summary();
  EXPECT_EQ(s.channels[0].clock_backsteps, 1u);
  EXPECT_EQ(s.channels[0].clock_jumps, 1u);
  // After the jump the runtime still turns epochs into fixes.
  EXPECT_EQ(epoch_output(3736 * kS)->kind, OutputKind::kFix);
  EXPECT_EQ(s.epochs, 11u + 15u + 1u + 3u);
}

// Predictions between epochs (50 Hz here, 1 Hz epochs) carry the step of the epoch whose output
// they propagate: the fix's rung (named "cr-wls" here) while fixes come, "hold" while the top
// step fails and the last fix is held; never "hold" between two fixes.
TEST(RuntimeFaults, PredictionsCarryTheModeOfTheStepTheyPropagate) {
  RuntimeOptions o;
  o.mode = RunMode::kFast;
  o.estimator.latency_ns = 100 * kMs;
  o.estimator.output_rate_hz = 50.0;
  o.estimator.hold_max_s = 2.0;
  Runtime rt(o);
  SourceChannel* g = rt.add_channel({"gnss", ChannelKind::kGnssRover, 8});
  rt.add_worker(std::make_unique<ScriptWorker>(g, rt.clock(), [](SourceChannel* ch, ReplayClock*) {
    for (int t = 100; t <= 112; ++t) ch->push_epoch(epoch_at(t * kS), t * kS);
  }));
  FakeStage stage({108 * kS});  // epoch 108 fails: a hold, then fixes again
  rt.set_ladder({LadderStep{&stage, nullptr, "cr-wls"}});
  CollectSink sink;
  rt.add_sink(&sink);
  ASSERT_TRUE(rt.start().ok());
  rt.wait();
  std::string_view epoch_step = "none";
  int from_fix = 0, from_hold = 0, other = 0;
  for (const PublishedSolution& p : sink.solutions) {
    if (p.kind == OutputKind::kFix || p.kind == OutputKind::kHold) {
      EXPECT_EQ(p.mode_step, p.step_name);
      epoch_step = p.step_name;
      continue;
    }
    if (p.kind != OutputKind::kPredicted) continue;
    EXPECT_TRUE(p.predicted);
    EXPECT_EQ(p.step_name, "predicted");
    EXPECT_EQ(p.mode_step, epoch_step) << p.rx_mono_ns;
    from_fix += p.mode_step == "cr-wls" ? 1 : 0;
    from_hold += p.mode_step == "hold" ? 1 : 0;
    other += p.mode_step != "cr-wls" && p.mode_step != "hold" ? 1 : 0;
  }
  std::printf("[ predictions ] %d carry cr-wls, %d hold, %d other\n", from_fix, from_hold, other);
  // 49 ticks between two 1 Hz epochs: 11 gaps after a fix, one after the hold at 108.
  EXPECT_GE(from_fix, 10 * 49);
  EXPECT_GE(from_hold, 40);
  EXPECT_LE(from_hold, 50);
  EXPECT_EQ(other, 0);
}

// Reads einride's golden hex frames (one Xbus MTData2 message per line).
std::vector<std::vector<unsigned char>> golden_frames(const std::string& path) {
  std::vector<std::vector<unsigned char>> frames;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<unsigned char> f;
    for (std::size_t i = 0; i + 1 < line.size(); i += 2) {
      f.push_back(static_cast<unsigned char>(std::stoi(line.substr(i, 2), nullptr, 16)));
    }
    if (!f.empty()) frames.push_back(f);
  }
  return frames;
}

TEST(RuntimeFaults, LiveUdpSourceGoesSilentCarriesGarbageAndComesBack) {
  const std::string rel = "xsens_mtdata2/einride_1_messages.golden";
  CANYON_REQUIRE_SHARED(rel);
  const auto frames = golden_frames(testing::shared_data(rel));
  ASSERT_EQ(frames.size(), 100u);

  // A free loopback port for the source.
  int probe = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(bind(probe, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  socklen_t len = sizeof(addr);
  getsockname(probe, reinterpret_cast<sockaddr*>(&addr), &len);
  const std::uint16_t port = ntohs(addr.sin_port);
  close(probe);

  RuntimeOptions o;
  o.mode = RunMode::kLive;
  o.estimator.latency_ns = 20 * kMs;
  o.estimator.health_period_s = 0.1;
  Runtime rt(o);
  SourceChannel* g = rt.add_channel({"gnss", ChannelKind::kGnssRover, 8});
  SourceChannel* imu = rt.add_channel({"xsens", ChannelKind::kImu, 256});
  UdpSourceOptions uo;
  uo.bind_address = "127.0.0.1";
  uo.port = port;
  rt.add_byte_source(std::make_unique<UdpSource>(uo), imu, DecoderKind::kXsens);
  std::atomic<bool> done{false};
  rt.add_worker(std::make_unique<ScriptWorker>(g, rt.clock(), [&](SourceChannel* ch, ReplayClock*) {
    for (int i = 0; !done; ++i) {
      ch->push_epoch(epoch_at((200 + i) * kS / 10), mono_now_ns());
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }));
  FakeStage stage;
  rt.set_ladder({LadderStep{&stage, nullptr, {}}});
  CollectSink sink;
  rt.add_sink(&sink);
  ASSERT_TRUE(rt.start().ok());

  int tx = socket(AF_INET, SOCK_DGRAM, 0);
  addr.sin_port = htons(port);
  auto send_bytes = [&](const unsigned char* p, std::size_t n) {
    sendto(tx, p, n, 0, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
  };
  const unsigned char garbage[] = {0x00, 0xFA, 0xFF, 0x36, 0xFF, 0x12, 0x34, 0xFA, 0x55, 0xAA};
  auto burst = [&] {
    for (const auto& f : frames) {
      send_bytes(garbage, sizeof(garbage));
      send_bytes(f.data(), f.size());
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  };
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  burst();
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));  // the IMU goes silent
  const std::int64_t silence_end = mono_now_ns();
  burst();  // and comes back
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  done = true;
  const std::uint64_t hb1 = rt.heartbeat();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_GT(rt.heartbeat(), hb1);  // the estimator loop runs while idle (watchdog)
  rt.request_stop();
  rt.wait();
  close(tx);

  const RuntimeSummary s = rt.summary();
  EXPECT_EQ(s.channels[1].messages, 200u);  // every frame of both bursts, garbage or not
  double max_silent = 0.0;
  bool saw_garbage = false;
  std::uint64_t fixes_in_silence = 0;
  for (const HealthSnapshot& h : sink.health) {
    ASSERT_EQ(h.n_sources, 2);
    if (h.t_mono_ns < silence_end) max_silent = std::max(max_silent, h.sources[1].silent_s);
    if (h.sources[1].skipped_bytes > 0) saw_garbage = true;
  }
  for (const PublishedSolution& p : sink.solutions) {
    if (p.kind == OutputKind::kFix && p.publish_mono_ns < silence_end &&
        p.publish_mono_ns > silence_end - 1000 * kMs) {
      ++fixes_in_silence;
    }
  }
  EXPECT_GT(max_silent, 0.9);
  EXPECT_TRUE(saw_garbage);
  EXPECT_GE(fixes_in_silence, 8u);  // GNSS kept going while the IMU was silent
  EXPECT_EQ(sink.health.back().sources[1].silent_s < 0.5, true);
}

}  // namespace
}  // namespace canyon::runtime
