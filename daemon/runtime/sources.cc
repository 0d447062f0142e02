// Source threads: read loops, receive-time stamping and the parser adapters of each sensor.
#include "daemon/runtime/sources.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <optional>
#include <thread>

#include "drivers/io/file_reader.h"

namespace canyon::runtime {

// ---------------------------------------------------------------------------------------------
// Stamper

std::int64_t Stamper::chunk_timeline_ns(std::int64_t raw_rx_ns) const {
  switch (timing_.chunk_clock) {
    case ChunkClock::kMonotonic:
      return raw_rx_ns;
    case ChunkClock::kUnixUtc:
      return unix_ns_to_gpst_ns(raw_rx_ns);
    case ChunkClock::kRecording:
      return unix_ns_to_gpst_ns(timing_.recording_realtime_ns +
                                (raw_rx_ns - timing_.recording_mono_ns));
  }
  return raw_rx_ns;
}

std::int64_t Stamper::rx_for(const GnssTime* msg_time) {
  if (timing_.policy == StampPolicy::kChunk) return chunk_rx_ns_;
  if (msg_time != nullptr) {
    msg_rx_ns_ = clock_->deliver(msg_time->ns + timing_.message_delay_ns);
    have_msg_rx_ = true;
    for (std::size_t i = 0; i < n_waiting_; ++i) channel_->push_ephemeris(waiting_[i], msg_rx_ns_);
    n_waiting_ = 0;
  }
  return msg_rx_ns_;
}

void Stamper::push_ephemeris(const EphemerisUpdate& eph) {
  if (timing_.policy == StampPolicy::kMessageTime && !have_msg_rx_) {
    if (n_waiting_ < waiting_.size()) {
      waiting_[n_waiting_++] = eph;
    } else {
      channel_->counters().drops_queue.fetch_add(1, std::memory_order_relaxed);
    }
    return;
  }
  channel_->push_ephemeris(eph, rx_for(nullptr));
}

void Stamper::push_epoch(const ObsEpoch& epoch) {
  const std::int64_t rx = rx_for(&epoch.t);
  channel_->push_epoch(epoch, rx);
  if (station_waiting_) {
    station_waiting_ = false;
    channel_->push_base_station(waiting_station_, rx);
  }
}

void Stamper::push_base_station(const BaseStationUpdate& station) {
  if (timing_.policy == StampPolicy::kMessageTime && !have_msg_rx_) {
    waiting_station_ = station;
    station_waiting_ = true;
    return;
  }
  channel_->push_base_station(station, rx_for(nullptr));
}

// ---------------------------------------------------------------------------------------------
// Decoders

UbxStreamDecoder::UbxStreamDecoder(Stamper* stamper, RawxConvertOptions options)
    : stamper_(stamper), parser_(this), converter_(options) {
  epoch_.sats.reserve(128);
}

void UbxStreamDecoder::feed(std::span<const std::byte> bytes, const RxChunk& /*chunk*/) {
  parser_.feed(bytes);
}

void UbxStreamDecoder::on_rawx(const UbxRxmRawx& msg) {
  if (!converter_.convert(msg, &epoch_)) return;
  approx_ = epoch_.t;
  have_time_ = true;
  stamper_->push_epoch(epoch_);
}

void UbxStreamDecoder::on_sfrbx(const UbxSfrbx& msg) {
  // Week numbers and GLONASS days are resolved against the receiver's epoch time.
  if (!have_time_ || !sfrbx_.decode(msg.payload, approx_)) return;
  EphemerisUpdate u;
  const NavData& nav = sfrbx_.nav();
  if (sfrbx_.last_update() == SfrbxUpdate::kKepler && !nav.kepler.empty()) {
    u.kepler = nav.kepler.back();
  } else if (sfrbx_.last_update() == SfrbxUpdate::kGlonass && !nav.glonass.empty()) {
    u.kind = EphemerisUpdate::Kind::kGlonass;
    u.glonass = nav.glonass.back();
  } else if (sfrbx_.last_update() == SfrbxUpdate::kIonoUtc) {
    // The ionosphere (GPS/QZSS page 18, BDS D1 page 1) as `canyon solve --ubx` uses it; a UTC-
    // or GLONASS-time-only change resends the same sets, which the store takes as no change.
    u.kind = EphemerisUpdate::Kind::kIono;
    u.gps_iono = nav.gps_iono;
    u.bds_iono = nav.bds_iono;
    u.qzss_iono = nav.qzss_iono;
  } else {
    return;
  }
  // The decoder's own list would grow for the life of the daemon; the estimator keeps the store.
  sfrbx_.clear_nav();
  stamper_->push_ephemeris(u);
}

Rtcm3StreamDecoder::Rtcm3StreamDecoder(Stamper* stamper, GnssTime approx_time)
    : stamper_(stamper), parser_(this) {
  if (approx_time.ns != 0) parser_.set_approx_time(approx_time);
}

void Rtcm3StreamDecoder::feed(std::span<const std::byte> bytes, const RxChunk& /*chunk*/) {
  parser_.feed(bytes);
}

void Rtcm3StreamDecoder::on_epoch(const ObsEpoch& epoch) { stamper_->push_epoch(epoch); }

void Rtcm3StreamDecoder::on_kepler(const rtcm3::KeplerMessage& msg) {
  if (!msg.time_resolved) return;
  EphemerisUpdate u;
  u.kepler = msg.eph;
  stamper_->push_ephemeris(u);
}

void Rtcm3StreamDecoder::on_station(const rtcm3::StationArp& msg) {
  BaseStationUpdate u;
  u.station.ecef_m = Eigen::Vector3d(msg.ecef_m[0], msg.ecef_m[1], msg.ecef_m[2]);
  u.station.station_id = msg.station_id;
  if (u.station.ecef_m.norm() > 6.0e6) stamper_->push_base_station(u);
}

void Rtcm3StreamDecoder::on_glonass(const rtcm3::GlonassMessage& msg) {
  if (!msg.time_resolved) return;
  EphemerisUpdate u;
  u.kind = EphemerisUpdate::Kind::kGlonass;
  u.glonass = msg.eph;
  stamper_->push_ephemeris(u);
}

VelodyneStreamDecoder::VelodyneStreamDecoder(Stamper* stamper,
                                             const VelodyneCalibration& calibration,
                                             bool rx_clock_is_unix_utc, VelodyneOptions options)
    : stamper_(stamper), parser_(calibration, this, options) {
  parser_.set_rx_clock_is_unix_utc(rx_clock_is_unix_utc);
}

void VelodyneStreamDecoder::feed(std::span<const std::byte> bytes, const RxChunk& chunk) {
  // The parser resolves "microseconds past the hour" against the raw capture clock.
  parser_.feed(bytes, chunk.rx_mono_ns);
}

void VelodyneStreamDecoder::on_scan(const VelodyneScan& scan) {
  // A stream's first revolution starts anywhere and the flushed tail ends anywhere: the odometry
  // takes whole revolutions only (as `canyon solve` does), the rest is counted.
  if (!scan.complete) {
    stamper_->channel()->counters().partial_scans.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  stamper_->channel()->push_cloud(
      scan.cloud, stamper_->rx_for(scan.cloud.has_gnss_time ? &scan.cloud.t_start : nullptr));
}

void XsensStreamDecoder::feed(std::span<const std::byte> bytes, const RxChunk& /*chunk*/) {
  parser_.feed(bytes);
}

void XsensStreamDecoder::on_mtdata2(const xsens::MtData2& m) {
  // The same stamp `canyon solve` gives the sample (tools/lib/lidar_aiding.cc).
  const std::optional<GnssTime> t = xsens::utc_time_gpst(m);
  const GnssTime* tp = t ? &*t : nullptr;
  const std::int64_t rx = stamper_->rx_for(tp);
  ImuSample sample = xsens::to_imu_sample(m, rx);
  sample.gnss_time_ns = t ? t->ns : 0;
  stamper_->channel()->push_imu(sample);
}

void report_damaged_input(SourceChannel* channel, const std::string& why) {
  channel->counters().damaged_inputs.fetch_add(1, std::memory_order_relaxed);
  channel->last_error().set(why);
  spdlog::warn("{}: replayed up to the damage, nothing after it", why);
}

// ---------------------------------------------------------------------------------------------
// ByteSourceWorker

ByteSourceWorker::ByteSourceWorker(std::unique_ptr<ByteSource> source, SourceChannel* channel,
                                   ReplayClock* clock, SourceTiming timing,
                                   const std::atomic<bool>* stop, ByteWorkerOptions options)
    : source_(std::move(source)),
      channel_(channel),
      clock_(clock),
      stamper_(channel, clock, timing),
      stop_(stop),
      options_(options),
      buffer_(options.buffer_bytes) {}

Result<bool> ByteSourceWorker::prepare() {
  if (decoder_ == nullptr) return Error{describe() + ": no decoder"};
  auto opened = source_->open();
  // A live device may be plugged in later: the read loop retries. A replay file must open now.
  if (!opened.ok() && options_.end_on_error) return opened.error();
  opened_ = opened.ok();
  if (!opened_) {
    // The first failure is logged (and is the last error) like every later one.
    channel_->counters().read_errors.fetch_add(1, std::memory_order_relaxed);
    log_error(opened.error().message);
  }
  return true;
}

void ByteSourceWorker::run() {
  ChannelCounters& c = channel_->counters();
  // How long to wait before the next open(): the source's own back-off when it has one (the
  // NTRIP client doubles 1 s -> 60 s), else the fixed reopen delay.
  const auto retry_at = [this] {
    const std::int64_t own_ms = source_->ms_until_retry();
    const std::int64_t ms = own_ms > 0 ? own_ms : options_.reopen_delay_ms;
    return mono_now_ns() + ms * 1'000'000;
  };
  while (!stop_->load(std::memory_order_relaxed)) {
    if (!opened_) {
      // A source in its reconnect back-off is not tried (nor counted) before its time.
      if (const std::int64_t wait_ms = source_->ms_until_retry(); wait_ms > 0) {
        sleep_until_mono_ns(mono_now_ns() + wait_ms * 1'000'000, stop_);
        continue;
      }
      auto opened = source_->open();
      opened_ = opened.ok();
      if (!opened_) {
        c.read_errors.fetch_add(1, std::memory_order_relaxed);
        log_error(opened.error().message);
        sleep_until_mono_ns(retry_at(), stop_);
        continue;
      }
    }
    RxChunk chunk;
    const ReadStatus st = source_->read(buffer_, options_.read_timeout_ms, &chunk);
    if (st == ReadStatus::kData) {
      if (failing_) {
        spdlog::info("{}: receiving again after {} error(s)", source_->describe(), errors_);
        failing_ = false;
        errors_ = 0;
        for (LoggedKind& k : kinds_) k.since_logged = 0;
      }
      c.bytes.fetch_add(chunk.size, std::memory_order_relaxed);
      c.chunks.fetch_add(1, std::memory_order_relaxed);
      if (stamper_.timing().policy == StampPolicy::kChunk) {
        stamper_.set_chunk(clock_->deliver(stamper_.chunk_timeline_ns(chunk.rx_mono_ns)));
      }
      decoder_->feed(std::span<const std::byte>(buffer_.data(), chunk.size), chunk);
      channel_->set_parser_stats(decoder_->stats(), decoder_->out_of_order());
    } else if (st == ReadStatus::kTimeout) {
      c.timeouts.fetch_add(1, std::memory_order_relaxed);
      if (clock_->mode() == RunMode::kLive) channel_->advance_watermark(mono_now_ns());
    } else if (st == ReadStatus::kEndOfInput) {
      // A replay file that ended at damage (FileSource: a damaged .gz, a truncated recording):
      // everything before it was replayed; said once, counted, the source's last error.
      if (const std::string why = source_->last_error(); !why.empty()) {
        report_damaged_input(channel_, why);
      }
      break;
    } else {
      c.read_errors.fetch_add(1, std::memory_order_relaxed);
      log_error(source_->last_error());
      decoder_->reset();
      if (options_.end_on_error) break;
      // The source reconnects inside read() after its back-off; this only guards against one
      // that returns errors at once.
      sleep_until_mono_ns(mono_now_ns() + 10'000'000, stop_);
    }
  }
  decoder_->finish();
  channel_->set_parser_stats(decoder_->stats(), decoder_->out_of_order());
  channel_->end();
}

void ByteSourceWorker::log_error(const std::string& message) {
  // A caster that rejects the password is retried with back-off for as long as the daemon
  // runs: its first failure is logged at once, the same failure again at most once per
  // interval, with how often it happened in between.
  const std::string& text = message.empty() ? source_->describe() : message;
  channel_->last_error().set(text);
  ++errors_;
  failing_ = true;
  const std::int64_t now = mono_now_ns();
  LoggedKind* kind = nullptr;
  for (LoggedKind& k : kinds_) {
    if (k.count > 0 && k.message == text) kind = &k;
  }
  if (kind == nullptr) {
    kind = &*std::min_element(kinds_.begin(), kinds_.end(), [](const auto& a, const auto& b) {
      return a.last_log_ns < b.last_log_ns;  // an unused slot has 0
    });
    *kind = LoggedKind{text, 0, 0, 0};
  }
  ++kind->count;
  ++kind->since_logged;
  const std::int64_t interval_ns =
      static_cast<std::int64_t>(options_.error_log_interval_s) * 1'000'000'000;
  if (kind->count > 1 && now - kind->last_log_ns < interval_ns) return;
  if (kind->count == 1) {
    spdlog::warn("{} (retrying)", text);
  } else {
    spdlog::warn("{} ({} time(s) in the last {} s, {} in all; retrying)", text, kind->since_logged,
                 (now - kind->last_log_ns) / 1'000'000'000, kind->count);
  }
  kind->last_log_ns = now;
  kind->since_logged = 0;
}

// ---------------------------------------------------------------------------------------------
// RinexObsWorker

RinexObsWorker::RinexObsWorker(std::string path, SourceChannel* channel, ReplayClock* clock,
                               const std::atomic<bool>* stop, std::int64_t delay_ns)
    : path_(std::move(path)), channel_(channel), clock_(clock), stop_(stop), delay_ns_(delay_ns) {
  epoch_.sats.reserve(128);
}

Result<bool> RinexObsWorker::prepare() {
  if (reader_ != nullptr) return true;  // already prepared (the header was needed early)
  // A damaged .gz is replayed up to the damage (the epoch it cuts is the reader's truncated
  // epoch), as `canyon solve --obs` reads it.
  auto file = read_file_recovering(path_);
  if (!file) return file.error();
  text_ = std::move(file->bytes);
  if (file->damage) report_damaged_input(channel_, canyon::describe(path_, *file->damage));
  auto reader = RinexObsReader::open(text_, path_);
  if (!reader) return reader.error();
  reader_ = std::make_unique<RinexObsReader>(std::move(reader).value());
  auto more = reader_->next(&epoch_);
  if (!more) return more.error();
  have_first_ = *more;
  if (have_first_) first_t_ = epoch_.t;
  return true;
}

void RinexObsWorker::run() {
  bool have = have_first_;
  bool first = true;
  while (have && !stop_->load(std::memory_order_relaxed)) {
    const std::int64_t rx = clock_->deliver(epoch_.t.ns + delay_ns_);
    channel_->push_epoch(epoch_, rx);
    // A base file's header position is the base station's (RTK rungs need it).
    if (first && channel_->kind() == ChannelKind::kGnssBase &&
        reader_->header().approx_pos_m.norm() > 6.0e6) {
      BaseStationUpdate u;
      u.station.ecef_m = reader_->header().approx_pos_m;
      channel_->push_base_station(u, rx);
    }
    first = false;
    ++epochs_;
    auto more = reader_->next(&epoch_);
    // Damaged epochs the reader dropped (counted by kind) are this source's parse errors.
    channel_->counters().parse_errors.store(reader_->damage().total(), std::memory_order_relaxed);
    if (!more) {
      error_ = more.error().message;
      channel_->counters().read_errors.fetch_add(1, std::memory_order_relaxed);
      break;
    }
    have = *more;
  }
  channel_->counters().parse_errors.store(reader_->damage().total(), std::memory_order_relaxed);
  if (reader_->damage().total() > 0) {
    spdlog::warn("{}: {}", describe(), reader_->damage().summary());
  }
  channel_->end();
}

}  // namespace canyon::runtime
