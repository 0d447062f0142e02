// Estimator loop: receive-time merge, fixed-latency processing, ladder, prediction, health.
#include "daemon/runtime/estimator.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <thread>
#include <utility>

#include "core/geo/geodesy.h"
#include "core/gnss/atmosphere.h"

namespace canyon::runtime {
namespace {

constexpr std::int64_t kNoForce = std::numeric_limits<std::int64_t>::min();

bool finite3(const Eigen::Vector3d& v) { return v.allFinite(); }

// A published number is never NaN: a fix whose position, velocity or covariance is not finite
// is not a fix; auxiliary fields that legitimately carry NaN in core types (unused clock, no
// residual) are zeroed, their meaning being carried by `used`/`n_used`.
bool finite_fix(const PositionSolution& s) {
  return finite3(s.ecef_m) && finite3(s.vel_ecef_m_s) && s.cov_ecef_m2.allFinite() &&
         s.cov_enu_m2.allFinite() && s.vel_cov_ecef_m2_s2.allFinite();
}

double finite_or_zero(double v) { return std::isfinite(v) ? v : 0.0; }

void sanitize(PositionSolution* s) {
  for (double& c : s->clock_bias_m) c = finite_or_zero(c);
  s->clock_drift_m_s = finite_or_zero(s->clock_drift_m_s);
  s->gdop = finite_or_zero(s->gdop);
  s->pdop = finite_or_zero(s->pdop);
  s->hdop = finite_or_zero(s->hdop);
  s->vdop = finite_or_zero(s->vdop);
  s->chi2 = finite_or_zero(s->chi2);
  for (SatReport& r : s->sats) {
    r.el_rad = finite_or_zero(r.el_rad);
    r.az_rad = finite_or_zero(r.az_rad);
    r.cn0_dbhz = finite_or_zero(r.cn0_dbhz);
    r.residual_m = finite_or_zero(r.residual_m);
    r.weight = finite_or_zero(r.weight);
  }
  if (!finite_fix(*s)) {
    s->ecef_m.setZero();
    s->vel_ecef_m_s.setZero();
    s->cov_ecef_m2.setZero();
    s->cov_enu_m2.setZero();
    s->vel_cov_ecef_m2_s2.setZero();
  }
}

void no_integrity(IntegrityInfo* i) {
  *i = IntegrityInfo{};
  i->text.set("unavailable: no fix");
}

void clear_position(PositionSolution* s) {
  s->ecef_m.setZero();
  s->vel_ecef_m_s.setZero();
  s->has_velocity = false;
  s->cov_ecef_m2.setZero();
  s->cov_enu_m2.setZero();
  s->vel_cov_ecef_m2_s2.setZero();
  s->n_used = 0;
  s->n_aiding_rows = 0;
  s->gdop = s->pdop = s->hdop = s->vdop = 0.0;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// LatencyHistogram

LatencyHistogram::LatencyHistogram(std::int64_t range_ns)
    : bins_(static_cast<std::size_t>(std::max<std::int64_t>(range_ns, kBin_ns) / kBin_ns) + 1, 0) {}

void LatencyHistogram::add(std::int64_t ns) {
  if (ns < 0) ns = 0;
  const std::size_t overflow_bin = bins_.size() - 1;
  const std::int64_t b = ns / kBin_ns;
  const std::size_t i =
      b >= static_cast<std::int64_t>(overflow_bin) ? overflow_bin : static_cast<std::size_t>(b);
  ++bins_[i];
  if (n_ == 0) {
    lo_ = hi_ = i;
    min_ns_ = max_ns_ = ns;
  } else {
    lo_ = std::min(lo_, i);
    hi_ = std::max(hi_, i);
    min_ns_ = std::min(min_ns_, ns);
    max_ns_ = std::max(max_ns_, ns);
  }
  ++n_;
}

void LatencyHistogram::reset() {
  if (n_ > 0) std::fill(bins_.begin() + lo_, bins_.begin() + hi_ + 1, 0u);
  n_ = 0;
  lo_ = hi_ = 0;
  min_ns_ = max_ns_ = 0;
}

double LatencyHistogram::percentile_ms(double p) const {
  if (n_ == 0) return 0.0;
  const auto rank = std::max<std::uint64_t>(
      static_cast<std::uint64_t>(std::ceil(p / 100.0 * static_cast<double>(n_))), 1);
  const std::size_t overflow_bin = bins_.size() - 1;
  std::uint64_t seen = 0;
  for (std::size_t b = lo_; b <= hi_; ++b) {
    seen += bins_[b];
    if (seen >= rank) {
      if (b == overflow_bin) return max_ms();
      // Upper edge of the bin (a percentile is never reported better than it was), inside the
      // samples' own span: one bin holding them all reads exactly at the edges.
      const std::int64_t edge = static_cast<std::int64_t>(b + 1) * kBin_ns;
      return static_cast<double>(std::clamp(edge, min_ns_, max_ns_)) * 1e-6;
    }
  }
  return max_ms();
}

std::int64_t latency_range_ns(std::int64_t latency_ns, std::int64_t processing_budget_ns) {
  return 2 * (std::max<std::int64_t>(latency_ns, 0) +
              std::max<std::int64_t>(processing_budget_ns, 0)) +
         100'000'000;
}

// ---------------------------------------------------------------------------------------------
// Publisher

Publisher::Publisher(std::size_t slots, bool backpressure, const std::atomic<bool>* stop)
    : solutions_(slots), health_(4), queue_(slots + 8), backpressure_(backpressure), stop_(stop) {
  for (std::uint32_t i = 0; i < solutions_.size(); ++i) {
    solutions_[i].solution.sats.reserve(kMaxSatIndex);
  }
}

template <typename Pool>
bool Publisher::take(Pool& pool, std::uint32_t* slot) {
  while (!pool.acquire(slot)) {
    if (!backpressure_ || stop_->load(std::memory_order_relaxed)) {
      drops_.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
  return true;
}

PublishedSolution* Publisher::acquire_solution(std::uint32_t* slot) {
  return take(solutions_, slot) ? &solutions_[*slot] : nullptr;
}
void Publisher::commit_solution(std::uint32_t slot) { queue_.try_enqueue(Item{false, slot}); }
HealthSnapshot* Publisher::acquire_health(std::uint32_t* slot) {
  return take(health_, slot) ? &health_[*slot] : nullptr;
}
void Publisher::commit_health(std::uint32_t slot) { queue_.try_enqueue(Item{true, slot}); }

void Publisher::run() {
  for (;;) {
    Item item;
    if (!queue_.wait_dequeue_timed(item, 20'000)) {
      if (closed_.load(std::memory_order_acquire) && queue_.size_approx() == 0) break;
      continue;
    }
    if (item.health) {
      HealthSnapshot& h = health_[item.slot];
      h.n_outputs = 0;
      for (const OutputSink* s : sinks_) {
        if (h.n_outputs < kMaxHealthOutputs && s->output_health(&h.outputs[h.n_outputs])) {
          ++h.n_outputs;
        }
      }
      for (OutputSink* s : sinks_) s->on_health(h);
      health_.release(item.slot);
    } else {
      for (OutputSink* s : sinks_) s->on_solution(solutions_[item.slot]);
      solutions_.release(item.slot);
      published_.fetch_add(1, std::memory_order_relaxed);
    }
  }
  for (OutputSink* s : sinks_) s->flush();
}

// ---------------------------------------------------------------------------------------------
// Estimator

Estimator::Estimator(EstimatorOptions options, RunMode mode, std::vector<SourceChannel*> channels,
                     std::vector<LadderStep> ladder, NavData nav, Publisher* publisher,
                     moodycamel::spsc_sema::LightweightSemaphore* wake,
                     const std::atomic<bool>* stop)
    : options_(std::move(options)),
      mode_(mode),
      channels_(std::move(channels)),
      ladder_(std::move(ladder)),
      store_(std::move(nav)),
      publisher_(publisher),
      wake_(wake),
      stop_(stop),
      late_(channels_.size()),
      rate_base_(channels_.size(), 0),
      imu_(std::max<std::size_t>(options_.imu_history, 2)),
      latency_run_(latency_range_ns(options_.latency_ns, options_.processing_budget_ns)),
      latency_period_(latency_run_.range_ns()),
      processing_run_(latency_range_ns(0, options_.processing_budget_ns)),
      processing_period_(processing_run_.range_ns()) {
  epoch_imu_.reserve(imu_.size());
  integrity_ = IntegrityMonitor(options_.integrity);
  options_.max_pending_epochs =
      std::clamp(options_.max_pending_epochs, 1, static_cast<int>(pending_.size()));
  for (LadderStep& s : ladder_) {
    if (s.name.empty() && s.stage != nullptr) s.name = s.stage->name();
    if (s.aiding != nullptr &&
        std::find(providers_.begin(), providers_.end(), s.aiding) == providers_.end()) {
      providers_.push_back(s.aiding);
    }
  }
  for (SourceChannel* ch : channels_) imu_channels_ += ch->kind() == ChannelKind::kImu ? 1 : 0;
  if (options_.has_configured_base) {
    base_station_ = options_.configured_base;
    have_base_station_ = true;
  }
  // A stage reports at most one entry per satellite index (WlsStage reserves exactly this on its
  // first epoch when the caller's capacity is smaller, which would be an allocation here).
  sol_.sats.reserve(kMaxSatIndex);
  warm_sol_.sats.reserve(kMaxSatIndex);

  nav_update_.kepler.reserve(1);
  nav_update_.glonass.reserve(1);
}

std::uint64_t Estimator::late_inputs(int channel) const {
  return late_[channel].load(std::memory_order_relaxed);
}

std::int64_t Estimator::lower_bound(int j) const {
  SourceChannel* ch = channels_[j];
  // Order matters: ended, then the watermark, then the queue. A message enqueued before the
  // watermark we read is either still queued (seen by peek) or already consumed.
  const bool ended = ch->ended();
  const std::int64_t wm = ch->watermark();
  if (const Message* m = ch->peek()) return m->rx_mono_ns;
  if (ended) return kNever;
  return wm;
}

bool Estimator::ready(std::int64_t event_ns, int candidate) const {
  for (int j = 0; j < static_cast<int>(channels_.size()); ++j) {
    if (j == candidate) continue;
    const std::int64_t lb = lower_bound(j);
    if (lb == kNever || lb > event_ns) continue;
    // Equal receive times are ordered by channel index, so a later channel may still deliver
    // one at the candidate's time; any earlier input, or one at a timed event, must come first.
    if (lb == event_ns && candidate >= 0 && j > candidate) continue;
    return false;
  }
  return true;
}

bool Estimator::rovers_ended() const {
  for (SourceChannel* ch : channels_) {
    if (ch->kind() == ChannelKind::kGnssRover && (!ch->ended() || ch->peek() != nullptr)) {
      return false;
    }
  }
  return true;
}

bool Estimator::all_done() const {
  for (SourceChannel* ch : channels_) {
    if (!ch->ended() || ch->peek() != nullptr) return false;
  }
  return pending_n_ == 0;
}

const ImuSample* Estimator::imu_at(std::int64_t meas_ns) const {
  // Newest sample measured at or before meas_ns.
  for (std::size_t k = 0; k < imu_n_; ++k) {
    const std::size_t i = (imu_head_ + imu_.size() - 1 - k) % imu_.size();
    if (imu_[i].meas_ns <= meas_ns) return &imu_[i].sample;
  }
  return nullptr;
}

void Estimator::schedule_tick(std::int64_t after_ns) {
  if (!(options_.output_rate_hz > 0.0)) return;
  const auto period = static_cast<std::int64_t>(1e9 / options_.output_rate_hz);
  // Ticks on a fixed grid of the receive clock, so that a replay gives the same instants.
  const std::int64_t next = (after_ns / period + 1) * period;
  if (next_tick_ns_ == kNever || next_tick_ns_ <= after_ns) next_tick_ns_ = next;
}

void Estimator::consume(int j, std::int64_t now_ns) {
  SourceChannel* ch = channels_[j];
  Message m;
  if (!ch->pop(&m)) return;
  const std::int64_t meas = m.rx_mono_ns - ch->options().delay_ns;
  if (next_health_ns_ == kNever) {
    const auto period = static_cast<std::int64_t>(options_.health_period_s * 1e9);
    next_health_ns_ = (m.rx_mono_ns / period + 1) * period;
    rate_base_t_ns_ = m.rx_mono_ns;
  }
  // Aiding inputs measured before an epoch that is already processed came too late for it.
  const bool aiding = ch->kind() != ChannelKind::kGnssRover;
  if (aiding && have_processed_ && meas <= last_processed_meas_ns_ &&
      !std::holds_alternative<EphemerisUpdate>(m.body) &&
      !std::holds_alternative<BaseStationUpdate>(m.body)) {
    late_[j].fetch_add(1, std::memory_order_relaxed);
    counters_.late_inputs.fetch_add(1, std::memory_order_relaxed);
  }
  if (auto* e = std::get_if<EpochRef>(&m.body)) {
    if (ch->kind() == ChannelKind::kGnssBase) {
      // RTCM MSM time tags carry the time of week only (GLONASS: the day): their week comes from
      // the decoder's approximate time (the system clock), which a bench replaying an old drive
      // live gets wrong by whole weeks. The rover's epochs carry their week: a base epoch more
      // than half a week from the newest rover epoch is moved by whole weeks next to it.
      ObsEpoch& b = ch->epoch(e->slot);
      if (last_rover_t_.ns != 0) {
        constexpr std::int64_t kWeek_ns = 604'800'000'000'000;
        const std::int64_t d = last_rover_t_.ns - b.t.ns;
        if (d > kWeek_ns / 2 || d < -kWeek_ns / 2) {
          const std::int64_t weeks = (d + (d > 0 ? kWeek_ns / 2 : -kWeek_ns / 2)) / kWeek_ns;
          b.t.ns += weeks * kWeek_ns;
          counters_.base_week_fixes.fetch_add(1, std::memory_order_relaxed);
        }
      }
      if (base_channel_ >= 0) channels_[base_channel_]->release_epoch(base_slot_);
      base_channel_ = j;
      base_slot_ = e->slot;
      return;
    }
    if (pending_n_ >= options_.max_pending_epochs) {
      counters_.forced_epochs.fetch_add(1, std::memory_order_relaxed);
      process_epoch(now_ns);
    }
    Pending& p = pending_[(pending_head_ + pending_n_) % pending_.size()];
    p.channel = j;
    p.slot = e->slot;
    p.rx_ns = m.rx_mono_ns;
    p.due_ns = m.rx_mono_ns + options_.latency_ns;
    p.meas_ns = meas;
    ++pending_n_;
    last_rover_rx_ns_ = m.rx_mono_ns;
    last_rover_t_ = ch->epoch(e->slot).t;
    next_outage_ns_ = m.rx_mono_ns + static_cast<std::int64_t>(options_.gnss_timeout_s * 1e9);
  } else if (auto* c = std::get_if<CloudRef>(&m.body)) {
    // Keep the newest scans; the oldest goes back to its pool, after the providers saw it (the
    // odometry must see every scan: a full hold hands it over early, counted).
    if (cloud_n_ == kHeldClouds) {
      if (clouds_handed_ == 0) {
        counters_.scans_forced.fetch_add(1, std::memory_order_relaxed);
        hand_next_scan();
      }
      HeldCloud& old = clouds_[cloud_head_];
      // A provider's worker may still read the oldest: --fast waits for it; real time drops the
      // new scan instead (the worker is a whole hold behind), counted.
      if (!cloud_released(old) && mode_ == RunMode::kFast) {
        for (AidingProvider* a : providers_) a->wait_scans_released(old.handed + 1);
      }
      if (!cloud_released(old)) {
        counters_.scans_dropped.fetch_add(1, std::memory_order_relaxed);
        ch->release_cloud(c->slot);
        return;
      }
      channels_[old.channel]->release_cloud(old.slot);
      old.channel = -1;
      cloud_head_ = (cloud_head_ + 1) % kHeldClouds;
      --cloud_n_;
      --clouds_handed_;
    }
    HeldCloud& h = clouds_[(cloud_head_ + cloud_n_) % kHeldClouds];
    h.channel = j;
    h.slot = c->slot;
    h.meas_ns = meas;
    h.end_gnss_ns = kNever;
    h.handed = kNotHanded;
    const PointCloud& cloud = ch->cloud(c->slot);
    if (cloud.has_gnss_time) {
      std::int32_t dt_max = 0;
      for (const LidarPoint& pt : cloud.points) dt_max = std::max(dt_max, pt.dt_ns);
      h.end_gnss_ns = cloud.t_start.ns + dt_max;
    }
    ++cloud_n_;
  } else if (auto* s = std::get_if<ImuSample>(&m.body)) {
    ImuEntry& entry = imu_[imu_head_];
    entry.sample = *s;
    entry.meas_ns = meas;
    imu_head_ = (imu_head_ + 1) % imu_.size();
    imu_n_ = std::min(imu_n_ + 1, imu_.size());
    newest_imu_gnss_ns_ = std::max(newest_imu_gnss_ns_, s->gnss_time_ns);
    for (AidingProvider* a : providers_) a->on_imu(*s);
    if (options_.output_on_imu && have_fix_ && meas > fix_meas_ns_) {
      publish_prediction(meas, OutputKind::kPredicted);
    }
  } else if (auto* u = std::get_if<EphemerisUpdate>(&m.body)) {
    // Rare (a new issue of data every 1-2 h per satellite); the store's index may grow here.
    if (u->kind == EphemerisUpdate::Kind::kIono) {
      store_.update_iono(u->gps_iono, u->bds_iono, u->qzss_iono);
      return;
    }
    nav_update_.kepler.clear();
    nav_update_.glonass.clear();
    if (u->kind == EphemerisUpdate::Kind::kGlonass) {
      nav_update_.glonass.push_back(u->glonass);
    } else {
      nav_update_.kepler.push_back(u->kepler);
    }
    store_.add(nav_update_);
    counters_.ephemerides.fetch_add(1, std::memory_order_relaxed);
  } else if (auto* b = std::get_if<BaseStationUpdate>(&m.body)) {
    if (!options_.has_configured_base) {
      base_station_ = b->station;
      have_base_station_ = true;
    }
  }
}

bool Estimator::scan_ready(const HeldCloud& h) const {
  if (h.end_gnss_ns == kNever) return true;  // no GNSS time: the provider decides what to do
  // The attitude covering the scan: an IMU sample past its end (while an IMU may still send).
  if (imu_channels_ > 0 && newest_imu_gnss_ns_ <= h.end_gnss_ns) {
    for (SourceChannel* ch : channels_) {
      if (ch->kind() == ChannelKind::kImu && (!ch->ended() || ch->peek() != nullptr)) return false;
    }
  }
  // Epochs before the scan's end come first.
  for (int k = 0; k < pending_n_; ++k) {
    const Pending& p = pending_[(pending_head_ + k) % static_cast<int>(pending_.size())];
    if (channels_[p.channel]->epoch(p.slot).t.ns < h.end_gnss_ns) return false;
  }
  // ... also those not consumed yet: the next queued epoch of every rover must be later (epochs
  // of one receiver come in time order). Live and real time, where a queue is often empty, the
  // receive-minus-GNSS offset of the last epoch tells when an earlier epoch would have arrived.
  for (SourceChannel* ch : channels_) {
    if (ch->kind() != ChannelKind::kGnssRover) continue;
    const bool ended = ch->ended();
    if (const Message* m = ch->peek()) {
      const auto* e = std::get_if<EpochRef>(&m->body);
      if (e != nullptr && ch->epoch(e->slot).t.ns >= h.end_gnss_ns) continue;
    } else if (ended) {
      continue;
    }
    if (mode_ == RunMode::kFast || last_rover_rx_ns_ == kNever) return false;
    const std::int64_t gnss_now = mono_now_ns() - (last_rover_rx_ns_ - last_rover_t_.ns);
    if (gnss_now <= h.end_gnss_ns) return false;
  }
  return true;
}

bool Estimator::cloud_released(const HeldCloud& h) const {
  if (h.handed == kNotHanded) return true;
  for (const AidingProvider* a : providers_) {
    if (a->scans_released() <= h.handed) return false;
  }
  return true;
}

void Estimator::hand_next_scan() {
  HeldCloud& h = clouds_[(cloud_head_ + clouds_handed_) % kHeldClouds];
  h.handed = scans_handed_++;
  const PointCloud& cloud = channels_[h.channel]->cloud(h.slot);
  for (AidingProvider* a : providers_) a->on_scan(cloud);
  counters_.scans_handed.fetch_add(1, std::memory_order_relaxed);
  ++clouds_handed_;
}

void Estimator::hand_over_scans(std::int64_t force_until_gnss_ns, bool only_forced) {
  while (clouds_handed_ < cloud_n_) {
    const HeldCloud& h = clouds_[(cloud_head_ + clouds_handed_) % kHeldClouds];
    const bool forced = h.end_gnss_ns != kNever && h.end_gnss_ns <= force_until_gnss_ns;
    if (!forced && (only_forced || (!providers_.empty() && !scan_ready(h)))) break;
    if (providers_.empty()) {
      ++clouds_handed_;  // nobody to hand it to
    } else {
      hand_next_scan();
    }
  }
}

void Estimator::process_epoch(std::int64_t now_ns) {
  const Pending p = pending_[pending_head_];
  pending_head_ = (pending_head_ + 1) % static_cast<int>(pending_.size());
  --pending_n_;
  SourceChannel* ch = channels_[p.channel];
  const ObsEpoch& epoch = ch->epoch(p.slot);

  // Every scan that ended by the epoch goes to the providers first (the map the epoch sees);
  // only those: this epoch is no longer pending, so scan_ready() would let later ones through.
  hand_over_scans(epoch.t.ns, /*only_forced=*/true);
  // Inputs of this epoch: the newest scan and IMU sample measured at or before it.
  const PointCloud* cloud = nullptr;
  std::int64_t cloud_meas = 0;
  const auto max_cloud_age = static_cast<std::int64_t>(options_.max_cloud_age_s * 1e9);
  for (const HeldCloud& h : clouds_) {
    if (h.channel < 0 || h.meas_ns > p.meas_ns || p.meas_ns - h.meas_ns > max_cloud_age) continue;
    if (cloud == nullptr || h.meas_ns > cloud_meas) {
      cloud = &channels_[h.channel]->cloud(h.slot);
      cloud_meas = h.meas_ns;
    }
  }
  const ImuSample* imu = imu_at(p.meas_ns);
  for (AidingProvider* a : providers_) a->before_epoch(epoch.t.ns);

  const std::int64_t t0 = mono_now_ns();
  EpochContext base_ctx;
  base_ctx.rover = &epoch;
  base_ctx.ephemerides = &store_;
  base_ctx.base = base_channel_ >= 0 ? &channels_[base_channel_]->epoch(base_slot_) : nullptr;
  base_ctx.base_station = have_base_station_ ? &base_station_ : nullptr;
  base_ctx.imu = imu;
  // The IMU samples measured after the previous epoch, up to this one, oldest first.
  epoch_imu_.clear();
  for (std::size_t k = imu_n_; k > 0; --k) {
    const ImuEntry& e = imu_[(imu_head_ + imu_.size() - k) % imu_.size()];
    if (e.meas_ns <= p.meas_ns && (!have_processed_ || e.meas_ns > last_processed_meas_ns_)) {
      epoch_imu_.push_back(e.sample);
    }
  }
  base_ctx.imu_samples = epoch_imu_;
  EpochContext ctx = base_ctx;
  int used = -1;
  bool used_lidar = false;
  bool non_finite = false;
  SolutionStatus last_status = SolutionStatus::kNoObservations;
  step_down_.clear();
  // The first declining step's reason, "<step>: <why>", goes with whatever is published.
  auto declined = [&](const LadderStep& step, std::string_view why) {
    if (!step_down_.empty()) return;
    const std::string_view name = step.name.empty() ? step.stage->name() : step.name;
    step_down_.format("%.*s: %.*s", static_cast<int>(name.size()), name.data(),
                      static_cast<int>(why.size()), why.data());
  };
  for (int i = 0; i < static_cast<int>(ladder_.size()); ++i) {
    const LadderStep& step = ladder_[i];
    ctx = base_ctx;
    if (step.aiding != nullptr && !step.aiding->prepare(epoch, cloud, imu, &ctx)) {
      step.aiding->finish_epoch();
      declined(step, "aiding unavailable");
      continue;
    }
    step.stage->process(ctx, &sol_);
    if (step.aiding != nullptr) step.aiding->finish_epoch();
    if (sol_.status == SolutionStatus::kOk) {
      if (!finite_fix(sol_)) {
        non_finite = true;
        declined(step, "non-finite solution");
        continue;
      }
      // A stage that sets no quality (kNone with kOk) gives a single-point fix.
      if (published_quality(sol_) >= step.min_quality) {
        used = i;
        used_lidar = step.aiding != nullptr && step.aiding->used_lidar(cloud);
        break;
      }
      declined(step, sol_.reason.empty() ? to_string(sol_.quality) : sol_.reason.view());
      continue;
    }
    declined(step, sol_.reason.empty() ? to_string(sol_.status) : sol_.reason.view());
    last_status = sol_.status;
  }
  if (used >= 0 && !step_down_.empty()) sol_.reason = step_down_;
  if (used >= 0) {
    integrity_.compute(sol_, ladder_[used].snapshot_residuals, ladder_[used].stage->snapshot_fix(),
                       &integrity_fix_);
    integrity_.inflate_covariance(&sol_);
  }
  // --fast: a worker's result the ladder waited for is the worker's time, not the ladder's.
  std::int64_t waited_ns = 0;
  for (AidingProvider* a : providers_) waited_ns += a->take_waited_ns();
  const std::int64_t t1 = mono_now_ns() - waited_ns;

  counters_.epochs.fetch_add(1, std::memory_order_relaxed);
  const IonoSource iono = choose_broadcast_iono(store_.nav()).source;
  counters_.iono_source.store(static_cast<std::uint8_t>(iono), std::memory_order_relaxed);
  if (iono == IonoSource::kDefault) {
    counters_.default_iono_epochs.fetch_add(1, std::memory_order_relaxed);
  }
  have_processed_ = true;
  last_processed_meas_ns_ = p.meas_ns;

  std::uint32_t slot = 0;
  PublishedSolution* out = publisher_->acquire_solution(&slot);
  if (used >= 0) {
    counters_.fixes.fetch_add(1, std::memory_order_relaxed);
    if (used < 8) counters_.step_used[used].fetch_add(1, std::memory_order_relaxed);
    fix_stage_ = ladder_[used].stage;
    have_fix_ = true;
    fix_meas_ns_ = p.meas_ns;
    fix_t_ = sol_.t;
    last_step_ = ladder_[used].name;
    step_now_.store(used, std::memory_order_relaxed);
  }
  if (out != nullptr) {
    out->seq = seq_++;
    out->rx_mono_ns = p.rx_ns;
    out->due_mono_ns = p.due_ns;
    out->processing_ns = t1 - t0;
    out->used_lidar = used_lidar;
    out->used_imu = false;
    out->prediction_s = 0.0;
    out->stage_status = last_status;
    out->reason = NoFixReason::kNone;
    if (used >= 0) {
      out->kind = OutputKind::kFix;
      out->predicted = false;
      out->step = used;
      out->step_name = ladder_[used].name;
      out->mode_step = out->step_name;
      out->solution = sol_;
      out->integrity = integrity_fix_;
    } else if (predict_fix(p.meas_ns, imu, &out->solution, &out->prediction_s, &out->used_imu)) {
      counters_.holds.fetch_add(1, std::memory_order_relaxed);
      out->kind = OutputKind::kHold;
      out->predicted = true;
      out->step = -1;
      out->step_name = "hold";
      out->mode_step = out->step_name;
      out->solution.quality = out->used_imu ? NavQuality::kDeadReckoning : NavQuality::kHold;
      out->solution.reason = step_down_;
      integrity_.compute(out->solution, false, &out->integrity);
      last_step_ = "hold";
      step_now_.store(kStepHold, std::memory_order_relaxed);
    } else {
      counters_.no_solutions.fetch_add(1, std::memory_order_relaxed);
      out->kind = OutputKind::kNoSolution;
      out->predicted = false;
      out->step = -1;
      out->step_name = "none";
      out->mode_step = out->step_name;
      out->reason = non_finite  ? NoFixReason::kNonFinite
                    : have_fix_ ? NoFixReason::kHoldExpired
                                : NoFixReason::kStagesFailed;
      out->solution = sol_;  // keeps the per-satellite report of why it failed
      out->solution.status = last_status;
      out->solution.quality = NavQuality::kNone;
      out->solution.reason = step_down_;
      if (out->reason == NoFixReason::kHoldExpired) {
        out->solution.reason.format("%.*s; hold expired",
                                    static_cast<int>(step_down_.view().size()),
                                    step_down_.view().data());
      }
      out->solution.t = epoch.t;
      clear_position(&out->solution);
      no_integrity(&out->integrity);
      last_step_ = "none";
      step_now_.store(kStepNone, std::memory_order_relaxed);
    }
    sanitize(&out->solution);
  }

  const std::int64_t publish = mono_now_ns();
  std::int64_t slack = 0;
  if (mode_ == RunMode::kFast) {
    slack = options_.processing_budget_ns - (t1 - t0);
  } else {
    slack = p.due_ns + options_.processing_budget_ns - publish;
    latency_run_.add(publish - p.rx_ns);
    latency_period_.add(publish - p.rx_ns);
  }
  processing_run_.add(t1 - t0);
  processing_period_.add(t1 - t0);
  min_slack_ns_ = std::min(min_slack_ns_, slack);
  if (slack < 0) counters_.deadline_misses.fetch_add(1, std::memory_order_relaxed);
  if (out != nullptr) {
    out->publish_mono_ns = publish;
    publisher_->commit_solution(slot);
  }
  // Published: the fallbacks below the step used see the epoch too (LadderStep::keep_warm).
  if (used >= 0) {
    ctx = base_ctx;
    for (int i = used + 1; i < static_cast<int>(ladder_.size()); ++i) {
      const LadderStep& step = ladder_[i];
      if (step.keep_warm && step.aiding == nullptr) step.stage->process(ctx, &warm_sol_);
    }
  }
  ch->release_epoch(p.slot);
  if (used >= 0 || last_step_ == std::string_view("hold"))
    schedule_tick(std::max(now_ns, p.due_ns));
}

LidarWorkerHealth Estimator::lidar_worker_health() const {
  LidarWorkerHealth w;
  for (const AidingProvider* a : providers_) {
    if (a->has_worker()) a->health(&w);
  }
  return w;
}

RtkIgWorkerHealth Estimator::rtk_ig_health() const {
  RtkIgWorkerHealth g;
  for (const AidingProvider* a : providers_) a->rtk_ig_health(&g);
  return g;
}

CameraWorkerHealth Estimator::camera_health() const {
  CameraWorkerHealth c;
  for (const AidingProvider* a : providers_) a->camera_health(&c);
  return c;
}

bool Estimator::predict_fix(std::int64_t t_ns, const ImuSample* imu, PositionSolution* out,
                            double* dt_s, bool* used_imu) const {
  if (!have_fix_ || fix_stage_ == nullptr) return false;
  // canyond holds hold_max_s at most, whatever the stage's own horizon.
  const double dt = static_cast<double>(t_ns - fix_meas_ns_) * 1e-9;
  if (dt < 0.0 || dt > options_.hold_max_s) return false;
  // Receive-clock time to the stage's GNSS time: the offset of the fix's epoch.
  PredictionInfo info;
  const bool ok = fix_stage_->predict(GnssTime{fix_t_.ns + (t_ns - fix_meas_ns_)}, imu, out, &info);
  *dt_s = info.dt_s;
  *used_imu = info.used_imu;
  return ok;
}

void Estimator::publish_prediction(std::int64_t t_ns, OutputKind kind) {
  std::uint32_t slot = 0;
  PublishedSolution* out = publisher_->acquire_solution(&slot);
  if (out == nullptr) return;
  const ImuSample* imu = imu_at(t_ns);
  if (!predict_fix(t_ns, imu, &out->solution, &out->prediction_s, &out->used_imu)) {
    // Nothing to propagate: give the slot back unpublished.
    out->kind = OutputKind::kNoSolution;
    out->reason = NoFixReason::kHoldExpired;
    out->step = -1;
    out->step_name = "none";
    out->mode_step = "none";
    out->predicted = false;
    out->solution.status = SolutionStatus::kNoObservations;
    out->solution.quality = NavQuality::kNone;
    out->solution.reason.set("hold expired");
    out->solution.t = GnssTime{fix_t_.ns + (t_ns - fix_meas_ns_)};
    out->solution.sats.clear();
    clear_position(&out->solution);
    no_integrity(&out->integrity);
    counters_.no_solutions.fetch_add(1, std::memory_order_relaxed);
  } else {
    out->kind = kind;
    out->predicted = true;
    out->step = -1;
    out->step_name = "predicted";
    out->mode_step = last_step_;
    out->solution.quality = out->used_imu ? NavQuality::kDeadReckoning : NavQuality::kHold;
    out->solution.reason.set("between epochs");
    integrity_.compute(out->solution, false, &out->integrity);
    out->reason = NoFixReason::kNone;
    counters_.predictions.fetch_add(1, std::memory_order_relaxed);
  }
  sanitize(&out->solution);
  out->seq = seq_++;
  out->rx_mono_ns = t_ns;
  out->due_mono_ns = t_ns;
  out->processing_ns = 0;
  out->used_lidar = false;
  out->stage_status = SolutionStatus::kOk;
  out->publish_mono_ns = mono_now_ns();
  publisher_->commit_solution(slot);
}

void Estimator::publish_outage(std::int64_t now_ns) {
  counters_.outage_reports.fetch_add(1, std::memory_order_relaxed);
  std::uint32_t slot = 0;
  PublishedSolution* out = publisher_->acquire_solution(&slot);
  if (out == nullptr) return;
  out->seq = seq_++;
  out->kind = OutputKind::kNoSolution;
  out->predicted = false;
  out->step = -1;
  out->step_name = "none";
  out->mode_step = out->step_name;
  out->reason = NoFixReason::kGnssOutage;
  out->stage_status = SolutionStatus::kNoObservations;
  out->solution.status = SolutionStatus::kNoObservations;
  out->solution.quality = NavQuality::kNone;
  out->solution.reason.format("gnss: no data %.1f s", options_.gnss_timeout_s);
  out->solution.sats.clear();
  // The GNSS time the receiver would be at now (last epoch + receive-clock interval).
  out->solution.t = last_rover_rx_ns_ == kNever
                        ? GnssTime{}
                        : GnssTime{last_rover_t_.ns + (now_ns - last_rover_rx_ns_)};
  clear_position(&out->solution);
  no_integrity(&out->integrity);
  sanitize(&out->solution);
  out->prediction_s = 0.0;
  out->used_lidar = out->used_imu = false;
  out->rx_mono_ns = now_ns;
  out->due_mono_ns = now_ns;
  out->processing_ns = 0;
  out->publish_mono_ns = mono_now_ns();
  publisher_->commit_solution(slot);
  counters_.no_solutions.fetch_add(1, std::memory_order_relaxed);
  last_step_ = "none";
  step_now_.store(kStepNone, std::memory_order_relaxed);
}

void Estimator::publish_health(std::int64_t now_ns) {
  std::uint32_t slot = 0;
  HealthSnapshot* h = publisher_->acquire_health(&slot);
  const double period_s =
      rate_base_t_ns_ == kNever ? 0.0 : static_cast<double>(now_ns - rate_base_t_ns_) * 1e-9;
  const int n = std::min<int>(static_cast<int>(channels_.size()), kMaxHealthSources);
  for (int j = 0; j < n; ++j) {
    const ChannelCounters& c = channels_[j]->counters();
    const std::uint64_t messages = c.messages.load(std::memory_order_relaxed);
    if (h != nullptr) {
      SourceHealth& s = h->sources[j];
      std::snprintf(s.name.data(), s.name.size(), "%s", channels_[j]->name().c_str());
      s.rate_hz = period_s > 0.0 ? static_cast<double>(messages - rate_base_[j]) / period_s : 0.0;
      s.messages = messages;
      s.bytes = c.bytes.load(std::memory_order_relaxed);
      s.parse_errors = c.parse_errors.load(std::memory_order_relaxed);
      s.unknown = c.unknown.load(std::memory_order_relaxed);
      s.skipped_bytes = c.skipped_bytes.load(std::memory_order_relaxed);
      s.read_errors = c.read_errors.load(std::memory_order_relaxed);
      s.queue_depth = channels_[j]->depth();
      s.drops = c.drops_queue.load(std::memory_order_relaxed) +
                c.drops_pool.load(std::memory_order_relaxed);
      s.late = late_[j].load(std::memory_order_relaxed);
      s.clock_backsteps = c.clock_backsteps.load(std::memory_order_relaxed);
      s.clock_jumps = c.clock_jumps.load(std::memory_order_relaxed);
      s.out_of_order = c.out_of_order.load(std::memory_order_relaxed);
      const std::int64_t last = c.last_rx_ns.load(std::memory_order_relaxed);
      s.silent_s = messages == 0 ? 0.0 : static_cast<double>(now_ns - last) * 1e-9;
      s.ended = channels_[j]->ended();
      channels_[j]->last_error().copy_to(s.last_error.data(), s.last_error.size());
    }
    rate_base_[j] = messages;
  }
  rate_base_t_ns_ = now_ns;
  if (h == nullptr) {
    // The period ends without a snapshot (no free slot): the next one covers only its own.
    latency_period_.reset();
    processing_period_.reset();
    return;
  }
  h->n_sources = n;
  h->t_mono_ns = now_ns;
  h->epochs = counters_.epochs.load(std::memory_order_relaxed);
  h->fixes = counters_.fixes.load(std::memory_order_relaxed);
  h->holds = counters_.holds.load(std::memory_order_relaxed);
  h->predictions = counters_.predictions.load(std::memory_order_relaxed);
  h->no_solutions = counters_.no_solutions.load(std::memory_order_relaxed);
  h->deadline_misses = counters_.deadline_misses.load(std::memory_order_relaxed);
  h->forced_epochs = counters_.forced_epochs.load(std::memory_order_relaxed);
  h->iono_source = static_cast<IonoSource>(counters_.iono_source.load(std::memory_order_relaxed));
  // Over the report period: the epochs since the previous snapshot.
  h->latency_samples = latency_period_.count();
  h->latency_p50_ms = latency_period_.percentile_ms(50.0);
  h->latency_p99_ms = latency_period_.percentile_ms(99.0);
  h->processing_p50_ms = processing_period_.percentile_ms(50.0);
  h->processing_p99_ms = processing_period_.percentile_ms(99.0);
  h->processing_max_ms = processing_run_.max_ms();
  latency_period_.reset();
  processing_period_.reset();
  h->slack_min_ms = min_slack_ns_ == kNever ? 0.0 : static_cast<double>(min_slack_ns_) * 1e-6;
  h->step_name = last_step_;
  h->heartbeat = heartbeat_.load(std::memory_order_relaxed);
  h->publish_drops = publisher_->drops();
  h->lidar_worker = lidar_worker_health();
  h->camera = camera_health();
  h->rtk_ig = rtk_ig_health();
  if (h->lidar_worker.active && h->n_sources < kMaxHealthSources) {
    // As a source too, for readers of the version-1 Health (sources only).
    const LidarWorkerHealth& w = h->lidar_worker;
    SourceHealth& s = h->sources[h->n_sources++];
    s = SourceHealth{};
    std::snprintf(s.name.data(), s.name.size(), "lidar_worker");
    s.rate_hz = period_s > 0.0 && w.scans_processed >= worker_base_
                    ? static_cast<double>(w.scans_processed - worker_base_) / period_s
                    : 0.0;
    s.messages = w.scans_processed;
    s.queue_depth = w.queue_depth;
    s.drops = w.scans_dropped + counters_.scans_dropped.load(std::memory_order_relaxed);
    s.late = w.late_map_epochs;
    worker_base_ = w.scans_processed;
  }
  if (h->camera.active && h->n_sources < kMaxHealthSources) {
    // The sky camera as a source too (DDS Health readers): messages = frames received, drops =
    // frames dropped, late = epochs LiDAR only for want of a mask.
    const CameraWorkerHealth& c = h->camera;
    SourceHealth& s = h->sources[h->n_sources++];
    s = SourceHealth{};
    std::snprintf(s.name.data(), s.name.size(), "camera:sky");
    s.rate_hz = period_s > 0.0 && c.frames_received >= camera_base_
                    ? static_cast<double>(c.frames_received - camera_base_) / period_s
                    : 0.0;
    s.messages = c.frames_received;
    s.drops = c.frames_dropped;
    s.late = c.epochs_lidar_only;
    s.parse_errors = c.frame_errors;
    camera_base_ = c.frames_received;
  }
  publisher_->commit_health(slot);
}

void Estimator::run(void (*hook)(bool entering)) {
  if (mode_ != RunMode::kFast) {
    const std::int64_t now = mono_now_ns();
    next_outage_ns_ = now + static_cast<std::int64_t>(options_.gnss_timeout_s * 1e9);
    next_health_ns_ = now + static_cast<std::int64_t>(options_.health_period_s * 1e9);
    rate_base_t_ns_ = now;
  }
  if (hook != nullptr) hook(true);
  const int n = static_cast<int>(channels_.size());
  const auto outage_period = static_cast<std::int64_t>(options_.outage_report_period_s * 1e9);
  const auto health_period = static_cast<std::int64_t>(options_.health_period_s * 1e9);
  const std::int64_t tick_period = options_.output_rate_hz > 0.0
                                       ? static_cast<std::int64_t>(1e9 / options_.output_rate_hz)
                                       : kNever;
  while (!stop_->load(std::memory_order_relaxed)) {
    heartbeat_.fetch_add(1, std::memory_order_relaxed);
    if (mode_ != RunMode::kLive && all_done()) break;

    int best = -1;
    std::int64_t best_rx = kNever;
    for (int j = 0; j < n; ++j) {
      if (const Message* m = channels_[j]->peek()) {
        if (best < 0 || m->rx_mono_ns < best_rx) {
          best = j;
          best_rx = m->rx_mono_ns;
        }
      }
    }
    const std::int64_t due = pending_n_ > 0 ? pending_[pending_head_].due_ns : kNever;
    // In --fast the clock jumps from input to input: health snapshots follow the inputs (one
    // per period of the timeline that saw an input) instead of walking through a gap between
    // recordings of different days period by period.
    const std::int64_t health = mode_ == RunMode::kFast ? kNever : next_health_ns_;
    const std::int64_t timed = std::min({due, next_tick_ns_, health, next_outage_ns_});
    const bool message_first = best >= 0 && best_rx <= timed;
    const std::int64_t event = message_first ? best_rx : timed;

    if (mode_ == RunMode::kFast) {
      if (event == kNever || !ready(event, message_first ? best : -1)) {
        wake_->wait(1'000);
        continue;
      }
      clock_ns_ = std::max(clock_ns_, event);
    } else {
      const std::int64_t now = mono_now_ns();
      if (!message_first && now < timed) {
        const std::int64_t wait_us = std::min<std::int64_t>((timed - now) / 1000 + 1, 20'000);
        wake_->wait(wait_us);
        continue;
      }
      clock_ns_ = now;
    }

    if (message_first) {
      consume(best, clock_ns_);
      if (cloud_n_ > clouds_handed_) hand_over_scans(kNoForce, false);
      if (mode_ == RunMode::kFast && clock_ns_ >= next_health_ns_) {
        publish_health(clock_ns_);
        next_health_ns_ = (clock_ns_ / health_period + 1) * health_period;
      }
    } else if (event == due) {
      process_epoch(clock_ns_);
      if (cloud_n_ > clouds_handed_) hand_over_scans(kNoForce, false);
    } else if (event == next_tick_ns_) {
      const std::int64_t t = next_tick_ns_;
      if (have_fix_ && static_cast<double>(t - fix_meas_ns_) * 1e-9 <= options_.hold_max_s) {
        publish_prediction(t, OutputKind::kPredicted);
        next_tick_ns_ = t + tick_period;
      } else {
        next_tick_ns_ = kNever;  // resumes with the next fix
      }
    } else if (event == next_outage_ns_) {
      if (rovers_ended()) {
        next_outage_ns_ = kNever;  // the end of a replay is not an outage
        continue;
      }
      // The ladder's hold comes before "no solution": while the output ticks still propagate
      // the last fix, the outage is not reported (the mode would flip between hold and none);
      // the first report follows the hold's end.
      const auto hold_ns = static_cast<std::int64_t>(options_.hold_max_s * 1e9);
      const bool holding =
          tick_period != kNever && have_fix_ && clock_ns_ - fix_meas_ns_ <= hold_ns;
      if (!holding && (last_rover_rx_ns_ == kNever ||
                       clock_ns_ - last_rover_rx_ns_ >=
                           static_cast<std::int64_t>(options_.gnss_timeout_s * 1e9))) {
        publish_outage(next_outage_ns_);
      }
      next_outage_ns_ += outage_period;
      if (last_rover_rx_ns_ != kNever) {
        next_outage_ns_ =
            std::max(next_outage_ns_,
                     last_rover_rx_ns_ + static_cast<std::int64_t>(options_.gnss_timeout_s * 1e9));
      }
      if (holding) next_outage_ns_ = std::max(next_outage_ns_, fix_meas_ns_ + hold_ns + 1);
    } else if (event == next_health_ns_) {
      publish_health(next_health_ns_);
      next_health_ns_ += health_period;
    }
  }
  // End of a replay (or stop): the workers let go of the clouds, everything goes back, the final
  // health is published.
  const bool drain = !stop_->load(std::memory_order_relaxed);
  for (AidingProvider* a : providers_) a->close(drain);
  publish_health(clock_ns_);
  for (HeldCloud& h : clouds_) {
    if (h.channel >= 0) channels_[h.channel]->release_cloud(h.slot);
    h.channel = -1;
  }
  cloud_n_ = clouds_handed_ = 0;
  if (hook != nullptr) hook(false);
}

}  // namespace canyon::runtime
