// Seed A wiring for `canyon solve`: Velodyne/Xsens replay readers, map update.
#include "tools/lib/lidar_aiding.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <utility>

#include "core/nlos/nlos_options.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/pcap_source.h"
#include "drivers/velodyne/velodyne_parser.h"
#include "drivers/xsens/mtdata2.h"
#include "drivers/xsens/xsens_parser.h"

namespace canyon {

// ---- Xsens attitude ---------------------------------------------------------------------------

namespace {

class AttitudeSink final : public xsens::XsensSink {
 public:
  AttitudeSink(AhrsTrack* track, const Eigen::Quaterniond& q_imu_body)
      : track_(track), q_imu_body_(q_imu_body) {}
  void on_mtdata2(const xsens::MtData2& m) override {
    using xsens::DataType;
    const bool has_att = m.has(DataType::kQuaternion) || m.has(DataType::kRotationMatrix) ||
                         m.has(DataType::kEulerAngles);
    if (!has_att) {
      ++track_->skipped_no_attitude;
      return;
    }
    const std::optional<GnssTime> t = xsens::utc_time_gpst(m);
    if (!t) {
      ++track_->skipped_no_time;
      return;
    }
    const ImuSample s = xsens::to_imu_sample(m, 0);
    AttitudeSample a;
    a.t_ns = t->ns;
    a.q_enu_body = (s.attitude * q_imu_body_).normalized();
    track_->samples.push_back(a);
  }

 private:
  AhrsTrack* track_;
  Eigen::Quaterniond q_imu_body_;
};

class ImuSink final : public xsens::XsensSink {
 public:
  ImuSink(std::vector<ImuSample>* out, std::size_t* skipped) : out_(out), skipped_(skipped) {}
  void on_mtdata2(const xsens::MtData2& m) override {
    const std::optional<GnssTime> t = xsens::utc_time_gpst(m);
    ImuSample s = xsens::to_imu_sample(m, 0);
    if (!t || !s.has_accel || !s.has_gyro) {
      ++*skipped_;
      return;
    }
    s.gnss_time_ns = t->ns;
    out_->push_back(s);
  }

 private:
  std::vector<ImuSample>* out_;
  std::size_t* skipped_;
};

}  // namespace

Result<std::vector<ImuSample>> load_xsens_imu(const std::string& path, std::size_t* skipped) {
  auto bytes = read_file(path);
  if (!bytes) return bytes.error();
  std::vector<ImuSample> samples;
  std::size_t skip = 0;
  ImuSink sink(&samples, &skip);
  xsens::XsensParser parser(&sink);
  const std::string& b = *bytes;
  parser.feed(std::span<const std::byte>(reinterpret_cast<const std::byte*>(b.data()), b.size()));
  std::stable_sort(samples.begin(), samples.end(), [](const ImuSample& x, const ImuSample& y) {
    return x.gnss_time_ns < y.gnss_time_ns;
  });
  if (skipped != nullptr) *skipped = skip;
  if (samples.empty()) {
    return Error{path + ": no MTData2 message with acceleration, rate of turn and a valid UtcTime"};
  }
  return samples;
}

Result<AhrsTrack> load_xsens_attitude(const std::string& path,
                                      const Eigen::Isometry3d& body_T_imu) {
  auto bytes = read_file(path);
  if (!bytes) return bytes.error();
  AhrsTrack track;
  // q_enu_body = q_enu_imu * q_imu_body, q_imu_body = (body_R_imu)^T.
  const Eigen::Quaterniond q_imu_body(body_T_imu.rotation().transpose());
  AttitudeSink sink(&track, q_imu_body);
  xsens::XsensParser parser(&sink);
  const std::string& b = *bytes;
  parser.feed(std::span<const std::byte>(reinterpret_cast<const std::byte*>(b.data()), b.size()));
  std::stable_sort(
      track.samples.begin(), track.samples.end(),
      [](const AttitudeSample& x, const AttitudeSample& y) { return x.t_ns < y.t_ns; });
  if (track.samples.empty()) {
    return Error{path + ": no MTData2 message with orientation and a valid UtcTime"};
  }
  return track;
}

// ---- Velodyne scans ---------------------------------------------------------------------------

struct VelodyneScanReader::Impl final : public VelodyneSink {
  explicit Impl(const std::string& path)
      : source(PcapSourceOptions{path}), parser(VelodyneCalibration{}, this), buf(65536) {
    parser.set_rx_clock_is_unix_utc(true);
  }
  void on_scan(const VelodyneScan& s) override {
    // Recycle a spent cloud's buffers: no allocation per scan once the pool has warmed up.
    PointCloud c;
    if (!spare.empty()) {
      c = std::move(spare.back());
      spare.pop_back();
    }
    c.t_start_mono_ns = s.cloud.t_start_mono_ns;
    c.t_start = s.cloud.t_start;
    c.has_gnss_time = s.cloud.has_gnss_time;
    c.rings = s.cloud.rings;
    c.points.assign(s.cloud.points.begin(), s.cloud.points.end());
    ready.emplace_back(std::move(c), s.complete);
  }
  void on_position(const VelodynePosition&) override {}

  PcapSource source;
  VelodyneParser parser;
  std::vector<std::byte> buf;
  std::deque<std::pair<PointCloud, bool>> ready;
  std::vector<PointCloud> spare;
  bool eof = false;
};

VelodyneScanReader::VelodyneScanReader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
VelodyneScanReader::~VelodyneScanReader() = default;

Result<std::unique_ptr<VelodyneScanReader>> VelodyneScanReader::open(const std::string& path) {
  auto impl = std::make_unique<Impl>(path);
  if (auto r = impl->source.open(); !r.ok()) return r.error();
  return std::unique_ptr<VelodyneScanReader>(new VelodyneScanReader(std::move(impl)));
}

Result<bool> VelodyneScanReader::next(PointCloud* cloud) {
  Impl& m = *impl_;
  for (;;) {
    while (!m.ready.empty()) {
      auto [c, complete] = std::move(m.ready.front());
      m.ready.pop_front();
      if (!complete) {
        ++incomplete_;  // the stream's first partial revolution, or a flushed tail
        m.spare.push_back(std::move(c));
        continue;
      }
      if (!c.has_gnss_time) {
        ++no_time_;
        m.spare.push_back(std::move(c));
        continue;
      }
      // One clock for all: GPST ns.
      c.t_start_mono_ns = c.t_start.ns;
      std::swap(*cloud, c);
      m.spare.push_back(std::move(c));
      return true;
    }
    if (m.eof) return false;
    RxChunk chunk;
    const ReadStatus st = m.source.read(m.buf, 0, &chunk);
    if (st == ReadStatus::kEndOfInput) {
      m.parser.flush();
      m.eof = true;
      continue;
    }
    if (st == ReadStatus::kError) return Error{m.source.last_error()};
    if (st != ReadStatus::kData) continue;
    m.parser.feed(std::span<const std::byte>(m.buf.data(), chunk.size), chunk.rx_mono_ns);
  }
}

// ---- per-epoch map update ---------------------------------------------------------------------

LidarAiding::LidarAiding(const SeedaConfig& config, std::unique_ptr<VelodyneScanReader> reader,
                         AhrsTrack ahrs, LioFeed lio)
    : pipeline_(config.lidar, config.body_T_lidar),
      reader_(std::move(reader)),
      ahrs_(std::move(ahrs)),
      lio_(lio) {}

Result<bool> LidarAiding::advance_to(GnssTime t, LidarMapInput* map) {
  for (;;) {
    if (!have_pending_ && !at_end_) {
      auto more = reader_->next(&pending_);
      if (!more) return more.error();
      if (*more) {
        have_pending_ = true;
      } else {
        at_end_ = true;
      }
    }
    if (!have_pending_ || scan_end_ns(pending_) > t.ns) break;
    const auto attitude =
        attitude_covering(ahrs_.samples, pending_.t_start_mono_ns, scan_end_ns(pending_));
    const auto w0 = std::chrono::steady_clock::now();
    pipeline_.add_scan(pending_, attitude);
    if (lio_.lio != nullptr) {
      lio_.lio->add_imu_through(*lio_.imu, &next_imu_, scan_end_ns(pending_));
      lio_.lio->add_scan(pending_);
    }
    const double dt_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
    stats_.scan_time_s += dt_s;
    stats_.max_scan_time_s = std::max(stats_.max_scan_time_s, dt_s);
    have_pending_ = false;
  }
  pipeline_.apply_map(t.ns, map);
  const LidarNlosPipelineStats& p = pipeline_.stats();
  stats_.scans = p.scans;
  stats_.scans_icp = p.scans_icp;
  stats_.scans_motion = p.scans_motion;
  stats_.scans_no_attitude = p.scans_no_attitude;
  stats_.epochs_with_map = p.epochs_with_map;
  stats_.epochs_without_map = p.epochs_without_map;
  stats_.last_map_points = p.last_map_points;
  stats_.odometry_restarts = p.odometry_restarts;
  return true;
}

Result<std::unique_ptr<SeedaSolver>> SeedaSolver::create(const SeedaSolverInputs& in) {
  Result<SeedaConfig> cfg = in.config_path.empty() ? Result<SeedaConfig>(default_seeda_config())
                                                   : load_seeda_config(in.config_path);
  if (!cfg) return cfg.error();
  if (in.lidar_path.empty() || in.imu_path.empty())
    return Error{"the LiDAR-aided modes need --lidar FILE.pcap and --imu FILE.xbus"};
  auto reader = VelodyneScanReader::open(in.lidar_path);
  if (!reader) return reader.error();
  auto ahrs = load_xsens_attitude(in.imu_path, cfg->body_T_imu);
  if (!ahrs) return ahrs.error();

  auto stage_options = seeda_stage_options(*cfg, in.mode, in.spp, in.sensor);
  if (!stage_options) return stage_options.error();
  const NlosStageOptions& so = *stage_options;
  std::unique_ptr<CameraAiding> camera;
  if (in.sensor != NlosSensorMode::kLidar) {
    const bool segment = !in.sky_images_dir.empty();
    if (in.sky_masks_dir.empty() == !segment) {
      return Error{std::string("--nlos ") + std::string(to_string(in.sensor)) +
                   " needs one of --sky-masks DIR (masks.csv and the mask PNGs) or --sky-images "
                   "DIR (images.csv and the images, segmented)"};
    }
    if (segment && !in.make_segmenter) return Error{"--sky-images: no segmenter given"};
    const std::string& dir = segment ? in.sky_images_dir : in.sky_masks_dir;
    auto cam = load_sky_camera(in.fisheye_path, dir);
    if (!cam) return cam.error();
    auto masks =
        segment ? open_segmented_sequence(dir, in.make_segmenter) : open_mask_sequence(dir);
    if (!masks) return masks.error();
    if (!(in.max_mask_age_s >= 0.0 && in.max_mask_age_s <= 10.0)) {
      return Error{"mask age limit: " + std::to_string(in.max_mask_age_s) + " outside [0, 10] s"};
    }
    auto c = CameraAiding::create(std::move(*masks), *cam, std::llround(in.max_mask_age_s * 1e9));
    if (!c) return c.error();
    camera = std::move(*c);
  }

  std::unique_ptr<SeedaSolver> s(new SeedaSolver());
  s->nlos_ = std::make_unique<NlosAidedWls>(so);
  if (in.initial_ecef_m.norm() > 6.0e6) s->nlos_->set_initial_position(in.initial_ecef_m);
  s->stage_ = s->nlos_.get();
  LioFeed feed;
  if (in.lio) {
    auto imu = load_xsens_imu(in.imu_path);
    if (!imu) return imu.error();
    s->imu_ = std::move(*imu);
    // Offline: deterministic, no wall-clock solver budget.
    const fusion::LioOptions lo =
        seeda_lio_options(*cfg, in.initial_ecef_m, fusion::kNoSolverBudget_s);
    s->lio_ = std::make_unique<fusion::LioEstimator>(lo, seeda_imu_T_lidar(*cfg));
    if (!in.lio_external_feedback) {
      s->lio_link_ = std::make_unique<fusion::DirectLioLink>(s->lio_.get());
      fusion::LioStageOptions st;
      st.lever_arm_m = lo.window.lever_arm_m;
      s->lio_stage_ =
          std::make_unique<fusion::LioAidedStage>(s->nlos_.get(), s->lio_link_.get(), st);
      s->stage_ = s->lio_stage_.get();
    }
    feed = LioFeed{s->lio_.get(), &s->imu_};
    s->lio_map_ = in.lio_map;
  } else if (in.lio_map || in.lio_external_feedback) {
    return Error{"--lio-map needs --lio (the map is the LIO's)"};
  }
  s->aiding_ = std::make_unique<LidarAiding>(*cfg, std::move(*reader), std::move(*ahrs), feed);
  s->camera_ = std::move(camera);
  return s;
}

Result<bool> SeedaSolver::process(const EpochContext& ctx, PositionSolution* out) {
  const auto w0 = std::chrono::steady_clock::now();
  auto r = aiding_->advance_to(ctx.rover->t, &map_);
  if (!r) return r.error();
  if (lio_map_) {
    // The LIO's PCM in place of the sliding-window map: the same occupancy queries, re-anchored
    // from the newest map slot's LiDAR centre to the LiDAR at the epoch (the window's frame, in
    // which the map is kept; the offset not yet fed back is under 5 cm).
    map_ = LidarMapInput{};
    const double dt = static_cast<double>(ctx.rover->t.ns - lio_->newest_t_ns()) * 1e-9;
    if (lio_->started() && lio_->map().scans() > 0 && dt > -0.05 && dt <= 0.5) {
      const Eigen::Isometry3d w_lidar = lio_->world_T_imu() * lio_->imu_T_lidar();
      const Eigen::Vector3d p_lidar =
          w_lidar.translation() - lio_->map_offset_m() + lio_->window().newest().velocity() * dt;
      lio_shifted_.set(&lio_->map(), p_lidar - lio_->map().origin_world());
      map_.map = &lio_shifted_;
      map_.enu_from_lidar = w_lidar.rotation();
      ++epochs_lio_map_;
    }
  }
  EpochContext mapped = ctx;
  if (camera_) {
    auto c = camera_->advance_to(ctx.rover->t, aiding_->ahrs().samples, &sky_);
    if (!c) return c.error();
    if (*c) mapped.sky_mask = &sky_;
  }
  const auto w1 = std::chrono::steady_clock::now();
  mapped.lidar_map = &map_;
  stage_->process(mapped, out);
  const auto w2 = std::chrono::steady_clock::now();
  const double st = std::chrono::duration<double>(w2 - w1).count();
  stage_time_s_ += st;
  max_stage_time_s_ = std::max(max_stage_time_s_, st);
  total_time_s_ += std::chrono::duration<double>(w2 - w0).count();
  ++epochs_;
  for (const NlosSatResult& sr : nlos_->sats()) {
    if (sr.cls == NlosClass::kUnknown) continue;
    ++classified_;
    if (is_nlos(sr.cls)) {
      ++nlos_detected_;
      ++decided_by_nlos_[static_cast<std::size_t>(sr.decided_by)];
    }
    if (sr.cls == NlosClass::kCnlos) ++cnlos_;
    if (sr.cls == NlosClass::kFnlos) ++fnlos_;
  }
  return true;
}

std::vector<SatLogColumn> SeedaSolver::sat_log_columns() const {
  std::vector<SatLogColumn> cols = default_sat_log_columns();
  const NlosAidedWls* stage = nlos_.get();
  // The log is written right after process(): sats() is this epoch's classification.
  auto find = [stage](const SatReport& sat) -> const NlosSatResult* {
    for (const NlosSatResult& r : stage->sats())
      if (r.sat == sat.sat) return &r;
    return nullptr;
  };
  cols.push_back({"class", [find](GnssTime, const PositionSolution&, const SatReport& sat) {
                    const NlosSatResult* r = find(sat);
                    return std::string(to_string(r == nullptr ? NlosClass::kUnknown : r->cls));
                  }});
  cols.push_back({"delay_m", [find](GnssTime, const PositionSolution&, const SatReport& sat) {
                    const NlosSatResult* r = find(sat);
                    if (r == nullptr || r->cls != NlosClass::kCnlos || !std::isfinite(r->delay_m))
                      return std::string();
                    char buf[32];
                    std::snprintf(buf, sizeof(buf), "%.3f", r->delay_m);
                    return std::string(buf);
                  }});
  // Blocked signals in cr-wls: how far below the learned LOS C/N0 level (FNLOS without a
  // reflector search beyond NlosOptions::max_reflection_loss_db).
  cols.push_back(
      {"cn0_deficit_db", [find](GnssTime, const PositionSolution&, const SatReport& sat) {
         const NlosSatResult* r = find(sat);
         if (r == nullptr || !std::isfinite(r->cn0_deficit_db)) return std::string();
         char buf[32];
         std::snprintf(buf, sizeof(buf), "%.1f", r->cn0_deficit_db);
         return std::string(buf);
       }});
  if (!camera_) return cols;  // lidar: the columns (and bytes) of before the camera
  cols.push_back({"nlos_sensor", [find](GnssTime, const PositionSolution&, const SatReport& sat) {
                    const NlosSatResult* r = find(sat);
                    return std::string(to_string(r == nullptr ? NlosSensor::kNone : r->decided_by));
                  }});
  cols.push_back({"sky", [find](GnssTime, const PositionSolution&, const SatReport& sat) {
                    const NlosSatResult* r = find(sat);
                    if (r == nullptr || !std::isfinite(r->sky_margin_px)) return std::string();
                    return std::string(vision::to_string(r->sky));
                  }});
  cols.push_back({"sky_margin_px", [find](GnssTime, const PositionSolution&, const SatReport& sat) {
                    const NlosSatResult* r = find(sat);
                    if (r == nullptr || !std::isfinite(r->sky_margin_px)) return std::string();
                    char buf[32];
                    std::snprintf(buf, sizeof(buf), "%.1f", r->sky_margin_px);
                    return std::string(buf);
                  }});
  // Map reflectors the camera's skyline rejected (SkylineModel) before the one used, if any.
  cols.push_back(
      {"reflectors_rejected", [find](GnssTime, const PositionSolution&, const SatReport& sat) {
         const NlosSatResult* r = find(sat);
         if (r == nullptr || r->reflectors_rejected == 0) return std::string();
         return std::to_string(r->reflectors_rejected);
       }});
  return cols;
}

std::string SeedaSolver::summary() const {
  const LidarAidingStats& a = aiding_->stats();
  const double n_scan = a.scans == 0 ? 1.0 : static_cast<double>(a.scans);
  const double n_ep = epochs_ == 0 ? 1.0 : static_cast<double>(epochs_);
  char buf[768];
  std::snprintf(buf, sizeof(buf),
                "canyon solve: %s: %zu scans (%zu ICP, %zu motion model, %zu without attitude), "
                "%.1f ms/scan mean, %.1f ms max; %zu epochs with map, %zu without; stage %.2f "
                "ms/epoch mean (%.2f max), whole pipeline %.1f ms/epoch; map %zu points; "
                "classified %zu sat-epochs, NLOS %zu (CNLOS %zu, FNLOS %zu); %zu odometry "
                "restarts\n",
                std::string(to_string(nlos_->options().mode)).c_str(), a.scans, a.scans_icp,
                a.scans_motion, a.scans_no_attitude, 1e3 * a.scan_time_s / n_scan,
                1e3 * a.max_scan_time_s, a.epochs_with_map, a.epochs_without_map,
                1e3 * stage_time_s_ / n_ep, 1e3 * max_stage_time_s_, 1e3 * total_time_s_ / n_ep,
                a.last_map_points, classified_, nlos_detected_, cnlos_, fnlos_,
                a.odometry_restarts);
  std::string out = buf;
  if (camera_) {
    const CameraAidingStats& c = camera_->stats();
    std::snprintf(buf, sizeof(buf),
                  "canyon solve: nlos %s: %zu masks read (%zu never used); %zu epochs with a "
                  "mask (oldest used %.2f s), LiDAR only: %zu before the first mask, %zu with a "
                  "mask too old, %zu without attitude; NLOS decided by lidar %zu, camera %zu, "
                  "both %zu\n",
                  std::string(to_string(nlos_->options().sensor)).c_str(), c.masks_read,
                  c.masks_unused, c.epochs_with_mask, c.max_age_used_s, c.epochs_no_mask,
                  c.epochs_mask_too_old, c.epochs_no_attitude,
                  decided_by_nlos_[static_cast<std::size_t>(NlosSensor::kLidar)],
                  decided_by_nlos_[static_cast<std::size_t>(NlosSensor::kCamera)],
                  decided_by_nlos_[static_cast<std::size_t>(NlosSensor::kBoth)]);
    out += buf;
  }
  if (lio_ && lio_stage_) {
    std::snprintf(buf, sizeof(buf),
                  "canyon solve: lio: %zu epochs on fixes, %zu dead reckoning; %zu fixes "
                  "rejected by the gate; %zu map shifts by the feedback; %zu restarts; %zu "
                  "epochs classified on the LIO's map\n",
                  static_cast<std::size_t>(lio_stage_->lio_fixes()),
                  static_cast<std::size_t>(lio_stage_->lio_dead_reckoning()),
                  lio_->positions_rejected(), lio_->map_shifts(), lio_->restarts(),
                  epochs_lio_map_);
    out += buf;
  }
  return out;
}

}  // namespace canyon
