// Source threads: a ByteSource read loop feeding a pure parser into a SourceChannel, and the RINEX
// observation replay source. One SourceWorker runs on one thread.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/rinex.h"
#include "core/gnss/types.h"
#include "daemon/runtime/channel.h"
#include "daemon/runtime/time_base.h"
#include "drivers/common/parser_stats.h"
#include "drivers/io/source.h"
#include "drivers/rtcm3/rtcm3_parser.h"
#include "drivers/ubx/sfrbx.h"
#include "drivers/ubx/ubx_epochs.h"
#include "drivers/ubx/ubx_parser.h"
#include "drivers/velodyne/velodyne_parser.h"
#include "drivers/xsens/xsens_parser.h"

namespace canyon::runtime {

// Which clock a chunk's RxChunk::rx_mono_ns is on.
enum class ChunkClock : std::uint8_t {
  kMonotonic,  // this machine's CLOCK_MONOTONIC (live sources); used as is
  kUnixUtc,    // Unix ns (pcap capture stamps) -> GPST timeline
  kRecording,  // a CNYNREC1 recording's CLOCK_MONOTONIC -> UTC via its header -> GPST timeline
};
// Where a message's receive time comes from.
enum class StampPolicy : std::uint8_t {
  kChunk,        // the chunk that completed the message (live, recordings, pcap)
  kMessageTime,  // the message's own GNSS/UTC time + message_delay_ns (raw logs without rx times)
};
struct SourceTiming {
  ChunkClock chunk_clock = ChunkClock::kMonotonic;
  StampPolicy policy = StampPolicy::kChunk;
  std::int64_t recording_realtime_ns = 0;  // kRecording: header anchor
  std::int64_t recording_mono_ns = 0;
  std::int64_t message_delay_ns = 0;  // kMessageTime: receiver output latency to emulate
};

// Gives decoded messages their receive time (see StampPolicy) and hands them to the channel.
class Stamper {
 public:
  Stamper(SourceChannel* channel, ReplayClock* clock, SourceTiming timing)
      : channel_(channel), clock_(clock), timing_(timing) {}
  // Called by the read loop for each chunk, with the time it was delivered (after pacing).
  void set_chunk(std::int64_t rx_ns) { chunk_rx_ns_ = rx_ns; }
  // Receive time for a message with its own time stamp (nullptr: none).
  std::int64_t rx_for(const GnssTime* msg_time);
  // Ephemerides carry no time of reception; under kMessageTime they wait for the first timed
  // message (fixed buffer) so that they never anchor the replay clock at an arbitrary time.
  void push_ephemeris(const EphemerisUpdate& eph);
  void push_epoch(const ObsEpoch& epoch);
  // Before the first timed message (message-time policy) the newest one waits for it.
  void push_base_station(const BaseStationUpdate& station);
  SourceChannel* channel() { return channel_; }
  const SourceTiming& timing() const { return timing_; }
  std::int64_t chunk_timeline_ns(std::int64_t raw_rx_ns) const;

 private:
  SourceChannel* channel_;
  ReplayClock* clock_;
  SourceTiming timing_;
  std::int64_t chunk_rx_ns_ = 0;
  bool have_msg_rx_ = false;
  std::int64_t msg_rx_ns_ = 0;
  std::array<EphemerisUpdate, 32> waiting_{};
  BaseStationUpdate waiting_station_;
  bool station_waiting_ = false;
  std::size_t n_waiting_ = 0;
};

// Bytes (in the chunking the source delivers) -> typed messages into the Stamper's channel.
class StreamDecoder {
 public:
  virtual ~StreamDecoder() = default;
  virtual void feed(std::span<const std::byte> bytes, const RxChunk& chunk) = 0;
  virtual void finish() {}
  virtual void reset() = 0;  // after a reconnect: a partial frame from before it is garbage
  virtual ParserStats stats() const = 0;
  // Messages dropped because they were older than the previous one (time going back).
  virtual std::uint64_t out_of_order() const { return 0; }
};

// u-blox: RXM-RAWX -> ObsEpoch (RTKLIB conventions), RXM-SFRBX -> ephemerides.
class UbxStreamDecoder final : public StreamDecoder, private UbxSink {
 public:
  explicit UbxStreamDecoder(Stamper* stamper, RawxConvertOptions options = {});
  void feed(std::span<const std::byte> bytes, const RxChunk& chunk) override;
  void finish() override { parser_.finish(); }
  void reset() override { parser_.reset(); }
  ParserStats stats() const override { return parser_.stats(); }
  std::uint64_t out_of_order() const override { return converter_.counters().out_of_order; }

 private:
  void on_rawx(const UbxRxmRawx& msg) override;
  void on_sfrbx(const UbxSfrbx& msg) override;
  Stamper* stamper_;
  UbxParser parser_;
  RawxEpochConverter converter_;
  SfrbxDecoder sfrbx_;
  ObsEpoch epoch_;
  bool have_time_ = false;
  GnssTime approx_;
};

// RTCM 3: MSM epochs and broadcast ephemerides.
class Rtcm3StreamDecoder final : public StreamDecoder, private rtcm3::Sink {
 public:
  // approx_time: resolves GPS week/GLONASS day ambiguity until an ephemeris does (live: now).
  Rtcm3StreamDecoder(Stamper* stamper, GnssTime approx_time);
  void feed(std::span<const std::byte> bytes, const RxChunk& chunk) override;
  void finish() override { parser_.finish(); }
  void reset() override {}
  ParserStats stats() const override { return parser_.stats(); }

 private:
  void on_epoch(const ObsEpoch& epoch) override;
  void on_kepler(const rtcm3::KeplerMessage& msg) override;
  void on_glonass(const rtcm3::GlonassMessage& msg) override;
  void on_station(const rtcm3::StationArp& msg) override;
  Stamper* stamper_;
  rtcm3::Parser parser_;
};

// Velodyne: one datagram per chunk -> one PointCloud per revolution.
class VelodyneStreamDecoder final : public StreamDecoder, private VelodyneSink {
 public:
  VelodyneStreamDecoder(Stamper* stamper, const VelodyneCalibration& calibration,
                        bool rx_clock_is_unix_utc, VelodyneOptions options = {});
  void feed(std::span<const std::byte> bytes, const RxChunk& chunk) override;
  void finish() override { parser_.flush(); }
  void reset() override {}
  ParserStats stats() const override { return parser_.stats(); }
  std::uint64_t out_of_order() const override { return parser_.stream_stats().out_of_order; }

 private:
  void on_scan(const VelodyneScan& scan) override;
  void on_position(const VelodynePosition& /*position*/) override {}
  Stamper* stamper_;
  VelodyneParser parser_;
};

// Xsens: MTData2 -> ImuSample.
class XsensStreamDecoder final : public StreamDecoder, private xsens::XsensSink {
 public:
  explicit XsensStreamDecoder(Stamper* stamper) : stamper_(stamper), parser_(this) {}
  void feed(std::span<const std::byte> bytes, const RxChunk& chunk) override;
  void reset() override { parser_.reset(); }
  ParserStats stats() const override { return parser_.stats(); }

 private:
  void on_mtdata2(const xsens::MtData2& m) override;
  Stamper* stamper_;
  xsens::XsensParser parser_;
};

// One thread's work.
class SourceWorker {
 public:
  virtual ~SourceWorker() = default;
  // Start-up work that may fail (open the device/file); runs before any thread starts.
  virtual Result<bool> prepare() = 0;
  // The read loop; returns at the end of input or when `stop` is set. Ends its channel.
  virtual void run() = 0;
  virtual std::string describe() const = 0;
  virtual SourceChannel* channel() = 0;
};

struct ByteWorkerOptions {
  int read_timeout_ms = 100;
  // Replays end at the first read error (a corrupt file does not heal); live sources keep
  // reading (serial/TCP reconnect with backoff inside the source).
  bool end_on_error = false;
  std::size_t buffer_bytes = 65536;
  // A failure already logged is repeated (with its count) at most this often.
  int error_log_interval_s = 60;
  // After a failed open() of a source without its own back-off (ms_until_retry() == 0).
  int reopen_delay_ms = 500;
};

// A replay input that ended at damage: counted (damaged_inputs), the channel's last error, and
// one warning naming where it stopped.
void report_damaged_input(SourceChannel* channel, const std::string& why);

class ByteSourceWorker final : public SourceWorker {
 public:
  // The decoder must be built on `stamper()` of this worker: use the factory below.
  ByteSourceWorker(std::unique_ptr<ByteSource> source, SourceChannel* channel, ReplayClock* clock,
                   SourceTiming timing, const std::atomic<bool>* stop,
                   ByteWorkerOptions options = {});
  void set_decoder(std::unique_ptr<StreamDecoder> decoder) { decoder_ = std::move(decoder); }
  Stamper* stamper() { return &stamper_; }

  Result<bool> prepare() override;
  void run() override;
  std::string describe() const override { return source_->describe(); }
  SourceChannel* channel() override { return channel_; }

 private:
  std::unique_ptr<ByteSource> source_;
  SourceChannel* channel_;
  ReplayClock* clock_;
  Stamper stamper_;
  const std::atomic<bool>* stop_;
  ByteWorkerOptions options_;
  std::unique_ptr<StreamDecoder> decoder_;
  std::vector<std::byte> buffer_;
  // Source errors in the log, rate-limited per kind of failure (the message text): the first
  // of a kind at once, then at most one line per error_log_interval_s with the count since;
  // the recovery once. Every error also becomes the channel's last error (Health).
  void log_error(const std::string& message);
  struct LoggedKind {
    std::string message;
    std::int64_t last_log_ns = 0;
    std::uint64_t count = 0;         // of this kind, over the run
    std::uint64_t since_logged = 0;  // not logged since its last line
  };
  static constexpr std::size_t kLoggedKinds = 8;  // the oldest kind gives way to a new one
  std::array<LoggedKind, kLoggedKinds> kinds_{};
  std::uint64_t errors_ = 0;  // since the last data (for the recovery line)
  bool failing_ = false;
  bool opened_ = false;
};

// A RINEX observation file replayed as a receiver: each epoch is delivered at its GNSS time
// (+ delay_ns, the receiver's output latency) on the replay timeline.
class RinexObsWorker final : public SourceWorker {
 public:
  RinexObsWorker(std::string path, SourceChannel* channel, ReplayClock* clock,
                 const std::atomic<bool>* stop, std::int64_t delay_ns = 0);
  Result<bool> prepare() override;  // reads and checks the header
  void run() override;
  std::string describe() const override { return "rinex:" + path_; }
  SourceChannel* channel() override { return channel_; }
  const RinexObsHeader& header() const { return reader_->header(); }
  // The first epoch's time (valid after prepare()).
  GnssTime first_epoch_time() const { return first_t_; }
  std::uint64_t epochs() const { return epochs_; }

 private:
  std::string path_;
  SourceChannel* channel_;
  ReplayClock* clock_;
  const std::atomic<bool>* stop_;
  std::int64_t delay_ns_;
  std::string text_;
  std::unique_ptr<RinexObsReader> reader_;
  ObsEpoch epoch_;
  bool have_first_ = false;
  GnssTime first_t_;
  std::uint64_t epochs_ = 0;
  std::string error_;
};

}  // namespace canyon::runtime
