// Velodyne packet decoding: firing tables, precision azimuth, revolution assembly, NMEA.
#include "drivers/velodyne/velodyne_parser.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "drivers/velodyne/velodyne_time.h"

namespace canyon {
namespace {

constexpr int kCentidegPerTurn = 36000;
constexpr int kBlockBytes = 100;
constexpr std::size_t kStampOffset = 1200;
constexpr std::size_t kReturnModeOffset = 1204;
constexpr std::size_t kProductOffset = 1205;
constexpr std::size_t kPosStampOffset = 198;  // 0xC6
constexpr std::size_t kPosPpsOffset = 202;    // 0xCA
constexpr std::size_t kPosNmeaOffset = 206;   // 0xCE, 128 bytes
// Between two blocks the head turns < 0.7 deg even at 1200 rpm; more means a corrupt azimuth.
constexpr std::int32_t kMaxBlockStepCdeg = 500;
// A stamp step beyond one second is a clock jump or an outage, not a run of lost packets.
constexpr std::int64_t kResyncUs = 1'000'000;

std::uint16_t le16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
std::uint32_t le32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

// Parses an unsigned decimal of exactly `n` digits.
bool digits(std::string_view s, std::size_t at, std::size_t n, int* out) {
  if (at + n > s.size()) return false;
  int v = 0;
  for (std::size_t i = at; i < at + n; ++i) {
    if (s[i] < '0' || s[i] > '9') return false;
    v = v * 10 + (s[i] - '0');
  }
  *out = v;
  return true;
}

// "ddmm.mmmm" / "dddmm.mmmm" + hemisphere -> signed degrees.
bool nmea_angle(std::string_view v, std::string_view hemi, int deg_digits, double* out) {
  int deg = 0;
  if (!digits(v, 0, static_cast<std::size_t>(deg_digits), &deg)) return false;
  double minutes = 0.0;
  double scale = 0.0;
  bool dot = false;
  std::size_t n = 0;
  for (std::size_t i = static_cast<std::size_t>(deg_digits); i < v.size(); ++i) {
    const char c = v[i];
    if (c == '.' && !dot) {
      dot = true;
      scale = 0.1;
    } else if (c >= '0' && c <= '9') {
      if (dot) {
        minutes += (c - '0') * scale;
        scale *= 0.1;
      } else {
        minutes = minutes * 10 + (c - '0');
      }
      ++n;
    } else {
      return false;
    }
  }
  if (n < 2 || minutes >= 60.0) return false;
  double a = deg + minutes / 60.0;
  if (hemi == "S" || hemi == "W") {
    a = -a;
  } else if (hemi != "N" && hemi != "E") {
    return false;
  }
  *out = a;
  return true;
}

// Fills the RMC fields of `pos` from its sentence (checksum already verified by the caller).
void parse_rmc(VelodynePosition* pos) {
  const std::string_view s = pos->nmea();
  if (s.size() < 7 || s.substr(3, 3) != "RMC") return;
  std::string_view f[13];
  std::size_t nf = 0;
  std::size_t start = 1;
  const std::size_t star = s.find('*');
  const std::size_t end = star == std::string_view::npos ? s.size() : star;
  for (std::size_t i = 1; i <= end && nf < 13; ++i) {
    if (i == end || s[i] == ',') {
      f[nf++] = s.substr(start, i - start);
      start = i + 1;
    }
  }
  if (nf < 10) return;
  int hh = 0, mm = 0, ss = 0, dd = 0, mo = 0, yy = 0;
  if (!digits(f[1], 0, 2, &hh) || !digits(f[1], 2, 2, &mm) || !digits(f[1], 4, 2, &ss)) return;
  if (!digits(f[9], 0, 2, &dd) || !digits(f[9], 2, 2, &mo) || !digits(f[9], 4, 2, &yy)) return;
  if (hh > 23 || mm > 59 || ss > 60 || dd < 1 || dd > 31 || mo < 1 || mo > 12) return;
  double frac = 0.0;
  if (f[1].size() > 7 && f[1][6] == '.') {
    double scale = 0.1;
    for (std::size_t i = 7; i < f[1].size(); ++i) {
      if (f[1][i] < '0' || f[1][i] > '9') return;
      frac += (f[1][i] - '0') * scale;
      scale *= 0.1;
    }
  }
  CalendarTime cal;
  cal.year = yy < 80 ? 2000 + yy : 1900 + yy;  // NMEA's two-digit year, GPS era
  cal.month = mo;
  cal.day = dd;
  cal.hour = hh;
  cal.minute = mm;
  cal.second = ss + frac;
  pos->rmc_time = from_calendar(cal, TimeSystem::kUtc);
  pos->rmc = true;
  pos->rmc_valid = f[2] == "A";
  if (!nmea_angle(f[3], f[4], 2, &pos->lat_deg)) pos->lat_deg = 0.0;
  if (!nmea_angle(f[5], f[6], 3, &pos->lon_deg)) pos->lon_deg = 0.0;
}

// sin/cos per 0.01 deg of azimuth, the packets' resolution; one copy for every parser.
struct AzimuthTable {
  std::vector<float> cos;
  std::vector<float> sin;
};
const AzimuthTable& azimuth_table() {
  static const AzimuthTable table = [] {
    AzimuthTable t;
    t.cos.resize(kCentidegPerTurn);
    t.sin.resize(kCentidegPerTurn);
    for (int i = 0; i < kCentidegPerTurn; ++i) {
      const double a = i * 0.01 * std::numbers::pi / 180.0;
      t.cos[static_cast<std::size_t>(i)] = static_cast<float>(std::cos(a));
      t.sin[static_cast<std::size_t>(i)] = static_cast<float>(std::sin(a));
    }
    return t;
  }();
  return table;
}

}  // namespace

const char* velodyne_return_mode_name(VelodyneReturnMode mode) {
  switch (mode) {
    case VelodyneReturnMode::kStrongest:
      return "strongest";
    case VelodyneReturnMode::kLast:
      return "last";
    case VelodyneReturnMode::kDual:
      return "dual";
  }
  return "unknown";
}

const char* velodyne_time_source_name(VelodyneTimeSource source) {
  switch (source) {
    case VelodyneTimeSource::kNone:
      return "none";
    case VelodyneTimeSource::kGnss:
      return "gnss";
    case VelodyneTimeSource::kRmc:
      return "gprmc";
    case VelodyneTimeSource::kSensor:
      return "sensor";
    case VelodyneTimeSource::kReceive:
      return "receive";
  }
  return "?";
}

std::string VelodyneOptions::validate() const {
  auto outside = [](const char* key, double v, const char* range) {
    char buf[160];
    std::snprintf(buf, sizeof(buf), "%s: %g outside %s", key, v, range);
    return std::string(buf);
  };
  if (!(max_clock_offset_s > 0.0 && max_clock_offset_s <= 1800.0)) {
    return outside("max_clock_offset_s", max_clock_offset_s, "(0, 1800] s");
  }
  if (!(clock_warning_interval_s >= 0.0 && clock_warning_interval_s <= 86400.0)) {
    return outside("clock_warning_interval_s", clock_warning_interval_s, "[0, 86400] s");
  }
  return {};
}

const char* velodyne_pps_name(std::uint8_t pps_status) {
  switch (pps_status) {
    case 0:
      return "absent";
    case 1:
      return "synchronizing";
    case 2:
      return "locked";
    case 3:
      return "error";
    default:
      return "invalid";
  }
}

VelodyneTiming velodyne_timing(VelodyneModel model) {
  switch (model) {
    // HDL-32E manual: 32 firings 1.152 us apart, a 46.08 us cycle with recharge.
    case VelodyneModel::kHdl32e:
      return {46.08, 1.152, 1};
    // VLP-16 manual: 16 firings 2.304 us apart, 55.296 us cycle; two sequences per block.
    case VelodyneModel::kVlp16:
      return {55.296, 2.304, 2};
    case VelodyneModel::kUnknown:
      break;
  }
  return {};
}

double velodyne_firing_offset_us(VelodyneModel model, bool dual, int block, int channel) {
  const VelodyneTiming t = velodyne_timing(model);
  const int lasers = velodyne_laser_count(model);
  if (lasers == 0) return 0.0;
  // In dual-return mode blocks come in pairs (last, strongest) of the same firings.
  const int time_block = dual ? block / 2 : block;
  const int sequence = time_block * t.sequences_per_block + channel / lasers;
  return sequence * t.cycle_us + (channel % lasers) * t.step_us;
}

VelodyneParser::VelodyneParser(const VelodyneCalibration& calibration, VelodyneSink* sink,
                               const VelodyneOptions& options)
    : calib_(calibration), sink_(sink), options_(options) {
  assert(sink_ != nullptr);
  const AzimuthTable& az = azimuth_table();
  cos_az_ = az.cos.data();
  sin_az_ = az.sin.data();
  double cut = std::fmod(options_.cut_azimuth_deg, 360.0);
  if (cut < 0) cut += 360.0;
  cut_cdeg_ = static_cast<std::int32_t>(std::lround(cut * 100.0)) % kCentidegPerTurn;
  if (calib_.model != VelodyneModel::kUnknown) setup_tables_(calib_);
}

void VelodyneParser::setup_tables_(const VelodyneCalibration& calibration) {
  calib_ = calibration;
  lasers_ = velodyne_laser_count(calib_.model);
  assert(static_cast<int>(calib_.lasers.size()) == lasers_);
  const VelodyneTiming t = velodyne_timing(calib_.model);
  for (int dual = 0; dual < 2; ++dual) {
    packet_period_us_[dual] = (dual ? kVelodyneBlocksPerPacket / 2 : kVelodyneBlocksPerPacket) *
                              t.sequences_per_block * t.cycle_us;
    for (int b = 0; b < kVelodyneBlocksPerPacket; ++b) {
      for (int c = 0; c < kVelodyneChannelsPerBlock; ++c) {
        offset_ns_[dual][b][c] = static_cast<std::int32_t>(
            std::lround(velodyne_firing_offset_us(calib_.model, dual != 0, b, c) * 1000.0));
      }
    }
  }
  // Rings: lasers ranked by elevation, lowest first.
  std::vector<int> order(static_cast<std::size_t>(lasers_));
  for (int i = 0; i < lasers_; ++i) order[static_cast<std::size_t>(i)] = i;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return calib_.lasers[static_cast<std::size_t>(a)].vert_deg <
           calib_.lasers[static_cast<std::size_t>(b)].vert_deg;
  });
  std::uint16_t ring_of_laser[kVelodyneChannelsPerBlock] = {};
  for (int r = 0; r < lasers_; ++r)
    ring_of_laser[order[static_cast<std::size_t>(r)]] = static_cast<std::uint16_t>(r);
  const double block_us = t.sequences_per_block * t.cycle_us;
  for (int c = 0; c < kVelodyneChannelsPerBlock; ++c) {
    const int laser = c % lasers_;
    const VelodyneLaser& l = calib_.lasers[static_cast<std::size_t>(laser)];
    ring_of_[c] = ring_of_laser[laser];
    // Precision azimuth (manuals): the head keeps turning while a block's lasers fire.
    frac_[c] = static_cast<float>(velodyne_firing_offset_us(calib_.model, false, 0, c) / block_us);
    const double v = l.vert_deg * std::numbers::pi / 180.0;
    cos_vert_[c] = static_cast<float>(std::cos(v));
    sin_vert_[c] = static_cast<float>(std::sin(v));
    rot_cdeg_[c] = static_cast<std::int32_t>(std::lround(l.rot_deg * 100.0));
    dist_corr_m_[c] = static_cast<float>(l.dist_m);
    vert_off_m_[c] = static_cast<float>(l.vert_offset_m);
    horiz_off_m_[c] = static_cast<float>(l.horiz_offset_m);
  }
  const double lsb = calib_.distance_lsb_m;
  min_raw_ = std::max<std::uint32_t>(
      1, static_cast<std::uint32_t>(
             std::min(65536.0, std::ceil(std::max(0.0, options_.min_range_m) / lsb))));
  max_raw_ = static_cast<std::uint32_t>(
      std::min(65535.0, std::floor(std::max(0.0, options_.max_range_m) / lsb)));
  // One revolution at 300 rpm (the slowest setting), single return, so 5-20 Hz never grows it.
  const std::size_t firings_per_rev = static_cast<std::size_t>(0.2e6 / t.cycle_us) + 1;
  scan_.cloud.points.reserve(firings_per_rev * static_cast<std::size_t>(lasers_));
  scan_.cloud.rings = static_cast<std::uint16_t>(lasers_);
  scan_.model = calib_.model;
  tables_ready_ = true;
}

void VelodyneParser::set_gnss_reference(GnssTime t, std::int64_t rx_ns) {
  gnss_ref_ = t;
  gnss_ref_rx_ns_ = rx_ns;
  have_gnss_ref_ = true;
  gnss_ref_from_rmc_ = false;
  clock_untrusted_ = false;
}

void VelodyneParser::check_clock_(std::uint32_t stamp_us, std::int64_t rx_ns) {
  const std::optional<GnssTime> sensor = resolve_us_past_hour_unix(stamp_us, rx_ns);
  if (!sensor) return;
  // The packet leaves the sensor one packet period after its first firing (the stamp).
  const bool dual = mode_ == VelodyneReturnMode::kDual;
  const std::int64_t first_firing_rx_ns =
      rx_ns - static_cast<std::int64_t>(std::llround(packet_period_us_[dual] * 1000.0));
  const GnssTime receive = utc_ns_to_gpst(first_firing_rx_ns - kUnixToGpsEpochS * kNsPerSecond);
  clock_offset_ns_ = sensor->ns - receive.ns;
  ++stream_.clock_checks;
  const std::int64_t magnitude = clock_offset_ns_ < 0 ? -clock_offset_ns_ : clock_offset_ns_;
  stream_.clock_offset_max_abs_ns = std::max(stream_.clock_offset_max_abs_ns, magnitude);
  const auto bound_ns = static_cast<std::int64_t>(std::llround(options_.max_clock_offset_s * 1e9));
  if (magnitude <= bound_ns) return;
  ++stream_.clock_offset_exceeded;
  ++exceeded_since_warning_;
  clock_untrusted_ = true;
  const auto interval_ns =
      static_cast<std::int64_t>(std::llround(options_.clock_warning_interval_s * 1e9));
  if (warned_ && rx_ns - last_warning_rx_ns_ < interval_ns) return;
  VelodyneClockWarning w;
  w.rx_ns = rx_ns;
  w.offset_ns = clock_offset_ns_;
  w.bound_ns = bound_ns;
  w.packets = exceeded_since_warning_;
  w.stamping = options_.unsynced_time == VelodyneOptions::UnsyncedTime::kReceive
                   ? VelodyneTimeSource::kReceive
                   : VelodyneTimeSource::kSensor;
  warned_ = true;
  last_warning_rx_ns_ = rx_ns;
  exceeded_since_warning_ = 0;
  sink_->on_clock_warning(w);
}

bool VelodyneParser::resolve_(std::uint32_t stamp_us, std::int64_t rx_ns, GnssTime* out) const {
  std::optional<GnssTime> t;
  if (have_gnss_ref_) {
    t = resolve_us_past_hour_gnss(stamp_us, GnssTime{gnss_ref_.ns + (rx_ns - gnss_ref_rx_ns_)});
  } else if (rx_unix_utc_) {
    t = resolve_us_past_hour_unix(stamp_us, rx_ns);
  }
  if (!t) return false;
  *out = *t;
  return true;
}

void VelodyneParser::feed(std::span<const std::byte> datagram, std::int64_t rx_ns) {
  stats_.bytes += datagram.size();
  const auto* p = reinterpret_cast<const std::uint8_t*>(datagram.data());
  if (datagram.size() == kVelodyneDataPacketBytes) {
    decode_data_(p, rx_ns);
  } else if (datagram.size() == kVelodynePositionPacketBytes) {
    decode_position_(p, rx_ns);
  } else if (datagram.size() > kVelodyneDataPacketBytes) {
    ++stats_.oversize;
  } else {
    ++stats_.short_payload;
  }
}

void VelodyneParser::decode_position_(const std::uint8_t* p, std::int64_t rx_ns) {
  ++stats_.frames;
  ++stream_.position_packets;
  VelodynePosition& pos = position_;
  pos = VelodynePosition{};
  pos.rx_ns = rx_ns;
  pos.timestamp_us = le32(p + kPosStampOffset);
  pos.pps_status = p[kPosPpsOffset];
  std::size_t n = 0;
  while (n < pos.nmea_buf.size() && p[kPosNmeaOffset + n] != 0) {
    pos.nmea_buf[n] = static_cast<char>(p[kPosNmeaOffset + n]);
    ++n;
  }
  while (n > 0 && (pos.nmea_buf[n - 1] == '\r' || pos.nmea_buf[n - 1] == '\n')) --n;
  pos.nmea_len = static_cast<std::uint8_t>(n);
  const std::string_view s = pos.nmea();
  const std::size_t star = s.find('*');
  if (!s.empty() && s[0] == '$' && star != std::string_view::npos && star + 3 == s.size()) {
    std::uint8_t x = 0;
    for (std::size_t i = 1; i < star; ++i) x ^= static_cast<std::uint8_t>(s[i]);
    const int hi = hex_value(s[star + 1]);
    const int lo = hex_value(s[star + 2]);
    pos.nmea_checksum_ok = hi >= 0 && lo >= 0 && x == ((hi << 4) | lo);
  }
  if (pos.nmea_checksum_ok) {
    parse_rmc(&pos);
  } else if (!s.empty()) {
    ++stream_.bad_nmea;
  }
  // The RMC's time of day belongs to the last PPS edge, under a second before this packet:
  // well inside the half hour the top-of-hour resolution tolerates.
  if (options_.time_from_rmc && pos.rmc_valid && (!have_gnss_ref_ || gnss_ref_from_rmc_)) {
    gnss_ref_ = pos.rmc_time;
    gnss_ref_rx_ns_ = rx_ns;
    have_gnss_ref_ = true;
    gnss_ref_from_rmc_ = true;
    clock_untrusted_ = false;  // synced now: the sensor clock is the reference again
  }
  pos.has_time = pos.timestamp_us < kVelodyneUsPerHour && resolve_(pos.timestamp_us, rx_ns, &pos.t);
  ++stats_.decoded;
  sink_->on_position(pos);
}

void VelodyneParser::begin_scan_(std::uint32_t stamp_us, std::int32_t offset_ns, std::int64_t rx_ns,
                                 double azimuth_deg, bool complete) {
  scan_open_ = true;
  scan_t0_us_ = stamp_us;
  scan_t0_offset_ns_ = offset_ns;
  scan_t0_rx_ns_ = rx_ns;
  last_firing_dt_ns_ = 0;
  scan_.cloud.points.clear();
  scan_.return_mode = mode_;
  scan_.packets = 0;
  scan_.firings = 0;
  scan_.measurements = 0;
  scan_.packets_lost = 0;
  scan_.start_azimuth_deg = azimuth_deg;
  scan_.end_azimuth_deg = azimuth_deg;
  scan_.complete = complete;
  scan_.first_timestamp_us = static_cast<std::uint32_t>(
      (static_cast<std::int64_t>(stamp_us) + offset_ns / 1000) % kVelodyneUsPerHour);
  // The packet leaves the sensor after its last firing: back-date the receive time to the firing.
  const bool dual = mode_ == VelodyneReturnMode::kDual;
  scan_.cloud.t_start_mono_ns =
      rx_ns - static_cast<std::int64_t>(std::llround(packet_period_us_[dual] * 1000.0)) + offset_ns;
  GnssTime t0;
  scan_.cloud.has_gnss_time = resolve_(stamp_us, rx_ns, &t0);
  scan_.cloud.t_start = scan_.cloud.has_gnss_time ? GnssTime{t0.ns + offset_ns} : GnssTime{};
  scan_.clock_offset_ns = 0;
  if (have_gnss_ref_) {
    scan_.time_source = gnss_ref_from_rmc_ ? VelodyneTimeSource::kRmc : VelodyneTimeSource::kGnss;
  } else if (scan_.cloud.has_gnss_time) {
    scan_.time_source = VelodyneTimeSource::kSensor;
    scan_.clock_offset_ns = clock_offset_ns_;
    if (clock_untrusted_ && options_.unsynced_time == VelodyneOptions::UnsyncedTime::kReceive) {
      // The receive clock is UTC here (resolve_ used it): the first firing's receive time.
      scan_.cloud.t_start =
          utc_ns_to_gpst(scan_.cloud.t_start_mono_ns - kUnixToGpsEpochS * kNsPerSecond);
      scan_.time_source = VelodyneTimeSource::kReceive;
      ++stream_.receive_stamped_scans;
    }
  } else {
    scan_.time_source = VelodyneTimeSource::kNone;
  }
  packet_counted_ = false;
}

void VelodyneParser::emit_scan_() {
  if (!scan_open_) return;
  scan_open_ = false;
  scan_.duration_s = static_cast<double>(last_firing_dt_ns_) * 1e-9;
  ++stream_.scans;
  sink_->on_scan(scan_);
}

void VelodyneParser::reset() {
  have_prev_ = false;
  prev_stamp_us_ = 0;
  prev_last_az_ = 0;
  last_diff_cdeg_ = 0;
  prev_rel_cdeg_ = -1;
  scan_open_ = false;
  scan_.cloud.points.clear();
  have_gnss_ref_ = false;
  gnss_ref_from_rmc_ = false;
  clock_offset_ns_ = 0;
  clock_untrusted_ = false;
  warned_ = false;
  exceeded_since_warning_ = 0;
}

void VelodyneParser::flush() {
  if (!scan_open_) return;
  scan_.complete = false;  // it never reached the cut azimuth again
  emit_scan_();
}

void VelodyneParser::decode_data_(const std::uint8_t* p, std::int64_t rx_ns) {
  const std::uint8_t product = p[kProductOffset];
  const VelodyneModel model = velodyne_model_from_product_id(product);
  if (!tables_ready_) {
    if (model == VelodyneModel::kUnknown) {
      ++stats_.unknown;
      return;
    }
    setup_tables_(velodyne_factory_calibration(model));
  }
  // Firmware before 3.0.29 sends zero factory bytes: trust the calibration then.
  if (product != 0 && model != calib_.model) {
    ++stats_.unknown;
    ++stream_.model_mismatch;
    return;
  }
  for (int b = 0; b < kVelodyneBlocksPerPacket; ++b) {
    const std::uint8_t* blk = p + b * kBlockBytes;
    // The 0xEEFF block flag is the packet's only integrity check.
    if (blk[0] != 0xFF || blk[1] != 0xEE || le16(blk + 2) >= kCentidegPerTurn) {
      ++stats_.bad_checksum;
      return;
    }
  }
  const std::uint32_t stamp = le32(p + kStampOffset);
  if (stamp >= kVelodyneUsPerHour) {
    ++stats_.bad_checksum;
    return;
  }
  ++stats_.frames;
  const std::uint8_t mode_byte = p[kReturnModeOffset];
  const VelodyneReturnMode mode = mode_byte == 0x38   ? VelodyneReturnMode::kLast
                                  : mode_byte == 0x39 ? VelodyneReturnMode::kDual
                                                      : VelodyneReturnMode::kStrongest;
  if (mode != mode_) {
    // A packet layout change mid-revolution: close the scan rather than mix layouts.
    if (scan_open_) {
      scan_.complete = false;
      emit_scan_();
    }
    mode_ = mode;
    prev_rel_cdeg_ = -1;
  }
  const bool dual = mode == VelodyneReturnMode::kDual;
  const std::int32_t first_az = le16(p + 2);

  std::uint32_t lost = 0;
  if (have_prev_) {
    const std::int64_t d_us = velodyne_us_delta(prev_stamp_us_, stamp);
    if (d_us <= -kResyncUs || d_us >= kResyncUs) {
      // The sensor clock jumped (reboot, PPS lock acquired) or the link was down: not a loss
      // count anyone could use. Start over; the revolution in progress is cut short.
      ++stats_.resyncs;
      if (scan_open_) {
        scan_.complete = false;
        emit_scan_();
      }
      prev_rel_cdeg_ = -1;
    } else if (d_us <= 0) {
      ++stream_.out_of_order;  // duplicate or reordered datagram
      return;
    } else {
      const std::int64_t periods =
          std::llround(static_cast<double>(d_us) / packet_period_us_[dual]);
      if (periods >= 2) lost = static_cast<std::uint32_t>(periods - 1);
      const std::int32_t jump = (first_az - prev_last_az_ + kCentidegPerTurn) % kCentidegPerTurn;
      if (last_diff_cdeg_ > 0 && jump > 4 * last_diff_cdeg_) ++stream_.azimuth_gaps;
    }
  }
  stream_.packets_lost += lost;
  have_prev_ = true;
  prev_stamp_us_ = stamp;
  ++stream_.data_packets;
  if (!have_gnss_ref_ && rx_unix_utc_) check_clock_(stamp, rx_ns);
  if (scan_open_) scan_.packets_lost += lost;
  packet_counted_ = false;

  const VelodyneTiming timing = velodyne_timing(calib_.model);
  const int seqs = timing.sequences_per_block;
  const int step = dual ? 2 : 1;
  const int returns = dual ? 2 : 1;
  const float lsb = static_cast<float>(calib_.distance_lsb_m);
  for (int b = 0; b < kVelodyneBlocksPerPacket; b += step) {
    const std::uint8_t* blk = p + b * kBlockBytes;
    const std::int32_t az = le16(blk + 2);
    std::int32_t diff = last_diff_cdeg_;
    if (b + step < kVelodyneBlocksPerPacket) {
      const std::int32_t d =
          (le16(p + (b + step) * kBlockBytes + 2) - az + kCentidegPerTurn) % kCentidegPerTurn;
      if (d > 0 && d <= kMaxBlockStepCdeg) {
        diff = d;
        last_diff_cdeg_ = d;
      }
    }
    for (int s = 0; s < seqs; ++s) {
      const std::int32_t seq_az = (az + diff * s / seqs) % kCentidegPerTurn;
      const std::int32_t rel = (seq_az - cut_cdeg_ + kCentidegPerTurn) % kCentidegPerTurn;
      const int c0 = s * lasers_;
      const std::int32_t seq_offset_ns = offset_ns_[dual][b][c0];
      if (prev_rel_cdeg_ >= 0 && prev_rel_cdeg_ - rel > kCentidegPerTurn / 2) {
        emit_scan_();
        begin_scan_(stamp, seq_offset_ns, rx_ns, seq_az * 0.01, true);
      } else if (!scan_open_) {
        begin_scan_(stamp, seq_offset_ns, rx_ns, seq_az * 0.01, false);
      }
      prev_rel_cdeg_ = rel;
      if (!packet_counted_) {
        ++scan_.packets;
        packet_counted_ = true;
      }
      ++scan_.firings;
      scan_.measurements += static_cast<std::uint32_t>(lasers_ * returns);
      scan_.end_azimuth_deg = seq_az * 0.01;
      const std::int64_t base_dt_ns =
          velodyne_us_delta(scan_t0_us_, stamp) * 1000 - scan_t0_offset_ns_;
      last_firing_dt_ns_ = base_dt_ns + seq_offset_ns;
      for (int c = c0; c < c0 + lasers_; ++c) {
        std::int32_t a = az + static_cast<std::int32_t>(diff * frac_[c] + 0.5F) - rot_cdeg_[c];
        if (a < 0) a += kCentidegPerTurn;
        if (a >= kCentidegPerTurn) a -= kCentidegPerTurn;
        const float ca = cos_az_[a];
        const float sa = sin_az_[a];
        std::uint32_t first_raw = 0;
        std::uint8_t first_int = 0;
        for (int r = 0; r < returns; ++r) {
          const std::uint8_t* pt = p + (b + r) * kBlockBytes + 4 + c * 3;
          const std::uint32_t raw = le16(pt);
          const std::uint8_t intensity = pt[2];
          if (r == 0) {
            first_raw = raw;
            first_int = intensity;
          } else if (raw == first_raw && intensity == first_int) {
            continue;  // one echo only: the sensor repeats it in both blocks
          }
          if (raw < min_raw_ || raw > max_raw_) continue;
          const float dist = static_cast<float>(raw) * lsb + dist_corr_m_[c];
          const float xy = dist * cos_vert_[c] - vert_off_m_[c] * sin_vert_[c];
          const float xx = xy * sa - horiz_off_m_[c] * ca;
          const float yy = xy * ca + horiz_off_m_[c] * sa;
          LidarPoint& q = scan_.cloud.points.emplace_back();
          q.x_m = yy;  // manual's y (towards azimuth 0) is our forward x
          q.y_m = -xx;
          q.z_m = dist * sin_vert_[c] + vert_off_m_[c] * cos_vert_[c];
          q.intensity = static_cast<float>(intensity);
          q.dt_ns = static_cast<std::int32_t>(base_dt_ns + offset_ns_[dual][b][c]);
          q.ring = ring_of_[c];
          q.return_index = static_cast<std::uint8_t>(r);
        }
      }
    }
  }
  prev_last_az_ = le16(p + (kVelodyneBlocksPerPacket - 1) * kBlockBytes + 2);
  ++stats_.decoded;
}

}  // namespace canyon
