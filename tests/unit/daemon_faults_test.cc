// canyond live under source faults: a u-blox F9P on a pty (real bytes from shared data, paced by
// its RXM-RAWX epochs) is unplugged and replugged, fed garbage, jumps in time and goes silent;
// every record the daemon publishes (outputs.json) is checked, and the process must keep running.
//
// The receiver is emulated by the test: the log is cut after every RXM-RAWX frame, and chunk k
// is written to the pty master at its RAWX time (rcvTow) on the test's CLOCK_MONOTONIC, which
// is also the clock of the daemon's receive stamps and of the JSON publish_ns/t_ns fields, so
// every published record can be placed against what the test did and when. canyond's serial
// source opens the pty slave through termios (libserialport cannot open a pty), and the
// configured device is a symlink that the test re-points at a new pty to "replug" the receiver,
// as udev's /dev/serial/by-id links do.
//
// Live mode has no navigation file: ephemerides come from RXM-SFRBX. Collecting them takes the
// first 13 epochs of the log, which every test plays at kWarmupSpeed x real time so that the
// suite fits its time budget; every fault is then played at 1x.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "live_daemon.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using testing::Daemon;
using testing::mono_ns;
using testing::Pty;
using testing::read_le;
using testing::s_to_ns;
using testing::sleep_until_ns;
using testing::slurp;
using testing::valid_ubx;

// ZED-F9P, static at PolyU, 196 RAWX epochs at 1 Hz with SFRBX and the receiver's own NAV-PVT
// (see ../shared/data/SOURCES.md, ubx_f9p_hk_polyu_2024).
constexpr const char* kLog = "ubx_f9p_hk_polyu_2024/COM18___9600_240925_072456.ubx";

constexpr std::int64_t kNsPerS = 1'000'000'000;
constexpr double kWarmupSpeed = 8.0;
constexpr double kOutputRate_hz = 5.0;
constexpr double kHoldMax_s = 1.5;
constexpr double kHealthRate_hz = 4.0;
// EstimatorOptions (daemon/runtime/estimator.h): no epoch for gnss_timeout_s = 2 s -> a
// no-solution output with reason gnss_outage, repeated every outage_report_period_s = 1 s. The
// YAML config does not expose them: these are the daemon's fixed values.
constexpr double kGnssTimeout_s = 2.0;
constexpr double kOutageReportPeriod_s = 1.0;
// SerialOptions (drivers/io/serial_source.h): reconnect attempts 100 ms after a loss, the wait
// doubled after every failed attempt up to 5 s.
constexpr double kReconnectInitial_s = 0.1;
// A fix against the receiver's own NAV-PVT of the same second: the daemon's WLS of this log
// is within 4 m horizontally of it (static antenna, open sky at PolyU); 15 m leaves room.
constexpr double kMaxHorizontalError_m = 15.0;

double ns_to_s(std::int64_t ns) { return static_cast<double>(ns) * 1e-9; }

// ---------------------------------------------------------------------------------------------
// The recorded log, framed by the test itself (UBX: 0xB5 0x62, class, id, u16 length, payload,
// Fletcher-8 over class..payload; u-blox interface description, "UBX frame structure").

struct Frame {
  std::size_t begin = 0, size = 0;
  std::uint8_t cls = 0, id = 0;
};

struct LogEpoch {
  std::size_t begin = 0, end = 0;  // bytes after the previous RAWX up to the end of this one
  std::size_t rawx = 0;            // index into UbxLog::frames
  double tow_s = 0.0;              // RXM-RAWX rcvTow (R8 at payload offset 0)
};

struct PvtFix {
  double lat_deg = 0.0, lon_deg = 0.0;
};

struct UbxLog {
  std::vector<std::uint8_t> bytes;
  std::vector<Frame> frames;
  std::vector<LogEpoch> epochs;
  std::map<long, PvtFix> pvt;  // NAV-PVT by whole second of GPS week

  const Frame& rawx(int k) const { return frames[epochs[k].rawx]; }
  std::vector<std::uint8_t> chunk(int k) const {
    const LogEpoch& e = epochs[k];
    return {bytes.begin() + static_cast<std::ptrdiff_t>(e.begin),
            bytes.begin() + static_cast<std::ptrdiff_t>(e.end)};
  }
};

const UbxLog& load_log() {
  static const UbxLog log = [] {
    UbxLog l;
    std::ifstream in(testing::shared_data(kLog), std::ios::binary);
    l.bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    std::size_t chunk_begin = 0;
    for (std::size_t i = 0; i < l.bytes.size();) {
      std::size_t size = 0;
      if (!valid_ubx(l.bytes, i, &size)) {
        ++i;  // NMEA text between the frames
        continue;
      }
      Frame f{i, size, l.bytes[i + 2], l.bytes[i + 3]};
      const std::uint8_t* payload = l.bytes.data() + i + 6;
      if (f.cls == 0x02 && f.id == 0x15 && size >= 8 + 16) {  // RXM-RAWX
        l.frames.push_back(f);
        l.epochs.push_back(
            LogEpoch{chunk_begin, i + size, l.frames.size() - 1, read_le<double>(payload)});
        chunk_begin = i + size;
      } else {
        l.frames.push_back(f);
        if (f.cls == 0x01 && f.id == 0x07 && size == 8 + 92) {  // NAV-PVT
          // iTOW U4 ms @0, lon I4 1e-7 deg @24, lat I4 1e-7 deg @28.
          const long s = std::lround(read_le<std::uint32_t>(payload) * 1e-3);
          l.pvt[s] = PvtFix{read_le<std::int32_t>(payload + 28) * 1e-7,
                            read_le<std::int32_t>(payload + 24) * 1e-7};
        }
      }
      i += size;
    }
    return l;
  }();
  return log;
}

// ---------------------------------------------------------------------------------------------
// Published records (outputs.json, daemon/runtime/output.cc JsonLinesSink).

struct Record {
  std::string line;
  bool health = false;
  std::int64_t seq = -1;
  std::string kind, step, reason;
  bool predicted = false;
  double tow_s = 0.0, prediction_s = 0.0, lat_deg = 0.0, lon_deg = 0.0;
  std::int64_t t_ns = 0;  // solutions: publish_ns; health: t_ns (both CLOCK_MONOTONIC live)
  // Health of the ubx source.
  double messages = 0, bytes = 0, read_errors = 0, parse_errors = 0, skipped_bytes = 0,
         out_of_order = 0, silent_s = 0;
};

std::optional<std::string> str_field(const std::string& l, const std::string& key) {
  const std::string k = "\"" + key + "\":\"";
  const auto p = l.find(k);
  if (p == std::string::npos) return std::nullopt;
  const auto e = l.find('"', p + k.size());
  return l.substr(p + k.size(), e - p - k.size());
}

std::optional<double> num_field(const std::string& l, const std::string& key) {
  const std::string k = "\"" + key + "\":";
  const auto p = l.find(k);
  if (p == std::string::npos) return std::nullopt;
  const char* c = l.c_str() + p + k.size();
  char* end = nullptr;
  const double v = std::strtod(c, &end);
  if (end == c) return std::nullopt;
  return v;
}

Record parse_record(const std::string& l) {
  Record r;
  r.line = l;
  r.health = str_field(l, "type").value_or("") == "health";
  if (r.health) {
    r.step = str_field(l, "step").value_or("");
    r.t_ns = static_cast<std::int64_t>(num_field(l, "t_ns").value_or(0));
    const auto src = l.find("\"sources\":[");
    const std::string s = src == std::string::npos ? std::string() : l.substr(src);
    r.messages = num_field(s, "messages").value_or(-1);
    r.bytes = num_field(s, "bytes").value_or(-1);
    r.read_errors = num_field(s, "read_errors").value_or(-1);
    r.parse_errors = num_field(s, "parse_errors").value_or(-1);
    r.skipped_bytes = num_field(s, "skipped_bytes").value_or(-1);
    r.out_of_order = num_field(s, "out_of_order").value_or(-1);
    r.silent_s = num_field(s, "silent_s").value_or(-1);
    return r;
  }
  r.seq = static_cast<std::int64_t>(num_field(l, "seq").value_or(-1));
  r.kind = str_field(l, "kind").value_or("");
  r.step = str_field(l, "step").value_or("");
  r.reason = str_field(l, "reason").value_or("");
  r.predicted = l.find("\"predicted\":true") != std::string::npos;
  r.tow_s = num_field(l, "tow_s").value_or(-1);
  r.prediction_s = num_field(l, "prediction_s").value_or(0);
  r.lat_deg = num_field(l, "lat_deg").value_or(0);
  r.lon_deg = num_field(l, "lon_deg").value_or(0);
  r.t_ns = static_cast<std::int64_t>(num_field(l, "publish_ns").value_or(0));
  return r;
}

class Outputs {
 public:
  explicit Outputs(fs::path path) : path_(std::move(path)) {}
  // Appends the complete lines written since the last call.
  void poll() {
    std::ifstream in(path_, std::ios::binary);
    if (!in) return;
    in.seekg(static_cast<std::streamoff>(offset_));
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::size_t start = 0;
    for (;;) {
      const auto nl = text.find('\n', start);
      if (nl == std::string::npos) break;
      records_.push_back(parse_record(text.substr(start, nl - start)));
      start = nl + 1;
    }
    offset_ += start;
  }
  const std::vector<Record>& records() const { return records_; }
  // Polls until pred() or timeout; false on timeout.
  bool wait_for(const std::function<bool()>& pred, double timeout_s) {
    const std::int64_t deadline = mono_ns() + s_to_ns(timeout_s);
    for (;;) {
      poll();
      if (pred()) return true;
      if (mono_ns() > deadline) return false;
      sleep_until_ns(mono_ns() + 20'000'000);
    }
  }
  const Record* fix_for(double tow_s) const {
    for (const Record& r : records_) {
      if (!r.health && r.kind == "fix" && std::fabs(r.tow_s - tow_s) < 0.01) return &r;
    }
    return nullptr;
  }

 private:
  fs::path path_;
  std::size_t offset_ = 0;
  std::vector<Record> records_;
};

// ---------------------------------------------------------------------------------------------

struct Sent {
  int index = 0;
  double tow_s = 0.0;
  std::int64_t t_ns = 0;  // written to the pty (CLOCK_MONOTONIC)
};

// What happened on the wire between the last fix before a loss of GNSS epochs and the first
// fix after it.
struct Gap {
  int predicted = 0, no_solution = 0, other = 0;
  double max_prediction_s = 0.0;
  std::int64_t last_predicted_ns = 0, first_outage_ns = 0;
  int predicted_after_no_solution = 0;  // the ladder went back up without a fix
  std::vector<const Record*> records;
};

class DaemonFaults : public ::testing::Test {
 protected:
  void SetUp() override {
    CANYON_REQUIRE_SHARED(kLog);
    const UbxLog& log = load_log();
    ASSERT_EQ(log.epochs.size(), 196u);  // SOURCES.md: 196 RXM-RAWX epochs at 1 Hz
    ASSERT_GT(log.pvt.size(), 190u);
    bin_ = CANYON_BIN_DIR;
    canyond_ = bin_ / "canyond";
    ASSERT_TRUE(fs::exists(canyond_)) << canyond_ << ": build the canyond target";
    char tmpl[] = "/tmp/canyon_faults_XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    link_ = dir_ / "ubx0";
    outputs_ = std::make_unique<Outputs>(dir_ / "outputs.json");
  }

  void TearDown() override {
    if (started_) {
      // The process kept running through the faults, and stops cleanly on SIGTERM.
      EXPECT_TRUE(daemon_.alive()) << "canyond died during the test:\n" << daemon_log();
      const int st = daemon_.stop(10.0);
      EXPECT_TRUE(st != -1 && WIFEXITED(st) && WEXITSTATUS(st) == 0) << "status " << st << "\n"
                                                                     << daemon_log();
      outputs_->poll();
      check_every_record();
    }
    pty_.close();
    // Kept for a look at outputs.json and canyond.log when the test failed (or on request).
    if (!dir_.empty() && !HasFailure() && std::getenv("CANYON_FAULTS_KEEP") == nullptr) {
      fs::remove_all(dir_);
    } else if (!dir_.empty()) {
      std::printf("[ faults ] kept %s\n", dir_.c_str());
    }
  }

  std::string daemon_log() const { return slurp(dir_ / "canyond.log").substr(0, 6000); }

  void point_link(const std::string& target) {
    const fs::path tmp = dir_ / "ubx0.new";
    fs::remove(tmp);
    ASSERT_EQ(symlink(target.c_str(), tmp.c_str()), 0) << std::strerror(errno);
    ASSERT_EQ(rename(tmp.c_str(), link_.c_str()), 0) << std::strerror(errno);
  }

  void start_daemon(double hold_max_s) {
    hold_max_s_ = hold_max_s;
    std::string err;
    ASSERT_TRUE(pty_.open(&err)) << err;
    point_link(pty_.slave);
    std::ostringstream y;
    y << "sources:\n  ubx:\n    enabled: true\n    kind: serial\n    device: " << link_.string()
      << "\n    baud: 460800\n"
      << "estimator:\n  mode: wls\n  latency_ms: 200\n  output_rate_hz: " << kOutputRate_hz
      << "\n  hold_max_s: " << hold_max_s << "\n"
      << "outputs:\n  dds:\n    enabled: false\n    health_rate_hz: " << kHealthRate_hz
      << "\n  can:\n    enabled: false\n  nmea:\n    enabled: false\n"
      << "  json:\n    enabled: true\n    path: " << (dir_ / "outputs.json").string()
      << "\n    wall_times: true\n    health: true\n"
      << "threads:\n  estimator:\n    policy: other\n  ubx:\n    policy: other\n";
    const fs::path config = dir_ / "canyond.yaml";
    std::ofstream(config) << y.str();
    ASSERT_TRUE(
        daemon_.start({canyond_.string(), "--config", config.string()}, dir_ / "canyond.log"));
    started_ = true;
    // Started: the first health snapshot is out (sources open, estimator running).
    ASSERT_TRUE(
        outputs_->wait_for([&] { return !outputs_->records().empty() || !daemon_.alive(); }, 10.0))
        << daemon_log();
    ASSERT_TRUE(daemon_.alive()) << daemon_log();
  }

  // Writes epoch k (or `bytes` in its place) to the pty now.
  void send(int k, const std::vector<std::uint8_t>& bytes) {
    ASSERT_TRUE(pty_.write_all(bytes.data(), bytes.size(), 3000))
        << "pty write of epoch " << k << " stalled: " << std::strerror(errno);
    sent_.push_back(Sent{k, load_log().epochs[k].tow_s, mono_ns()});
  }

  // Plays epochs [from, to) at `speed` x their RAWX spacing; epoch `from` goes out now. `bytes`
  // may replace an epoch's bytes; `until` ends the play early (checked after each epoch).
  void play(int from, int to, double speed,
            const std::function<std::vector<std::uint8_t>(int)>& bytes = {},
            const std::function<bool()>& until = {}) {
    const UbxLog& log = load_log();
    ASSERT_LE(to, static_cast<int>(log.epochs.size()));
    const std::int64_t t0 = mono_ns();
    for (int k = from; k < to; ++k) {
      sleep_until_ns(t0 + s_to_ns((log.epochs[k].tow_s - log.epochs[from].tow_s) / speed));
      send(k, bytes ? bytes(k) : log.chunk(k));
      if (HasFatalFailure()) return;
      if (until) {
        outputs_->poll();
        if (until()) return;
      }
    }
  }

  // Every case's start: the daemon, the warm-up, then two epochs at 1x; the next epoch to play
  // (the caller asserts no failure).
  int start_and_settle(double hold_max_s) {
    start_daemon(hold_max_s);
    const int k = warm_up();
    if (HasFailure()) return k;
    play(k, k + 2, 1.0);
    return k + 2;
  }

  // Ephemerides from SFRBX (kWarmupSpeed x) until the first fix; returns the next epoch.
  int warm_up() {
    play(0, 40, kWarmupSpeed, {}, [&] { return has_fix_after(0); });
    EXPECT_TRUE(outputs_->wait_for([&] { return has_fix_after(0); }, 3.0))
        << "no fix within 40 epochs of the log\n"
        << daemon_log();
    return sent_.empty() ? 0 : sent_.back().index + 1;
  }

  bool has_fix_after(std::int64_t t_ns) const {
    for (const Record& r : outputs_->records()) {
      if (!r.health && r.kind == "fix" && r.t_ns > t_ns) return true;
    }
    return false;
  }

  // Every epoch in `sent` (from index `first` on) was solved, close to the receiver's own fix.
  void expect_all_solved(std::size_t first, const char* what) {
    const UbxLog& log = load_log();
    ASSERT_TRUE(
        outputs_->wait_for([&] { return outputs_->fix_for(sent_.back().tow_s) != nullptr; }, 8.0))
        << what << ": no fix for the last epoch sent (tow " << sent_.back().tow_s << ")";
    for (std::size_t i = first; i < sent_.size(); ++i) {
      const Record* f = outputs_->fix_for(sent_[i].tow_s);
      EXPECT_NE(f, nullptr) << what << ": epoch " << sent_[i].index << " (tow " << sent_[i].tow_s
                            << ") was sent but not solved";
      if (f == nullptr) continue;
      const auto pvt = log.pvt.find(std::lround(sent_[i].tow_s));
      ASSERT_NE(pvt, log.pvt.end());
      const double dn = (f->lat_deg - pvt->second.lat_deg) * M_PI / 180.0 * 6378137.0;
      const double de = (f->lon_deg - pvt->second.lon_deg) * M_PI / 180.0 * 6378137.0 *
                        std::cos(pvt->second.lat_deg * M_PI / 180.0);
      EXPECT_LT(std::hypot(dn, de), kMaxHorizontalError_m)
          << what << ": epoch " << sent_[i].index << " vs the receiver's NAV-PVT\n"
          << f->line;
    }
  }

  const Record* first_fix_after(std::int64_t t_ns) const {
    for (const Record& r : outputs_->records()) {
      if (!r.health && r.kind == "fix" && r.t_ns > t_ns) return &r;
    }
    return nullptr;
  }
  const Record* last_health_before(std::int64_t t_ns) const {
    const Record* h = nullptr;
    for (const Record& r : outputs_->records()) {
      if (r.health && r.t_ns <= t_ns) h = &r;
    }
    return h;
  }
  const Record* first_health_after(std::int64_t t_ns) const {
    for (const Record& r : outputs_->records()) {
      if (r.health && r.t_ns > t_ns) return &r;
    }
    return nullptr;
  }

  // The records between the fix of the epoch sent at `last` and the first fix published after
  // `back_ns`, with the checks every loss of GNSS epochs must pass: the last fix is held
  // (predicted, never beyond hold_max_s), then reported as no solution with a reason.
  Gap gap_between(const Sent& last, std::int64_t back_ns, const char* what) {
    Gap g;
    gap_last_ns_ = last.t_ns;
    const Record* last_fix = outputs_->fix_for(last.tow_s);
    const Record* back = first_fix_after(back_ns);
    EXPECT_NE(last_fix, nullptr) << what << ": the last epoch before the fault was not solved";
    EXPECT_NE(back, nullptr) << what << ": no fix after the fault";
    if (last_fix == nullptr || back == nullptr) return g;
    bool seen_no_solution = false;
    for (const Record& r : outputs_->records()) {
      if (r.health || r.seq <= last_fix->seq || r.seq >= back->seq) continue;
      g.records.push_back(&r);
      if (r.kind == "predicted") {
        ++g.predicted;
        g.max_prediction_s = std::max(g.max_prediction_s, r.prediction_s);
        g.last_predicted_ns = r.t_ns;
        if (seen_no_solution) ++g.predicted_after_no_solution;
        EXPECT_LE(r.prediction_s, hold_max_s_ + 1e-6) << what << ": held beyond hold_max_s\n"
                                                      << r.line;
      } else if (r.kind == "no_solution") {
        ++g.no_solution;
        seen_no_solution = true;
        EXPECT_EQ(r.reason, "gnss_outage") << what << "\n" << r.line;
        if (g.first_outage_ns == 0) g.first_outage_ns = r.t_ns;
      } else {
        ++g.other;
        ADD_FAILURE() << what << ": " << r.kind << " while no epoch came\n" << r.line;
      }
    }
    // Held at the output rate for hold_max_s (ticks every 1/rate; the last one within a tick of
    // the limit), then nothing more predicted.
    EXPECT_GE(g.predicted, static_cast<int>(hold_max_s_ * kOutputRate_hz) - 2) << what;
    EXPECT_GT(g.max_prediction_s, hold_max_s_ - 1.0 / kOutputRate_hz - 0.1) << what;
    EXPECT_LE(ns_to_s(g.last_predicted_ns - last_fix->t_ns), hold_max_s_ + 0.3) << what;
    // No solution, reason gnss_outage, gnss_timeout_s after the last epoch arrived, or once the
    // hold ends if that is later (the ladder's hold comes first; it runs from the fix's
    // measurement time, a few tens of ms before the epoch's last byte).
    EXPECT_GE(g.no_solution, 1) << what;
    if (g.first_outage_ns != 0) {
      const double after_s = ns_to_s(g.first_outage_ns - last.t_ns);
      const double expect_s = std::max(kGnssTimeout_s, hold_max_s_);
      EXPECT_GT(after_s, expect_s - 0.2) << what;
      EXPECT_LT(after_s, expect_s + 0.7) << what;
    }
    return g;
  }

  // Every record, whatever the test did: whole JSON objects, no NaN/inf/null on the wire,
  // consecutive sequence numbers, kind/step/reason as daemon/runtime/output.h documents them.
  void check_every_record() {
    std::int64_t seq = -1;
    int solutions = 0, health = 0;
    for (const Record& r : outputs_->records()) {
      const std::string& l = r.line;
      ASSERT_TRUE(!l.empty() && l.front() == '{' && l.back() == '}') << l;
      for (const char* bad : {":null", ":nan", ":-nan", ":inf", ":-inf", "NaN"}) {
        EXPECT_EQ(l.find(bad), std::string::npos) << l;
      }
      if (r.health) {
        ++health;
        EXPECT_NE(l.find("\"name\":\"ubx\""), std::string::npos) << l;
        EXPECT_TRUE(r.step == "wls" || r.step == "hold" || r.step == "predicted" ||
                    r.step == "none")
            << l;
        continue;
      }
      ++solutions;
      EXPECT_EQ(r.seq, seq + 1) << "a published solution is missing before\n" << l;
      seq = r.seq;
      if (r.kind == "fix") {
        EXPECT_EQ(r.step, "wls") << l;
        EXPECT_FALSE(r.predicted) << l;
        EXPECT_EQ(r.prediction_s, 0.0) << l;
        EXPECT_EQ(r.reason, "") << l;
      } else if (r.kind == "predicted" || r.kind == "hold") {
        EXPECT_EQ(r.step, r.kind) << l;
        EXPECT_TRUE(r.predicted) << l;
        EXPECT_GT(r.prediction_s, 0.0) << l;
        EXPECT_LE(r.prediction_s, hold_max_s_ + 1e-6) << l;
        EXPECT_EQ(r.reason, "") << l;
      } else if (r.kind == "no_solution") {
        EXPECT_EQ(r.step, "none") << l;
        EXPECT_FALSE(r.predicted) << l;
        EXPECT_TRUE(r.reason == "stages_failed" || r.reason == "hold_expired" ||
                    r.reason == "no_previous_fix" || r.reason == "gnss_outage" ||
                    r.reason == "non_finite")
            << l;
        EXPECT_EQ(l.find("\"lat_deg\""), std::string::npos) << "position on a no-solution\n" << l;
      } else {
        ADD_FAILURE() << "unknown kind\n" << l;
      }
    }
    EXPECT_GT(solutions, 10);
    EXPECT_GT(health, 4);
  }

  // One line per case with the numbers behind its checks, for the test log.
  void note(const std::string& what, const Gap& g) {
    std::printf(
        "[ faults ] %s: %d predicted (max %.2f s), %d no-solution (first %.2f s after the "
        "last epoch)\n",
        what.c_str(), g.predicted, g.max_prediction_s, g.no_solution,
        g.first_outage_ns == 0 || sent_.empty() ? 0.0 : ns_to_s(g.first_outage_ns - gap_last_ns_));
  }

  fs::path bin_, canyond_, dir_, link_;
  std::int64_t gap_last_ns_ = 0;
  Pty pty_;
  Daemon daemon_;
  bool started_ = false;
  double hold_max_s_ = kHoldMax_s;
  std::unique_ptr<Outputs> outputs_;
  std::vector<Sent> sent_;
};

// 1. The receiver is unplugged (pty master closed, device link gone) for 4 s and comes back as
// a new pty behind the same link.
TEST_F(DaemonFaults, ReceiverUnpluggedAndReplugged) {
  int k = start_and_settle(kHoldMax_s);
  ASSERT_FALSE(HasFailure());
  const Sent last = sent_.back();
  sleep_until_ns(last.t_ns + 500'000'000);
  const std::int64_t unplug_ns = mono_ns();
  pty_.close();
  fs::remove(link_);
  constexpr double kGone_s = 4.0;
  sleep_until_ns(unplug_ns + s_to_ns(kGone_s));
  Pty replugged;
  std::string err;
  ASSERT_TRUE(replugged.open(&err)) << err;
  std::swap(pty_.master, replugged.master);
  pty_.slave = replugged.slave;
  point_link(pty_.slave);
  const std::int64_t replug_ns = mono_ns();
  // The receiver kept running while unplugged: its log moves on by the time it was away.
  k += static_cast<int>(std::lround(ns_to_s(replug_ns - last.t_ns)));
  const std::size_t first_after = sent_.size();
  play(k, k + 4, 1.0);
  expect_all_solved(first_after, "after the replug");
  if (HasFatalFailure()) return;
  outputs_->poll();

  const Gap g = gap_between(last, replug_ns, "unplugged");
  EXPECT_EQ(g.predicted_after_no_solution, 0);
  // gnss_outage every outage_report_period_s until the source is back.
  const Record* back = first_fix_after(replug_ns);
  ASSERT_NE(back, nullptr);
  EXPECT_GE(g.no_solution,
            static_cast<int>((ns_to_s(back->t_ns - last.t_ns) - kGnssTimeout_s - 0.5) /
                             kOutageReportPeriod_s));

  // Health: the loss and every failed reconnect attempt are read errors, the source silent.
  // Attempts follow the loss after 0.1, 0.3, 0.7, 1.5, 3.1 s (doubling from 100 ms): those
  // within the 4 s without a device fail, the one at 6.3 s finds the new pty. 1 + 5 errors.
  const Record* before = last_health_before(unplug_ns);
  const Record* during = last_health_before(replug_ns);
  const Record* after = first_health_after(back->t_ns);
  ASSERT_TRUE(before && during && after);
  int failed_attempts = 0;
  for (double t = kReconnectInitial_s, w = kReconnectInitial_s; t < kGone_s; w *= 2, t += w) {
    ++failed_attempts;
  }
  EXPECT_EQ(failed_attempts, 5);
  EXPECT_GE(after->read_errors - before->read_errors, 1 + failed_attempts - 1) << after->line;
  EXPECT_LE(after->read_errors - before->read_errors, 1 + failed_attempts + 1) << after->line;
  EXPECT_GT(during->read_errors, before->read_errors) << during->line;
  EXPECT_GT(during->silent_s, kGone_s - 0.5) << during->line;
  EXPECT_EQ(during->step, "none") << during->line;
  EXPECT_EQ(during->messages, before->messages) << during->line;
  EXPECT_LT(after->silent_s, 1.5) << after->line;
  // Back within the reconnect schedule: the attempt at 6.3 s after the loss, plus L.
  EXPECT_LT(ns_to_s(back->t_ns - unplug_ns), 6.3 + 1.0) << back->line;
  note("unplugged", g);
  std::printf(
      "[ faults ] unplugged: read_errors +%.0f, silent %.2f s, first fix %.2f s after the "
      "unplug\n",
      after->read_errors - before->read_errors, during->silent_s, ns_to_s(back->t_ns - unplug_ns));
}

// 2. Garbage between real frames: random bytes, a frame with a bad checksum and a truncated
// RAWX header in front of every RXM-RAWX of 6 epochs.
TEST_F(DaemonFaults, GarbageBetweenFramesIsCountedAndNothingAfterItIsLost) {
  int k = start_and_settle(kHoldMax_s);
  ASSERT_FALSE(HasFailure());
  ASSERT_TRUE(outputs_->wait_for([&] { return outputs_->fix_for(sent_.back().tow_s); }, 3.0));
  const std::int64_t garbage_ns = mono_ns();
  const UbxLog& log = load_log();

  // The framer (drivers/ubx/ubx_parser.cc) looks at 0xB5 (UBX), 0xD3 (RTCM 3), '$' (NMEA) and
  // '#' (comment line); random bytes without those are skipped one by one, nothing else.
  std::mt19937 rng(20240925);
  auto random_bytes = [&](std::size_t n) {
    std::vector<std::uint8_t> v;
    while (v.size() < n) {
      const auto b = static_cast<std::uint8_t>(rng() & 0xFF);
      if (b != 0xB5 && b != 0xD3 && b != '$' && b != '#') v.push_back(b);
    }
    return v;
  };
  auto plain = [](const std::vector<std::uint8_t>& v, std::size_t from) {
    return std::none_of(v.begin() + static_cast<std::ptrdiff_t>(from), v.end(),
                        [](auto b) { return b == 0xB5 || b == 0xD3 || b == '$' || b == '#'; });
  };
  // A real frame with one payload byte changed: its checksum fails (one bad checksum) and all
  // of it is skipped. Chosen so that no byte after its sync starts another candidate.
  std::vector<std::uint8_t> corrupt;
  for (const Frame& f : log.frames) {
    if (f.size < 24 || f.size > 200) continue;
    std::vector<std::uint8_t> v(log.bytes.begin() + static_cast<std::ptrdiff_t>(f.begin),
                                log.bytes.begin() + static_cast<std::ptrdiff_t>(f.begin + f.size));
    v[10] ^= 0x5A;
    if (plain(v, 1)) {
      corrupt = v;
      break;
    }
  }
  ASSERT_FALSE(corrupt.empty());
  constexpr std::size_t kRandom = 300;
  constexpr int kBlocks = 6;
  std::size_t truncated_total = 0;
  // Each block: random bytes, the corrupted frame, then the first bytes of this epoch's RAWX
  // (sync, class, id, length and part of the payload) right before the whole RAWX. The framer
  // waits for the length the header announces, fails the checksum (one more bad checksum),
  // steps one byte and rescans: the real RAWX after it must still be found.
  auto with_garbage = [&](int e) {
    const LogEpoch& ep = log.epochs[e];
    const Frame& rawx = log.rawx(e);
    std::vector<std::uint8_t> head(
        log.bytes.begin() + static_cast<std::ptrdiff_t>(rawx.begin),
        log.bytes.begin() + static_cast<std::ptrdiff_t>(rawx.begin + 40));
    while (!plain(head, 1)) head.pop_back();  // the prefix must not hold another candidate
    truncated_total += head.size();
    std::vector<std::uint8_t> v(log.bytes.begin() + static_cast<std::ptrdiff_t>(ep.begin),
                                log.bytes.begin() + static_cast<std::ptrdiff_t>(rawx.begin));
    const auto r = random_bytes(kRandom);
    v.insert(v.end(), r.begin(), r.end());
    v.insert(v.end(), corrupt.begin(), corrupt.end());
    v.insert(v.end(), head.begin(), head.end());
    v.insert(v.end(), log.bytes.begin() + static_cast<std::ptrdiff_t>(rawx.begin),
             log.bytes.begin() + static_cast<std::ptrdiff_t>(ep.end));
    return v;
  };
  const std::size_t first_garbage = sent_.size();
  play(k, k + kBlocks, 1.0, with_garbage);
  k += kBlocks;
  play(k, k + 3, 1.0);  // clean again
  expect_all_solved(first_garbage, "garbage");
  if (HasFatalFailure()) return;
  outputs_->poll();

  // Every epoch solved as it came: no hold and no no-solution during or after the garbage.
  for (const Record& r : outputs_->records()) {
    if (r.health || r.t_ns < garbage_ns) continue;
    EXPECT_TRUE(r.kind == "fix" || r.kind == "predicted") << r.line;
    if (r.kind == "predicted") {
      EXPECT_LT(r.prediction_s, 1.0 + 0.3) << r.line;
    }
  }
  // The counters, exactly as derived above: 2 parse errors (bad checksums) per block, and every
  // injected byte skipped.
  const Record* before = last_health_before(garbage_ns);
  const Record* after = first_health_after(sent_.back().t_ns + 500'000'000);
  ASSERT_TRUE(outputs_->wait_for(
      [&] { return (after = first_health_after(sent_.back().t_ns + 500'000'000)) != nullptr; },
      3.0));
  before = last_health_before(garbage_ns);
  ASSERT_NE(before, nullptr);
  EXPECT_EQ(after->parse_errors - before->parse_errors, 2.0 * kBlocks) << after->line;
  EXPECT_EQ(after->skipped_bytes - before->skipped_bytes,
            static_cast<double>(kBlocks * (kRandom + corrupt.size()) + truncated_total))
      << after->line;
  EXPECT_EQ(after->read_errors, before->read_errors) << after->line;
  EXPECT_EQ(after->step, "wls") << after->line;
  std::printf("[ faults ] garbage: parse_errors +%.0f, skipped_bytes +%.0f, %zu epochs solved\n",
              after->parse_errors - before->parse_errors,
              after->skipped_bytes - before->skipped_bytes, sent_.size() - first_garbage);
}

// 3. The receiver's time jumps: 60 s forward (the log skips a minute), then 5 s back.
TEST_F(DaemonFaults, ClockJumpInTheInput) {
  int k = start_and_settle(kHoldMax_s);
  ASSERT_FALSE(HasFailure());
  ASSERT_TRUE(outputs_->wait_for([&] { return outputs_->fix_for(sent_.back().tow_s); }, 3.0));
  const double tow_before = sent_.back().tow_s;

  // Forward: the next epoch, one second later on the wire, is 61 s later in GNSS time. Nothing
  // in the daemon keys on GNSS-time continuity (receive times are CLOCK_MONOTONIC, the channel's
  // clock_jumps counts receive-clock jumps): it is solved like any other epoch.
  const std::size_t first_jump = sent_.size();
  sleep_until_ns(sent_.back().t_ns + kNsPerS);
  k += 60;
  play(k, k + 3, 1.0);
  k += 3;
  expect_all_solved(first_jump, "after the forward jump");
  if (HasFatalFailure()) return;
  const Record* jumped = outputs_->fix_for(load_log().epochs[k - 3].tow_s);
  ASSERT_NE(jumped, nullptr);
  EXPECT_NEAR(jumped->tow_s - tow_before, 61.0, 0.01);

  // Back: RawxEpochConverter (drivers/ubx/ubx_epochs.h) drops every epoch not later than the
  // last one (RawxConvertCounters::out_of_order, as convbin does). The 5 epochs that repeat old
  // times never reach the estimator, which sees no epoch for 6 s: held, then gnss_outage, and
  // fixes again with the first epoch past the last time solved.
  const Sent last = sent_.back();
  const double tow_last = last.tow_s;
  sleep_until_ns(last.t_ns + kNsPerS);
  k -= 5;
  const std::size_t first_back = sent_.size();
  play(k, k + 9, 1.0);
  std::size_t first_new = first_back;
  while (first_new < sent_.size() && sent_[first_new].tow_s <= tow_last + 0.5) ++first_new;
  ASSERT_EQ(first_new - first_back, 5u);
  expect_all_solved(first_new, "after the backward jump");
  if (HasFatalFailure()) return;
  outputs_->poll();
  for (std::size_t i = first_back; i < first_new; ++i) {
    EXPECT_EQ(outputs_->records().end(),
              std::find_if(outputs_->records().begin(), outputs_->records().end(),
                           [&](const Record& r) {
                             return !r.health && r.kind == "fix" && r.t_ns > sent_[i].t_ns &&
                                    std::fabs(r.tow_s - sent_[i].tow_s) < 0.01;
                           }))
        << "epoch " << sent_[i].index << " repeats a solved time but was solved again";
  }
  const Gap g = gap_between(last, sent_[first_new].t_ns, "backward jump");
  EXPECT_EQ(g.predicted_after_no_solution, 0);
  note("backward jump", g);
  // The receiver kept talking through it: bytes kept arriving, no read error.
  const Record* h0 = first_health_after(last.t_ns);
  const Record* h1 = last_health_before(sent_[first_new].t_ns);
  ASSERT_TRUE(h0 && h1);
  EXPECT_GT(h1->bytes, h0->bytes) << h1->line;
  EXPECT_EQ(h1->read_errors, h0->read_errors) << h1->line;
  // ... and Health counted exactly the 5 dropped epochs (the newest report has all of them).
  const Record* h_end = last_health_before(std::numeric_limits<std::int64_t>::max());
  ASSERT_NE(h_end, nullptr);
  EXPECT_EQ(h_end->out_of_order - h0->out_of_order, 5.0) << h_end->line;
  // The published GNSS time of the fixes never went backwards, across both jumps.
  double prev = -1.0;
  for (const Record& r : outputs_->records()) {
    if (r.health || r.kind != "fix") continue;
    EXPECT_GT(r.tow_s, prev) << r.line;
    prev = r.tow_s;
  }
}

// 4. GNSS outage: no RXM-RAWX for 5 s while the pty stays open.
TEST_F(DaemonFaults, GnssOutageHoldsThenReportsNoSolutionThenRecovers) {
  int k = start_and_settle(kHoldMax_s);
  ASSERT_FALSE(HasFailure());
  const Sent last = sent_.back();
  const UbxLog& log = load_log();
  auto without_rawx = [&](int e) {
    const LogEpoch& ep = log.epochs[e];
    return std::vector<std::uint8_t>(
        log.bytes.begin() + static_cast<std::ptrdiff_t>(ep.begin),
        log.bytes.begin() + static_cast<std::ptrdiff_t>(log.rawx(e).begin));
  };
  constexpr int kOutageEpochs = 5;
  sleep_until_ns(last.t_ns + kNsPerS);
  play(k, k + kOutageEpochs, 1.0, without_rawx);
  k += kOutageEpochs;
  const std::size_t first_after = sent_.size();
  sleep_until_ns(sent_.back().t_ns + kNsPerS);
  play(k, k + 3, 1.0);
  expect_all_solved(first_after, "after the outage");
  if (HasFatalFailure()) return;
  outputs_->poll();

  const std::int64_t back_ns = sent_[first_after].t_ns;
  const Gap g = gap_between(last, back_ns, "outage");
  EXPECT_EQ(g.predicted_after_no_solution, 0);
  note("outage", g);
  // Reports at 2, 3, 4, 5 s after the last epoch; the epoch after the outage comes at 6 s.
  EXPECT_GE(g.no_solution, 3);
  EXPECT_LE(g.no_solution, 5);
  // A gnss_outage record carries the GNSS time the receiver would be at (last epoch + elapsed
  // receive time) and no position.
  for (const Record* r : g.records) {
    if (r->kind != "no_solution") continue;
    EXPECT_NEAR(r->tow_s - last.tow_s, ns_to_s(r->t_ns - last.t_ns), 0.3) << r->line;
  }
  // Health: the source is alive (SFRBX keeps coming), the estimator's step is none.
  const Record* h = last_health_before(back_ns);
  const Record* h0 = first_health_after(last.t_ns);
  ASSERT_TRUE(h && h0);
  EXPECT_EQ(h->step, "none") << h->line;
  EXPECT_GT(h->bytes, h0->bytes) << h->line;
  EXPECT_EQ(h->read_errors, h0->read_errors) << h->line;
  const Record* h2 = first_health_after(outputs_->fix_for(sent_.back().tow_s)->t_ns);
  ASSERT_TRUE(outputs_->wait_for(
      [&] {
        return (h2 = first_health_after(outputs_->fix_for(sent_.back().tow_s)->t_ns)) != nullptr;
      },
      2.0));
  EXPECT_EQ(h2->step, "wls") << h2->line;
}

// 5. As 4 with hold_max_s longer than the 2 s GNSS timeout, as the shipped config has it
// (config/canyond.yaml: hold_max_s 10): the ladder only goes down until the next fix, so once
// "no solution" was published, no held position may follow it.
TEST_F(DaemonFaults, HoldLongerThanGnssTimeoutNeverComesBackAfterNoSolution) {
  constexpr double kLongHold_s = 3.5;
  int k = start_and_settle(kLongHold_s);
  ASSERT_FALSE(HasFailure());
  const Sent last = sent_.back();
  constexpr int kOutageEpochs = 5;
  k += kOutageEpochs;  // silence: nothing at all on the pty
  sleep_until_ns(last.t_ns + (kOutageEpochs + 1) * kNsPerS);
  const std::size_t first_after = sent_.size();
  play(k, k + 2, 1.0);
  expect_all_solved(first_after, "after the outage");
  if (HasFatalFailure()) return;
  outputs_->poll();
  const Gap g = gap_between(last, sent_[first_after].t_ns, "long hold");
  note("long hold", g);
  EXPECT_EQ(g.predicted_after_no_solution, 0);
}

}  // namespace
}  // namespace canyon
