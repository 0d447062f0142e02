// YAML -> DaemonConfig: a strict reader (unknown keys, bad types and ranges are errors that name
// the key path, the value and what is allowed) and the effective-config printer.
#include "config/canyond_config.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <utility>

namespace canyon {

std::string_view to_string(SourceKind kind) {
  switch (kind) {
    case SourceKind::kSerial:
      return "serial";
    case SourceKind::kFile:
      return "file";
    case SourceKind::kNtrip:
      return "ntrip";
    case SourceKind::kUdp:
      return "udp";
    case SourceKind::kPcap:
      return "pcap";
    case SourceKind::kV4l2:
      return "v4l2";
  }
  return "?";
}

std::string_view to_string(EstimatorMode mode) {
  switch (mode) {
    case EstimatorMode::kAuto:
      return "auto";
    case EstimatorMode::kCrWls:
      return "cr_wls";
    case EstimatorMode::kWls:
      return "wls";
    case EstimatorMode::kRtk:
      return "rtk";
  }
  return "?";
}

std::string_view to_string(RtkAccept accept) {
  switch (accept) {
    case RtkAccept::kDgnss:
      return "dgnss";
    case RtkAccept::kFloat:
      return "rtk_float";
    case RtkAccept::kFixed:
      return "rtk_fixed";
  }
  return "?";
}

std::string_view to_string(NlosSource source) {
  switch (source) {
    case NlosSource::kLidar:
      return "lidar";
    case NlosSource::kCamera:
      return "camera";
    case NlosSource::kFused:
      return "fused";
  }
  return "?";
}

std::string_view to_string(SkySegmenterKind kind) {
  return kind == SkySegmenterKind::kOtsu ? "otsu" : "unet";
}

std::string_view to_string(SchedPolicy policy) {
  return policy == SchedPolicy::kFifo ? "fifo" : "other";
}

namespace {

constexpr double kMaxBaud = 4000000;

constexpr std::array<ParamSpec<UbxSourceOptions>, 1> kUbxParams{{
    {"baud", "bit/s", 1200, kMaxBaud, &UbxSourceOptions::baud, true, "serial line rate"},
}};
constexpr std::array<ParamSpec<Rtcm3SourceOptions>, 2> kRtcm3Params{{
    {"port", "1", 1, 65535, &Rtcm3SourceOptions::port, true, "NTRIP caster TCP port"},
    {"baud", "bit/s", 1200, kMaxBaud, &Rtcm3SourceOptions::baud, true, "serial line rate"},
}};
constexpr std::array<ParamSpec<VelodyneSourceOptions>, 3> kVelodyneParams{{
    {"data_port", "1", 1, 65535, &VelodyneSourceOptions::data_port, true, "UDP data packets"},
    {"position_port", "1", 1, 65535, &VelodyneSourceOptions::position_port, true,
     "UDP position (GPRMC/PPS) packets"},
    {"max_clock_offset_s", "s", 0.001, 1800, &VelodyneSourceOptions::max_clock_offset_s, false,
     "sensor clock vs receive clock beyond which points take receive times (and a warning)"},
}};
constexpr std::array<ParamSpec<XsensSourceOptions>, 1> kXsensParams{{
    {"baud", "bit/s", 1200, kMaxBaud, &XsensSourceOptions::baud, true, "serial line rate"},
}};
constexpr std::array<ParamSpec<CameraSourceOptions>, 3> kCameraParams{{
    {"width_px", "px", 16, 8192, &CameraSourceOptions::width_px, true, "capture width"},
    {"height_px", "px", 16, 8192, &CameraSourceOptions::height_px, true, "capture height"},
    {"rate_hz", "Hz", 0.1, 120, &CameraSourceOptions::rate_hz, false, "frame rate"},
}};
constexpr std::array<ParamSpec<EstimatorOptions>, 21> kEstimatorParams{{
    {"latency_ms", "ms", 0, 5000, &EstimatorOptions::latency_ms, false,
     "fixed latency L: epoch t is processed at t + L"},
    {"ubx_delay_ms", "ms", 0, 5000, &EstimatorOptions::ubx_delay_ms, false, "UBX arrival delay"},
    {"rtcm3_delay_ms", "ms", 0, 5000, &EstimatorOptions::rtcm3_delay_ms, false,
     "RTCM3 corrections arrival delay"},
    {"velodyne_delay_ms", "ms", 0, 5000, &EstimatorOptions::velodyne_delay_ms, false,
     "LiDAR sweep arrival delay"},
    {"xsens_delay_ms", "ms", 0, 5000, &EstimatorOptions::xsens_delay_ms, false,
     "IMU arrival delay"},
    {"camera_delay_ms", "ms", 0, 5000, &EstimatorOptions::camera_delay_ms, false,
     "camera frame arrival delay"},
    {"output_rate_hz", "Hz", 0, 400, &EstimatorOptions::output_rate_hz, false,
     "predicted output rate between GNSS epochs (0 = GNSS epochs only)"},
    {"hold_max_s", "s", 0, 600, &EstimatorOptions::hold_max_s, false,
     "IMU/motion-model hold before no solution"},
    {"elevation_mask_deg", "deg", 0, 90, &EstimatorOptions::elevation_mask_deg, false,
     "satellites below are not used"},
    {"lidar_timeout_s", "s", 0.1, 600, &EstimatorOptions::lidar_timeout_s, false,
     "no LiDAR scan for this long: the CR-WLS rung steps aside"},
    {"camera_max_mask_age_s", "s", 0, 10, &EstimatorOptions::camera_max_mask_age_s, false,
     "an epoch uses the newest sky mask not later than it up to this old, else LiDAR only"},
    {"camera_budget_ms", "ms", 1, 5000, &EstimatorOptions::camera_budget_ms, false,
     "sky-camera worker: frames waiting longer are dropped, slower segmentations counted"},
    {"rtk_ig_max_age_s", "s", 0.05, 30, &EstimatorOptions::rtk_ig_max_age_s, false,
     "rtk_ig: a window solution older than this (IMU-propagated) is not published"},
    {"fusion_max_dead_reckoning_s", "s", 0, 600, &EstimatorOptions::fusion_max_dead_reckoning_s,
     false, "the fusion rung dead-reckons through GNSS loss this long, then steps down"},
    {"rtk_max_base_age_s", "s", 0.1, 600, &EstimatorOptions::rtk_max_base_age_s, false,
     "base data older than this: the RTK rung steps down"},
    {"rtk_ratio_threshold", "1", 1, 100, &EstimatorOptions::rtk_ratio_threshold, false,
     "LAMBDA ratio test"},
    {"rtk_elevation_mask_deg", "deg", 0, 80, &EstimatorOptions::rtk_elevation_mask_deg, false,
     "satellites below are not in the RTK double differences"},
    {"rtk_code_sigma_m", "m", 0.01, 30, &EstimatorOptions::rtk_code_sigma_m, false,
     "RTK zenith pseudorange sigma at high C/N0"},
    {"base_lat_deg", "deg", -90, 90, &EstimatorOptions::base_lat_deg, false,
     "base antenna latitude (all three 0: from the base stream)"},
    {"base_lon_deg", "deg", -180, 180, &EstimatorOptions::base_lon_deg, false,
     "base antenna longitude"},
    {"base_height_m", "m", -1000, 10000, &EstimatorOptions::base_height_m, false,
     "base antenna ellipsoidal height"},
}};
constexpr std::array<ParamSpec<DdsOutputOptions>, 3> kDdsParams{{
    // DDSI-RTPS port mapping (7400 + 250 * domain) leaves 0..232 usable.
    {"domain_id", "1", 0, 232, &DdsOutputOptions::domain_id, true, "DDS domain"},
    {"health_rate_hz", "Hz", 0.1, 10, &DdsOutputOptions::health_rate_hz, false,
     "canyon/Health publication rate"},
    {"wait_for_readers_s", "s", 0, 600, &DdsOutputOptions::wait_for_readers_s, false,
     "wait for a NavSolution subscriber before starting (0 = no wait)"},
}};
constexpr std::array<ParamSpec<CanOutputOptions>, 7> kCanParams{{
    {"rate_hz", "Hz", 1, 100, &CanOutputOptions::rate_hz, false, "cyclic frame rate"},
    {"position_id", "1", 0, 0x1FFFFFFF, &CanOutputOptions::position_id, true,
     "CANYON_Position frame id"},
    {"altitude_id", "1", 0, 0x1FFFFFFF, &CanOutputOptions::altitude_id, true,
     "CANYON_AltitudeTime frame id"},
    {"velocity_id", "1", 0, 0x1FFFFFFF, &CanOutputOptions::velocity_id, true,
     "CANYON_Velocity frame id"},
    {"accuracy_id", "1", 0, 0x1FFFFFFF, &CanOutputOptions::accuracy_id, true,
     "CANYON_Accuracy frame id"},
    {"status_id", "1", 0, 0x1FFFFFFF, &CanOutputOptions::status_id, true, "CANYON_Status frame id"},
    {"integrity_id", "1", 0, 0x1FFFFFFF, &CanOutputOptions::integrity_id, true,
     "CANYON_Integrity frame id"},
}};
constexpr std::array<ParamSpec<NmeaOutputOptions>, 1> kNmeaParams{{
    {"baud", "bit/s", 1200, kMaxBaud, &NmeaOutputOptions::baud, true,
     "serial line rate for a serial: target"},
}};
constexpr std::array<ParamSpec<LoggingOptions>, 2> kLoggingParams{{
    {"rate_limit_per_s", "1/s", 0.01, 1000, &LoggingOptions::rate_limit_per_s, false,
     "estimator-loop messages per call site and second"},
    {"rate_limit_burst", "1", 1, 1000, &LoggingOptions::rate_limit_burst, true,
     "messages a call site may log at once"},
}};
constexpr std::array<ParamSpec<ThreadOptions>, 2> kThreadParams{{
    {"priority", "1", 0, 99, &ThreadOptions::priority, true,
     "SCHED_FIFO priority (1..99); 0 with policy other"},
    {"cpu", "1", -1, 1023, &ThreadOptions::cpu, true, "CPU to pin to (-1 = any)"},
}};

template <typename E>
struct EnumName {
  std::string_view name;
  E value;
};

constexpr std::array<EnumName<SourceKind>, 2> kSerialOrFile{
    {{"serial", SourceKind::kSerial}, {"file", SourceKind::kFile}}};
constexpr std::array<EnumName<SourceKind>, 2> kNtripOrSerial{
    {{"ntrip", SourceKind::kNtrip}, {"serial", SourceKind::kSerial}}};
constexpr std::array<EnumName<SourceKind>, 2> kUdpOrPcap{
    {{"udp", SourceKind::kUdp}, {"pcap", SourceKind::kPcap}}};
constexpr std::array<EnumName<SourceKind>, 2> kV4l2OrFile{
    {{"v4l2", SourceKind::kV4l2}, {"file", SourceKind::kFile}}};
constexpr std::array<EnumName<EstimatorMode>, 4> kModes{{{"auto", EstimatorMode::kAuto},
                                                         {"rtk", EstimatorMode::kRtk},
                                                         {"cr_wls", EstimatorMode::kCrWls},
                                                         {"wls", EstimatorMode::kWls}}};
constexpr std::array<EnumName<RtkAccept>, 3> kRtkAccepts{{{"dgnss", RtkAccept::kDgnss},
                                                          {"rtk_float", RtkAccept::kFloat},
                                                          {"rtk_fixed", RtkAccept::kFixed}}};
constexpr std::array<EnumName<NlosSource>, 3> kNlosSources{{{"lidar", NlosSource::kLidar},
                                                            {"camera", NlosSource::kCamera},
                                                            {"fused", NlosSource::kFused}}};
constexpr std::array<EnumName<SkySegmenterKind>, 2> kSegmenters{
    {{"unet", SkySegmenterKind::kUnet}, {"otsu", SkySegmenterKind::kOtsu}}};
constexpr std::array<EnumName<SchedPolicy>, 2> kPolicies{
    {{"other", SchedPolicy::kOther}, {"fifo", SchedPolicy::kFifo}}};
constexpr std::array<std::string_view, 7> kLogLevels{"trace", "debug",    "info", "warn",
                                                     "error", "critical", "off"};
constexpr std::array<std::string_view, 2> kVelodyneModels{"vlp16", "hdl32e"};
constexpr std::array<std::string_view, 2> kCanSinks{"socket", "candump"};

std::string format_number(double v) {
  // Whole numbers as integers (4000000, not 4e+06); others as the shortest exact text.
  if (v == std::floor(v) && std::fabs(v) < 1e15) return std::to_string(static_cast<long long>(v));
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

template <typename Options>
std::string range_text(const ParamSpec<Options>& s) {
  std::string t = "[" + format_number(s.min) + ", " + format_number(s.max) + "]";
  if (s.unit != "1") t += " " + std::string(s.unit);
  if (s.integer) t += " (integer)";
  return t;
}

std::string join(std::span<const std::string_view> names) {
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i > 0) out += ", ";
    out += names[i];
  }
  return out;
}

// Collects the first error; every accessor is a no-op once an error is recorded, so a section
// reads straight through and the caller checks once.
class Reader {
 public:
  explicit Reader(std::string_view origin) : origin_(origin) {}

  bool ok() const { return !error_.has_value(); }
  Error error() const { return *error_; }

  void fail(const YAML::Node& at, std::string_view path, const std::string& message) {
    if (error_) return;
    std::string where(origin_);
    const YAML::Mark mark = at.IsDefined() ? at.Mark() : YAML::Mark::null_mark();
    if (mark.line >= 0) {
      where += ":" + std::to_string(mark.line + 1) + ":" + std::to_string(mark.column + 1);
    }
    error_ = Error{where + ": " + std::string(path) + ": " + message};
  }

 private:
  std::string origin_;
  std::optional<Error> error_;
};

// YAML text is Unicode; a byte string that is not UTF-8 would print back differently.
bool valid_utf8(std::string_view s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    const int extra = c < 0x80           ? 0
                      : (c >> 5) == 0x6  ? 1
                      : (c >> 4) == 0xE  ? 2
                      : (c >> 3) == 0x1E ? 3
                                         : -1;
    if (extra < 0 || i + static_cast<std::size_t>(extra) >= s.size()) return false;
    std::uint32_t cp = extra == 0 ? c : c & (0x3F >> extra);
    for (int k = 1; k <= extra; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc >> 6) != 0x2) return false;
      cp = (cp << 6) | (cc & 0x3F);
    }
    // Overlong forms, UTF-16 surrogates and values past U+10FFFF are not UTF-8.
    static constexpr std::uint32_t kMin[] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[extra] || (cp >= 0xD800 && cp <= 0xDFFF) || cp > 0x10FFFF) return false;
    i += static_cast<std::size_t>(extra) + 1;
  }
  return true;
}

std::string describe_value(const YAML::Node& node) {
  if (node.IsScalar()) return "'" + node.Scalar() + "'";
  if (node.IsSequence()) return "a sequence";
  if (node.IsMap()) return "a mapping";
  return "null";
}

// One mapping in the document. Accessors register their key whether it is present or not, so
// finish() can reject every key nobody asked for and list the allowed ones.
class Section {
 public:
  // YAML::Node has no move constructor: a copy is a handle to the same tree.
  Section(Reader* reader, const YAML::Node& node, std::string path)
      : reader_(reader), node_(node), path_(std::move(path)) {
    if (!node_.IsDefined() || node_.IsNull()) return;
    if (!node_.IsMap()) {
      reader_->fail(node_, path_, "expected a mapping, got " + describe_value(node_));
      return;
    }
    std::vector<std::string> keys;
    for (const auto& kv : node_) {
      if (!kv.first.IsScalar()) {
        reader_->fail(kv.first, path_, "keys must be plain names");
        return;
      }
      const std::string& k = kv.first.Scalar();
      if (std::find(keys.begin(), keys.end(), k) != keys.end()) {
        reader_->fail(kv.first, path_ + "." + k, "duplicate key");
        return;
      }
      keys.push_back(k);
    }
    present_ = true;
  }

  std::string path(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }

  YAML::Node child(std::string_view key) {
    known_.push_back(key);
    if (!present_ || !reader_->ok()) return YAML::Node(YAML::NodeType::Undefined);
    return node_[std::string(key)];
  }

  void string(std::string_view key, std::string* out) {
    const YAML::Node n = child(key);
    if (!n.IsDefined()) return;
    if (n.IsNull()) {
      out->clear();
      return;
    }
    if (!n.IsScalar()) {
      reader_->fail(n, path(key), describe_value(n) + " is not a string");
      return;
    }
    if (!valid_utf8(n.Scalar())) {
      reader_->fail(n, path(key), "the value is not valid UTF-8");
      return;
    }
    *out = n.Scalar();
  }

  void string_choice(std::string_view key, std::span<const std::string_view> allowed,
                     std::string* out) {
    std::string v = *out;
    string(key, &v);
    if (!reader_->ok()) return;
    if (std::find(allowed.begin(), allowed.end(), v) == allowed.end()) {
      reader_->fail(node_[std::string(key)], path(key),
                    "'" + v + "' is not one of " + join(allowed));
      return;
    }
    *out = v;
  }

  void boolean(std::string_view key, bool* out) {
    const YAML::Node n = child(key);
    if (!n.IsDefined()) return;
    bool v = false;
    if (!n.IsScalar() || !YAML::convert<bool>::decode(n, v)) {
      reader_->fail(n, path(key), describe_value(n) + " is not a boolean (true | false)");
      return;
    }
    *out = v;
  }

  template <typename E, std::size_t N>
  void enumeration(std::string_view key, const std::array<EnumName<E>, N>& names, E* out) {
    const YAML::Node n = child(key);
    if (!n.IsDefined()) return;
    std::array<std::string_view, N> allowed{};
    for (std::size_t i = 0; i < N; ++i) allowed[i] = names[i].name;
    if (n.IsScalar()) {
      for (const auto& e : names) {
        if (n.Scalar() == e.name) {
          *out = e.value;
          return;
        }
      }
    }
    reader_->fail(n, path(key), describe_value(n) + " is not one of " + join(allowed));
  }

  template <typename Options>
  void numbers(std::span<const ParamSpec<Options>> specs, Options* out) {
    for (const auto& s : specs) {
      const YAML::Node n = child(s.key);
      if (!n.IsDefined()) continue;
      const std::string key_path = path(s.key);
      if (!n.IsScalar()) {
        reader_->fail(n, key_path,
                      describe_value(n) + " is not a number; allowed " + range_text(s));
        return;
      }
      const std::string& text = n.Scalar();
      // strtod also reads 0x hexadecimal, handy for CAN ids; nan and inf are refused below.
      char* end = nullptr;
      const double v = text.empty() ? 0.0 : std::strtod(text.c_str(), &end);
      if (text.empty() || end != text.c_str() + text.size() || !std::isfinite(v)) {
        reader_->fail(n, key_path, "'" + text + "' is not a number; allowed " + range_text(s));
        return;
      }
      if (s.integer && v != std::floor(v)) {
        reader_->fail(n, key_path, text + " is not a whole number; allowed " + range_text(s));
        return;
      }
      if (v < s.min || v > s.max) {
        reader_->fail(n, key_path, text + " outside " + range_text(s));
        return;
      }
      out->*(s.member) = v;
    }
  }

  void finish() {
    if (!present_ || !reader_->ok()) return;
    for (const auto& kv : node_) {
      const std::string& k = kv.first.Scalar();
      if (std::find(known_.begin(), known_.end(), k) == known_.end()) {
        reader_->fail(kv.first, path(k), "unknown key (allowed: " + join(known_) + ")");
        return;
      }
    }
  }

  const YAML::Node& node() const { return node_; }

 private:
  Reader* reader_;
  YAML::Node node_;
  std::string path_;
  bool present_ = false;
  std::vector<std::string_view> known_;
};

void require(Reader* r, Section& s, bool enabled, std::string_view key, const std::string& value,
             std::string_view why) {
  if (enabled && value.empty() && r->ok()) {
    r->fail(s.node()[std::string(key)].IsDefined() ? s.node()[std::string(key)] : s.node(),
            s.path(key), "required " + std::string(why));
  }
}

void read_ubx(Reader* r, const YAML::Node& n, UbxSourceOptions* o) {
  Section s(r, n, "sources.ubx");
  s.boolean("enabled", &o->enabled);
  s.enumeration("kind", kSerialOrFile, &o->kind);
  s.string("device", &o->device);
  s.string("path", &o->path);
  s.numbers(ubx_source_params(), o);
  s.finish();
  require(r, s, o->enabled && o->kind == SourceKind::kSerial, "device", o->device,
          "when kind is serial");
  require(r, s, o->enabled && o->kind == SourceKind::kFile, "path", o->path, "when kind is file");
}

void read_rtcm3(Reader* r, const YAML::Node& n, Rtcm3SourceOptions* o) {
  Section s(r, n, "sources.rtcm3");
  s.boolean("enabled", &o->enabled);
  s.enumeration("kind", kNtripOrSerial, &o->kind);
  s.string("host", &o->host);
  s.string("mountpoint", &o->mountpoint);
  s.string("user", &o->user);
  s.string("password_file", &o->password_file);
  s.string("device", &o->device);
  s.numbers(rtcm3_source_params(), o);
  s.finish();
  const bool ntrip = o->enabled && o->kind == SourceKind::kNtrip;
  require(r, s, ntrip, "host", o->host, "when kind is ntrip");
  require(r, s, ntrip, "mountpoint", o->mountpoint, "when kind is ntrip");
  require(r, s, o->enabled && o->kind == SourceKind::kSerial, "device", o->device,
          "when kind is serial");
}

void read_velodyne(Reader* r, const YAML::Node& n, VelodyneSourceOptions* o) {
  Section s(r, n, "sources.velodyne");
  s.boolean("enabled", &o->enabled);
  s.enumeration("kind", kUdpOrPcap, &o->kind);
  s.string_choice("model", kVelodyneModels, &o->model);
  s.string("bind_address", &o->bind_address);
  s.string("path", &o->path);
  s.string("calibration_path", &o->calibration_path);
  s.numbers(velodyne_source_params(), o);
  s.finish();
  require(r, s, o->enabled && o->kind == SourceKind::kPcap, "path", o->path, "when kind is pcap");
  if (r->ok() && o->data_port == o->position_port) {
    r->fail(s.node()["position_port"], s.path("position_port"),
            format_number(o->position_port) + " equals data_port; the two streams need two ports");
  }
}

void read_xsens(Reader* r, const YAML::Node& n, XsensSourceOptions* o) {
  Section s(r, n, "sources.xsens");
  s.boolean("enabled", &o->enabled);
  s.enumeration("kind", kSerialOrFile, &o->kind);
  s.string("device", &o->device);
  s.string("path", &o->path);
  s.numbers(xsens_source_params(), o);
  s.finish();
  require(r, s, o->enabled && o->kind == SourceKind::kSerial, "device", o->device,
          "when kind is serial");
  require(r, s, o->enabled && o->kind == SourceKind::kFile, "path", o->path, "when kind is file");
}

void read_cameras(Reader* r, const YAML::Node& n, std::vector<CameraSourceOptions>* out) {
  if (!n.IsDefined() || n.IsNull() || !r->ok()) return;
  if (!n.IsSequence()) {
    r->fail(n, "sources.cameras", "expected a sequence of cameras, got " + describe_value(n));
    return;
  }
  out->clear();
  for (std::size_t i = 0; i < n.size() && r->ok(); ++i) {
    CameraSourceOptions c;
    Section s(r, n[i], "sources.cameras[" + std::to_string(i) + "]");
    s.string("name", &c.name);
    s.enumeration("kind", kV4l2OrFile, &c.kind);
    s.string("device", &c.device);
    s.string("path", &c.path);
    s.numbers(camera_source_params(), &c);
    s.finish();
    require(r, s, true, "name", c.name, "for every camera");
    require(r, s, c.kind == SourceKind::kV4l2, "device", c.device, "when kind is v4l2");
    require(r, s, c.kind == SourceKind::kFile, "path", c.path, "when kind is file");
    for (const auto& other : *out) {
      if (r->ok() && other.name == c.name) {
        r->fail(n[i]["name"], s.path("name"), "'" + c.name + "' names two cameras");
      }
    }
    out->push_back(std::move(c));
  }
}

void read_estimator(Reader* r, const YAML::Node& n, const SourcesOptions& src,
                    EstimatorOptions* o) {
  Section s(r, n, "estimator");
  s.enumeration("mode", kModes, &o->mode);
  s.enumeration("rtk_accept", kRtkAccepts, &o->rtk_accept);
  s.enumeration("nlos_source", kNlosSources, &o->nlos_source);
  s.enumeration("camera_segmenter", kSegmenters, &o->camera_segmenter);
  s.string("camera_model_path", &o->camera_model_path);
  s.string("camera_fisheye", &o->camera_fisheye);
  s.string("systems", &o->systems);
  s.string("seeda_config", &o->seeda_config);
  s.boolean("fusion", &o->fusion);
  s.boolean("lio", &o->lio);
  s.boolean("rtk_lio", &o->rtk_lio);
  s.boolean("rtk_ig", &o->rtk_ig);
  s.numbers(estimator_params(), o);
  s.finish();
  // The RTK-IG rung holds its own IMU window: the LIO rungs take their GNSS from another rung.
  if (r->ok() && o->rtk_ig && (o->rtk_lio || o->lio)) {
    const std::string_view other = o->rtk_lio ? "rtk_lio" : "lio";
    r->fail(s.node()["rtk_ig"], s.path("rtk_ig"),
            "true together with estimator." + std::string(other) +
                " true: choose one (rtk_ig solves RTK and the IMU in its own window; " +
                std::string(other) + " feeds the LIO from another rung)");
  }
  if (r->ok()) {
    const bool letters =
        !o->systems.empty() && o->systems.find_first_not_of("GRECJ") == std::string::npos;
    if (!letters) {
      r->fail(s.node()["systems"], s.path("systems"),
              "'" + o->systems + "' is not a set of constellation letters from GRECJ");
    }
  }
  // A sensor whose delay exceeds L would always be late: every input of it counted and lost.
  const std::array<std::tuple<bool, std::string_view, double>, 5> delays{{
      {src.ubx.enabled, "ubx_delay_ms", o->ubx_delay_ms},
      {src.rtcm3.enabled, "rtcm3_delay_ms", o->rtcm3_delay_ms},
      {src.velodyne.enabled, "velodyne_delay_ms", o->velodyne_delay_ms},
      {src.xsens.enabled, "xsens_delay_ms", o->xsens_delay_ms},
      {!src.cameras.empty(), "camera_delay_ms", o->camera_delay_ms},
  }};
  for (const auto& [enabled, key, delay] : delays) {
    // RTCM3 corrections are applied from the last complete set, they may lag L.
    if (!enabled || key == "rtcm3_delay_ms" || delay <= o->latency_ms || !r->ok()) continue;
    r->fail(s.node()[std::string(key)], s.path(key),
            format_number(delay) + " ms exceeds estimator.latency_ms " +
                format_number(o->latency_ms) + " ms (that sensor's inputs would always be late)");
  }
}

void read_dds(Reader* r, const YAML::Node& n, DdsOutputOptions* o) {
  Section s(r, n, "outputs.dds");
  s.boolean("enabled", &o->enabled);
  s.string("config_path", &o->config_path);
  s.boolean("satellite_status", &o->satellite_status);
  s.numbers(dds_output_params(), o);
  s.finish();
}

void read_can(Reader* r, const YAML::Node& n, CanOutputOptions* o) {
  Section s(r, n, "outputs.can");
  s.boolean("enabled", &o->enabled);
  s.string_choice("sink", kCanSinks, &o->sink);
  s.string("candump_path", &o->candump_path);
  s.string("bus", &o->bus);
  s.boolean("fd", &o->fd);
  s.boolean("extended_ids", &o->extended_ids);
  s.numbers(can_output_params(), o);
  s.finish();
  require(r, s, o->enabled && o->sink == "candump", "candump_path", o->candump_path,
          "when sink is candump");
  if (!r->ok()) return;
  // IFNAMSIZ is 16 including the terminator.
  if (o->bus.empty() || o->bus.size() > 15) {
    r->fail(s.node()["bus"], s.path("bus"),
            "'" + o->bus + "' is not a network interface name (1 to 15 characters)");
    return;
  }
  const std::array<std::pair<std::string_view, double>, 6> ids{{{"position_id", o->position_id},
                                                                {"altitude_id", o->altitude_id},
                                                                {"velocity_id", o->velocity_id},
                                                                {"accuracy_id", o->accuracy_id},
                                                                {"status_id", o->status_id},
                                                                {"integrity_id", o->integrity_id}}};
  for (std::size_t i = 0; i < ids.size() && r->ok(); ++i) {
    const auto& [key, id] = ids[i];
    if (!o->extended_ids && id > 0x7FF) {
      r->fail(s.node()[std::string(key)], s.path(key),
              format_number(id) +
                  " outside [0, 2047] (11-bit id; set extended_ids: true for "
                  "29-bit ids)");
    }
    for (std::size_t j = 0; j < i && r->ok(); ++j) {
      if (ids[j].second == id) {
        r->fail(s.node()[std::string(key)], s.path(key),
                format_number(id) + " is already used by outputs.can." + std::string(ids[j].first));
      }
    }
  }
}

void read_json(Reader* r, const YAML::Node& n, JsonOutputOptions* o) {
  Section s(r, n, "outputs.json");
  s.boolean("enabled", &o->enabled);
  s.string("path", &o->path);
  s.boolean("wall_times", &o->wall_times);
  s.boolean("health", &o->health);
  s.finish();
  require(r, s, o->enabled, "path", o->path, "when enabled");
}

bool valid_nmea_target(const std::string& t) {
  const auto colon = t.find(':');
  if (colon == std::string::npos || colon + 1 >= t.size()) return false;
  const std::string kind = t.substr(0, colon);
  const std::string rest = t.substr(colon + 1);
  if (kind == "serial" || kind == "pty" || kind == "file") return rest[0] == '/';
  if (kind != "tcp") return false;
  const auto port_colon = rest.rfind(':');
  if (port_colon == std::string::npos || port_colon == 0) return false;
  const std::string port = rest.substr(port_colon + 1);
  int p = 0;
  const auto res = std::from_chars(port.data(), port.data() + port.size(), p);
  return res.ec == std::errc() && res.ptr == port.data() + port.size() && p >= 1 && p <= 65535;
}

void read_nmea(Reader* r, const YAML::Node& n, NmeaOutputOptions* o) {
  Section s(r, n, "outputs.nmea");
  s.boolean("enabled", &o->enabled);
  s.string("target", &o->target);
  s.string("geoid_path", &o->geoid_path);
  s.numbers(nmea_output_params(), o);
  s.finish();
  if (r->ok() && !valid_nmea_target(o->target)) {
    r->fail(s.node()["target"].IsDefined() ? s.node()["target"] : s.node(), s.path("target"),
            "'" + o->target +
                "' is not serial:/dev/..., tcp:<address>:<port 1..65535>, pty:/<path> or "
                "file:/<path>");
  }
}

void read_thread(Reader* r, const YAML::Node& n, const std::string& path, ThreadOptions* o) {
  Section s(r, n, path);
  s.enumeration("policy", kPolicies, &o->policy);
  s.numbers(thread_params(), o);
  s.finish();
  if (!r->ok()) return;
  if (o->policy == SchedPolicy::kFifo && o->priority < 1) {
    r->fail(s.node()["priority"].IsDefined() ? s.node()["priority"] : s.node(), s.path("priority"),
            format_number(o->priority) + " outside [1, 99] with policy fifo");
  } else if (o->policy == SchedPolicy::kOther && o->priority != 0) {
    r->fail(s.node()["priority"], s.path("priority"),
            format_number(o->priority) + " needs policy fifo (policy other takes priority 0)");
  }
}

void read_threads(Reader* r, const YAML::Node& n, ThreadsOptions* o) {
  Section s(r, n, "threads");
  const std::array<std::pair<std::string_view, ThreadOptions*>, 8> threads{{
      {"ubx", &o->ubx},
      {"rtcm3", &o->rtcm3},
      {"velodyne", &o->velodyne},
      {"xsens", &o->xsens},
      {"camera", &o->camera},
      {"estimator", &o->estimator},
      {"publisher", &o->publisher},
      {"lidar", &o->lidar},
  }};
  for (const auto& [key, t] : threads) read_thread(r, s.child(key), s.path(key), t);
  s.boolean("lock_memory", &o->lock_memory);
  s.finish();
}

// ---- printing ----

template <typename Options>
void emit_numbers(YAML::Emitter& e, std::span<const ParamSpec<Options>> specs, const Options& o) {
  for (const auto& s : specs) {
    const double v = o.*(s.member);
    e << YAML::Key << std::string(s.key) << YAML::Value;
    if (s.integer) {
      e << static_cast<long long>(v);
    } else {
      e << format_number(v);
    }
    e << YAML::Comment(range_text(s));
  }
}

void emit(YAML::Emitter& e, std::string_view key, std::string_view v) {
  // Quoted so that an empty string or "0x300"-like text reads back as the same string.
  e << YAML::Key << std::string(key) << YAML::Value << YAML::DoubleQuoted << std::string(v);
}
void emit(YAML::Emitter& e, std::string_view key, bool v) {
  e << YAML::Key << std::string(key) << YAML::Value << YAML::TrueFalseBool << v;
}

}  // namespace

std::span<const ParamSpec<UbxSourceOptions>> ubx_source_params() { return kUbxParams; }
std::span<const ParamSpec<Rtcm3SourceOptions>> rtcm3_source_params() { return kRtcm3Params; }
std::span<const ParamSpec<VelodyneSourceOptions>> velodyne_source_params() {
  return kVelodyneParams;
}
std::span<const ParamSpec<XsensSourceOptions>> xsens_source_params() { return kXsensParams; }
std::span<const ParamSpec<CameraSourceOptions>> camera_source_params() { return kCameraParams; }
std::span<const ParamSpec<EstimatorOptions>> estimator_params() { return kEstimatorParams; }
std::span<const ParamSpec<DdsOutputOptions>> dds_output_params() { return kDdsParams; }
std::span<const ParamSpec<CanOutputOptions>> can_output_params() { return kCanParams; }
std::span<const ParamSpec<NmeaOutputOptions>> nmea_output_params() { return kNmeaParams; }
std::span<const ParamSpec<LoggingOptions>> logging_params() { return kLoggingParams; }
std::span<const ParamSpec<ThreadOptions>> thread_params() { return kThreadParams; }

Result<DaemonConfig> parse_daemon_config(std::string_view yaml_text, std::string_view origin) {
  Reader r(origin);
  YAML::Node root;
  // yaml-cpp reports syntax errors by exception; this start-up path turns them into an Error.
  try {
    root = YAML::Load(std::string(yaml_text));
  } catch (const YAML::Exception& ex) {
    std::string where(origin);
    if (ex.mark.line >= 0) {
      where += ":" + std::to_string(ex.mark.line + 1) + ":" + std::to_string(ex.mark.column + 1);
    }
    return Error{where + ": YAML syntax: " + ex.msg};
  }
  DaemonConfig c;
  try {
    Section top(&r, root, "");
    {
      Section src(&r, top.child("sources"), "sources");
      read_ubx(&r, src.child("ubx"), &c.sources.ubx);
      read_rtcm3(&r, src.child("rtcm3"), &c.sources.rtcm3);
      read_velodyne(&r, src.child("velodyne"), &c.sources.velodyne);
      read_xsens(&r, src.child("xsens"), &c.sources.xsens);
      read_cameras(&r, src.child("cameras"), &c.sources.cameras);
      src.finish();
    }
    read_estimator(&r, top.child("estimator"), c.sources, &c.estimator);
    {
      Section in(&r, top.child("integrity"), "integrity");
      in.numbers(integrity_params(), &c.integrity);
      in.boolean("inflate_covariance", &c.integrity.inflate_covariance);
      in.string("overbound_table", &c.integrity_overbound_table);
      if (r.ok()) {
        std::string error;
        if (!resolve_overbound_table(c.integrity_overbound_table, &c.integrity.nominal, &error)) {
          r.fail(in.node()["overbound_table"], "integrity.overbound_table",
                 "'" + c.integrity_overbound_table + "': " + error);
        }
      }
      in.finish();
    }
    {
      Section out(&r, top.child("outputs"), "outputs");
      read_dds(&r, out.child("dds"), &c.outputs.dds);
      read_can(&r, out.child("can"), &c.outputs.can);
      read_nmea(&r, out.child("nmea"), &c.outputs.nmea);
      read_json(&r, out.child("json"), &c.outputs.json);
      out.finish();
    }
    {
      Section log(&r, top.child("logging"), "logging");
      log.string_choice("level", kLogLevels, &c.logging.level);
      log.numbers(logging_params(), &c.logging);
      log.finish();
    }
    read_threads(&r, top.child("threads"), &c.threads);
    top.finish();
  } catch (const YAML::Exception& ex) {
    // Not expected (every access checks the node type first); kept so a yaml-cpp surprise is
    // an error message, not a crash at start-up.
    return Error{std::string(origin) + ": " + ex.what()};
  }
  if (!r.ok()) return r.error();
  return c;
}

bool load_overbound_table(const std::string& path, OverboundTable* out, std::string* error) {
  constexpr std::uintmax_t kMaxBytes = 1 << 20;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    *error = "not a readable file";
    return false;
  }
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec || size > kMaxBytes) {
    *error = ec ? "cannot read its size" : "larger than 1 MiB";
    return false;
  }
  std::ifstream in(path, std::ios::binary);
  std::string text(static_cast<std::size_t>(size), '\0');
  if (!in.read(text.data(), static_cast<std::streamsize>(size))) {
    *error = "cannot be read";
    return false;
  }
  return parse_overbound_table(text, out, error);
}

bool resolve_overbound_table(const std::string& value, OverboundTable* out, std::string* error) {
  if (value.empty() || value == kOverboundTableNone) {
    *out = OverboundTable{};
    return true;
  }
  if (value == kOverboundTableDefault) {
    return parse_overbound_table(default_overbound_table_csv(), out, error);
  }
  return load_overbound_table(value, out, error);
}

const IntegrityOptions& default_integrity_options() {
  static const IntegrityOptions kDefaults = [] {
    IntegrityOptions o;
    std::string error;
    // The compiled-in table is checked by its test (ConfigLoader.DefaultOverboundTable...); a
    // table that did not parse would leave the weights alone, never a half-read table.
    if (!parse_overbound_table(default_overbound_table_csv(), &o.nominal, &error)) {
      o.nominal = OverboundTable{};
    }
    o.inflate_covariance = true;
    return o;
  }();
  return kDefaults;
}

Result<DaemonConfig> load_daemon_config(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{path + ": cannot open"};
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return Error{path + ": read error"};
  return parse_daemon_config(text.str(), path);
}

std::string format_daemon_config(const DaemonConfig& c) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  e << YAML::Key << "sources" << YAML::Value << YAML::BeginMap;
  {
    const auto& o = c.sources.ubx;
    e << YAML::Key << "ubx" << YAML::Value << YAML::BeginMap;
    emit(e, "enabled", o.enabled);
    emit(e, "kind", to_string(o.kind));
    emit(e, "device", o.device);
    emit(e, "path", o.path);
    emit_numbers(e, ubx_source_params(), o);
    e << YAML::EndMap;
  }
  {
    const auto& o = c.sources.rtcm3;
    e << YAML::Key << "rtcm3" << YAML::Value << YAML::BeginMap;
    emit(e, "enabled", o.enabled);
    emit(e, "kind", to_string(o.kind));
    emit(e, "host", o.host);
    emit(e, "mountpoint", o.mountpoint);
    emit(e, "user", o.user);
    emit(e, "password_file", o.password_file);
    emit(e, "device", o.device);
    emit_numbers(e, rtcm3_source_params(), o);
    e << YAML::EndMap;
  }
  {
    const auto& o = c.sources.velodyne;
    e << YAML::Key << "velodyne" << YAML::Value << YAML::BeginMap;
    emit(e, "enabled", o.enabled);
    emit(e, "kind", to_string(o.kind));
    emit(e, "model", o.model);
    emit(e, "bind_address", o.bind_address);
    emit(e, "path", o.path);
    emit(e, "calibration_path", o.calibration_path);
    emit_numbers(e, velodyne_source_params(), o);
    e << YAML::EndMap;
  }
  {
    const auto& o = c.sources.xsens;
    e << YAML::Key << "xsens" << YAML::Value << YAML::BeginMap;
    emit(e, "enabled", o.enabled);
    emit(e, "kind", to_string(o.kind));
    emit(e, "device", o.device);
    emit(e, "path", o.path);
    emit_numbers(e, xsens_source_params(), o);
    e << YAML::EndMap;
  }
  e << YAML::Key << "cameras" << YAML::Value << YAML::BeginSeq;
  for (const auto& cam : c.sources.cameras) {
    e << YAML::BeginMap;
    emit(e, "name", cam.name);
    emit(e, "kind", to_string(cam.kind));
    emit(e, "device", cam.device);
    emit(e, "path", cam.path);
    emit_numbers(e, camera_source_params(), cam);
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  e << YAML::EndMap;

  e << YAML::Key << "estimator" << YAML::Value << YAML::BeginMap;
  emit(e, "mode", to_string(c.estimator.mode));
  emit(e, "rtk_accept", to_string(c.estimator.rtk_accept));
  emit(e, "nlos_source", to_string(c.estimator.nlos_source));
  emit(e, "camera_segmenter", to_string(c.estimator.camera_segmenter));
  emit(e, "camera_model_path", c.estimator.camera_model_path);
  emit(e, "camera_fisheye", c.estimator.camera_fisheye);
  emit(e, "systems", c.estimator.systems);
  emit(e, "seeda_config", c.estimator.seeda_config);
  emit(e, "fusion", c.estimator.fusion);
  emit(e, "lio", c.estimator.lio);
  emit(e, "rtk_lio", c.estimator.rtk_lio);
  emit(e, "rtk_ig", c.estimator.rtk_ig);
  emit_numbers(e, estimator_params(), c.estimator);
  e << YAML::EndMap;

  e << YAML::Key << "integrity" << YAML::Value << YAML::BeginMap;
  emit_numbers(e, integrity_params(), c.integrity);
  emit(e, "inflate_covariance", c.integrity.inflate_covariance);
  emit(e, "overbound_table", c.integrity_overbound_table);
  e << YAML::EndMap;

  e << YAML::Key << "outputs" << YAML::Value << YAML::BeginMap;
  {
    const auto& o = c.outputs.dds;
    e << YAML::Key << "dds" << YAML::Value << YAML::BeginMap;
    emit(e, "enabled", o.enabled);
    emit(e, "config_path", o.config_path);
    emit(e, "satellite_status", o.satellite_status);
    emit_numbers(e, dds_output_params(), o);
    e << YAML::EndMap;
  }
  {
    const auto& o = c.outputs.can;
    e << YAML::Key << "can" << YAML::Value << YAML::BeginMap;
    emit(e, "enabled", o.enabled);
    emit(e, "sink", o.sink);
    emit(e, "candump_path", o.candump_path);
    emit(e, "bus", o.bus);
    emit(e, "fd", o.fd);
    emit(e, "extended_ids", o.extended_ids);
    emit_numbers(e, can_output_params(), o);
    e << YAML::EndMap;
  }
  {
    const auto& o = c.outputs.nmea;
    e << YAML::Key << "nmea" << YAML::Value << YAML::BeginMap;
    emit(e, "enabled", o.enabled);
    emit(e, "target", o.target);
    emit(e, "geoid_path", o.geoid_path);
    emit_numbers(e, nmea_output_params(), o);
    e << YAML::EndMap;
  }
  {
    const auto& o = c.outputs.json;
    e << YAML::Key << "json" << YAML::Value << YAML::BeginMap;
    emit(e, "enabled", o.enabled);
    emit(e, "path", o.path);
    emit(e, "wall_times", o.wall_times);
    emit(e, "health", o.health);
    e << YAML::EndMap;
  }
  e << YAML::EndMap;

  e << YAML::Key << "logging" << YAML::Value << YAML::BeginMap;
  emit(e, "level", c.logging.level);
  emit_numbers(e, logging_params(), c.logging);
  e << YAML::EndMap;

  e << YAML::Key << "threads" << YAML::Value << YAML::BeginMap;
  const std::array<std::pair<std::string_view, const ThreadOptions*>, 8> threads{{
      {"ubx", &c.threads.ubx},
      {"rtcm3", &c.threads.rtcm3},
      {"velodyne", &c.threads.velodyne},
      {"xsens", &c.threads.xsens},
      {"camera", &c.threads.camera},
      {"estimator", &c.threads.estimator},
      {"publisher", &c.threads.publisher},
      {"lidar", &c.threads.lidar},
  }};
  for (const auto& [key, t] : threads) {
    e << YAML::Key << std::string(key) << YAML::Value << YAML::BeginMap;
    emit(e, "policy", to_string(t->policy));
    emit_numbers(e, thread_params(), *t);
    e << YAML::EndMap;
  }
  emit(e, "lock_memory", c.threads.lock_memory);
  e << YAML::EndMap;
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

}  // namespace canyon
