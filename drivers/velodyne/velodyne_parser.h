// Velodyne HDL-32E / VLP-16 packet decoder: data packets -> revolutions, position packets -> NMEA.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/lidar/point_cloud.h"
#include "core/time/gnss_time.h"
#include "drivers/common/parser_stats.h"
#include "drivers/velodyne/velodyne_calibration.h"

namespace canyon {

inline constexpr std::size_t kVelodyneDataPacketBytes = 1206;     // UDP payload, port 2368
inline constexpr std::size_t kVelodynePositionPacketBytes = 512;  // UDP payload, port 8308
inline constexpr std::uint16_t kVelodyneDataPort = 2368;
inline constexpr std::uint16_t kVelodynePositionPort = 8308;
inline constexpr int kVelodyneBlocksPerPacket = 12;
inline constexpr int kVelodyneChannelsPerBlock = 32;

// Return-mode factory byte (offset 0x04DE).
enum class VelodyneReturnMode : std::uint8_t { kStrongest = 0x37, kLast = 0x38, kDual = 0x39 };
const char* velodyne_return_mode_name(VelodyneReturnMode mode);

// PPS status byte of a VLP-16 position packet (the HDL-32E leaves it unused, 0).
const char* velodyne_pps_name(std::uint8_t pps_status);

// Firing timing from the user manuals, for one model: every laser of a firing sequence fires
// `step_us` after the previous one, a sequence (with recharge) lasts `cycle_us`.
struct VelodyneTiming {
  double cycle_us = 0.0;
  double step_us = 0.0;
  int sequences_per_block = 0;  // VLP-16 packs two 16-laser sequences into one 32-channel block
};
VelodyneTiming velodyne_timing(VelodyneModel model);
// Time of channel `channel` of block `block` after the packet's time stamp (manuals' tables).
double velodyne_firing_offset_us(VelodyneModel model, bool dual, int block, int channel);

struct VelodynePosition {
  std::int64_t rx_ns = 0;
  std::uint32_t timestamp_us = 0;  // sensor clock, microseconds past the hour
  std::uint8_t pps_status = 0;     // 0 absent, 1 synchronizing, 2 locked, 3 error (VLP-16)
  bool has_time = false;           // `t` resolved (see VelodyneParser time references)
  GnssTime t;                      // `timestamp_us` as an absolute GPST instant
  std::array<char, 128> nmea_buf{};
  std::uint8_t nmea_len = 0;
  bool nmea_checksum_ok = false;
  bool rmc = false;        // the sentence is an RMC with readable time and date
  bool rmc_valid = false;  // RMC status 'A'
  GnssTime rmc_time;       // RMC date + UTC time of day, as GPST
  double lat_deg = 0.0;
  double lon_deg = 0.0;
  std::string_view nmea() const { return {nmea_buf.data(), nmea_len}; }
};

// Where a scan's GnssTime came from.
enum class VelodyneTimeSource : std::uint8_t {
  kNone,     // no reference: the scan has no GnssTime
  kGnss,     // the sensor clock on an explicit GNSS reference (set_gnss_reference)
  kRmc,      // the sensor clock on the sensor's own $GPRMC position packets
  kSensor,   // the sensor clock placed in the receive clock's UTC hour (no sync seen)
  kReceive,  // the receive clock itself (no sync seen and the sensor clock disagreed)
};
const char* velodyne_time_source_name(VelodyneTimeSource source);

// One revolution (or the partial first/last one of a stream) in the sensor frame.
struct VelodyneScan {
  PointCloud cloud;  // rings sorted by elevation, 0 = lowest; dt_ns from the first firing
  VelodyneModel model = VelodyneModel::kUnknown;
  VelodyneReturnMode return_mode = VelodyneReturnMode::kStrongest;
  std::uint32_t first_timestamp_us = 0;  // sensor stamp of the first firing (past the hour)
  std::uint32_t packets = 0;             // data packets that contributed firings
  std::uint32_t firings = 0;             // firing sequences (each fires every laser once)
  std::uint32_t measurements = 0;        // return slots (firings x lasers x returns), empty too
  std::uint32_t packets_lost = 0;        // gaps in the time-stamp sequence inside the scan
  double start_azimuth_deg = 0.0;
  double end_azimuth_deg = 0.0;
  double duration_s = 0.0;  // first firing to last firing
  bool complete = false;    // began at the cut azimuth (a stream's first scan starts anywhere)
  VelodyneTimeSource time_source = VelodyneTimeSource::kNone;
  // Without sync (kSensor / kReceive): sensor clock minus receive clock at the first packet.
  std::int64_t clock_offset_ns = 0;
};

// The sensor clock disagrees with the receive clock by more than the bound while no sync source
// (GNSS reference, $GPRMC) is known. Reported at the first such packet, then at most once per
// VelodyneOptions::clock_warning_interval_s of receive time while it lasts.
struct VelodyneClockWarning {
  std::int64_t rx_ns = 0;
  std::int64_t offset_ns = 0;        // sensor minus receive time, this packet
  std::int64_t bound_ns = 0;         // VelodyneOptions::max_clock_offset_s
  std::uint64_t packets = 0;         // packets beyond the bound since the previous warning
  VelodyneTimeSource stamping = {};  // what the scans are stamped with from now on
};

// Counters beyond ParserStats: what the packet sequence says about the link.
struct VelodyneStreamStats {
  std::uint64_t data_packets = 0;
  std::uint64_t position_packets = 0;
  std::uint64_t scans = 0;
  std::uint64_t packets_lost = 0;    // from time-stamp gaps: round(gap / packet period) - 1
  std::uint64_t azimuth_gaps = 0;    // azimuth jumps between packets beyond a few block steps
  std::uint64_t out_of_order = 0;    // stamp up to 1 s before the previous one (dropped);
                                     // a larger jump either way restarts (ParserStats::resyncs)
  std::uint64_t model_mismatch = 0;  // product ID differs from the calibration's model
  std::uint64_t bad_nmea = 0;        // position packet whose sentence fails its checksum
  // Without sync: data packets compared with the receive clock, those beyond the bound, the
  // largest |sensor - receive| seen, and scans stamped by the receive clock.
  std::uint64_t clock_checks = 0;
  std::uint64_t clock_offset_exceeded = 0;
  std::int64_t clock_offset_max_abs_ns = 0;
  std::uint64_t receive_stamped_scans = 0;
};

class VelodyneSink {
 public:
  virtual ~VelodyneSink() = default;
  virtual void on_scan(const VelodyneScan& scan) = 0;
  virtual void on_position(const VelodynePosition& position) = 0;
  // The thin source logs this (the parser does no I/O); rate-limited by the parser.
  virtual void on_clock_warning(const VelodyneClockWarning& /*warning*/) {}
};

struct VelodyneOptions {
  double min_range_m = 0.0;  // returns nearer than this are dropped (no-returns always are)
  double max_range_m = 200.0;
  double cut_azimuth_deg = 0.0;  // a revolution ends when the firing azimuth passes this
  // Without another reference, take absolute time from the sensor's own $GPRMC position packets.
  bool time_from_rmc = true;
  // Without any sync source (no GNSS reference, no $GPRMC seen) and with a UTC receive clock (a
  // pcap replay), the sensor's "microseconds past the hour" count is compared with each data
  // packet's receive time: a sensor without GPS input counts from power-on, so its stamps can be
  // anywhere in the hour. Beyond max_clock_offset_s the sensor clock is not trusted: kReceive
  // stamps the scans by the receive clock (back-dated to the firing), kSensor keeps the sensor's
  // time; both report on_clock_warning and count.
  enum class UnsyncedTime : std::uint8_t { kReceive, kSensor };
  UnsyncedTime unsynced_time = UnsyncedTime::kReceive;
  double max_clock_offset_s = 0.1;         // valid: (0, 1800]
  double clock_warning_interval_s = 60.0;  // of receive time; valid: >= 0
  // Empty when valid, else "key: value outside [min, max] unit" for the first bad field.
  std::string validate() const;
};

// Decodes datagrams (one UDP payload per feed) from one sensor. Tables (firing time offsets,
// interpolation fractions, elevation sin/cos, azimuth sin/cos per 0.01 deg) are built once from
// the calibration; feed() allocates nothing once the scan buffer has grown to one revolution.
class VelodyneParser {
 public:
  // A calibration with model kUnknown picks the factory table of the first packet's product ID.
  VelodyneParser(const VelodyneCalibration& calibration, VelodyneSink* sink,
                 const VelodyneOptions& options = {});

  // One UDP payload: 1206 bytes = data packet, 512 = position packet; rx_ns is its receive time.
  void feed(std::span<const std::byte> datagram, std::int64_t rx_ns);
  // Emits the scan in progress (end of a replay) as incomplete.
  void flush();
  // Forgets the stream (scan in progress, packet sequence, time references) but keeps the
  // tables and counters: a replay restarting from its first packet.
  void reset();

  // Time references for "microseconds past the hour", in this order of precedence: an explicit
  // GNSS reference, else the sensor's own $GPRMC (options.time_from_rmc), else the receive clock
  // when it is Unix UTC (replay: rx_ns is the pcap stamp). Without any, scans carry no GnssTime.
  void set_rx_clock_is_unix_utc(bool on) { rx_unix_utc_ = on; }
  // Live: GNSS time `t` was valid at receive-clock time `rx_ns` (e.g. from a PPS / TIM-TP pair).
  void set_gnss_reference(GnssTime t, std::int64_t rx_ns);

  const ParserStats& stats() const { return stats_; }
  const VelodyneStreamStats& stream_stats() const { return stream_; }
  const VelodyneCalibration& calibration() const { return calib_; }

 private:
  void setup_tables_(const VelodyneCalibration& calibration);
  void decode_data_(const std::uint8_t* p, std::int64_t rx_ns);
  void decode_position_(const std::uint8_t* p, std::int64_t rx_ns);
  void begin_scan_(std::uint32_t stamp_us, std::int32_t offset_ns, std::int64_t rx_ns,
                   double azimuth_deg, bool complete);
  void emit_scan_();
  bool resolve_(std::uint32_t stamp_us, std::int64_t rx_ns, GnssTime* out) const;
  // Without sync: compares one data packet's stamp with its receive time (counts, warns).
  void check_clock_(std::uint32_t stamp_us, std::int64_t rx_ns);

  VelodyneCalibration calib_;
  VelodyneSink* sink_;
  VelodyneOptions options_;
  bool tables_ready_ = false;

  // PacketFormat-style tables.
  int lasers_ = 0;
  double packet_period_us_[2] = {0.0, 0.0};  // [dual]
  std::int32_t offset_ns_[2][kVelodyneBlocksPerPacket][kVelodyneChannelsPerBlock] = {};
  float frac_[kVelodyneChannelsPerBlock] = {};  // share of the block's azimuth step
  std::uint16_t ring_of_[kVelodyneChannelsPerBlock] = {};
  float cos_vert_[kVelodyneChannelsPerBlock] = {};
  float sin_vert_[kVelodyneChannelsPerBlock] = {};
  std::int32_t rot_cdeg_[kVelodyneChannelsPerBlock] = {};
  float dist_corr_m_[kVelodyneChannelsPerBlock] = {};
  float vert_off_m_[kVelodyneChannelsPerBlock] = {};
  float horiz_off_m_[kVelodyneChannelsPerBlock] = {};
  std::uint32_t min_raw_ = 1;
  std::uint32_t max_raw_ = 0xFFFF;
  std::int32_t cut_cdeg_ = 0;
  const float* cos_az_ = nullptr;  // shared tables, 36000 entries, one per 0.01 deg
  const float* sin_az_ = nullptr;

  // Stream state.
  bool have_prev_ = false;
  std::uint32_t prev_stamp_us_ = 0;
  std::int32_t prev_last_az_ = 0;
  std::int32_t last_diff_cdeg_ = 0;
  std::int32_t prev_rel_cdeg_ = -1;
  VelodyneReturnMode mode_ = VelodyneReturnMode::kStrongest;

  bool scan_open_ = false;
  std::uint32_t scan_t0_us_ = 0;
  std::int32_t scan_t0_offset_ns_ = 0;
  std::int64_t scan_t0_rx_ns_ = 0;
  std::int64_t last_firing_dt_ns_ = 0;
  bool packet_counted_ = false;
  VelodyneScan scan_;

  bool rx_unix_utc_ = false;
  bool have_gnss_ref_ = false;
  bool gnss_ref_from_rmc_ = false;
  GnssTime gnss_ref_;
  std::int64_t gnss_ref_rx_ns_ = 0;
  // Without sync: sensor minus receive time of the last packet checked; set once the bound was
  // passed (until a sync source appears or reset()), so scans do not flip between clocks.
  std::int64_t clock_offset_ns_ = 0;
  bool clock_untrusted_ = false;
  bool warned_ = false;
  std::int64_t last_warning_rx_ns_ = 0;
  std::uint64_t exceeded_since_warning_ = 0;

  VelodynePosition position_;
  ParserStats stats_;
  VelodyneStreamStats stream_;
};

}  // namespace canyon
