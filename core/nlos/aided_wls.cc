// The LiDAR-aided WLS stage (seed Fig. 2: detection, correction, remodeling, least squares).
#include "core/nlos/aided_wls.h"

#include <cmath>

#include "core/geo/geodesy.h"
#include "core/gnss/constants.h"
#include "core/gnss/ephemeris.h"

namespace canyon {

bool NlosStageOptions::is_valid(std::string* error) const {
  if (mode != NlosMode::kWls && mode != NlosMode::kWlsNe && mode != NlosMode::kRWls &&
      mode != NlosMode::kCrWls) {
    if (error != nullptr) *error = "mode: unknown mode";
    return false;
  }
  if (!camera.is_valid(error)) {
    if (error != nullptr) *error = "camera." + *error;
    return false;
  }
  if (!nlos.is_valid(error)) {
    if (error != nullptr) *error = "nlos." + *error;
    return false;
  }
  if (!spp.is_valid(error)) {
    if (error != nullptr) *error = "spp." + *error;
    return false;
  }
  if (!(max_fix_age_s >= 0.0 && max_fix_age_s <= 3600.0)) {
    if (error != nullptr) {
      char buf[96];
      std::snprintf(buf, sizeof(buf), "max_fix_age_s: %g outside [0, 3600] s", max_fix_age_s);
      *error = buf;
    }
    return false;
  }
  return true;
}

NlosAidedWls::NlosAidedWls(const NlosStageOptions& options, const MotionHoldOptions& prediction)
    : SnapshotStage(prediction),
      options_(options),
      wls_(options.spp),
      pre_(options.spp),
      marcher_(nullptr, options.nlos),
      reflector_(&marcher_) {
  weight_scale_.fill(1.0);
  correction_m_.fill(NAN);
  // The unaided fix for az/el may first run after many epochs (RTK-NE classifies only with a
  // map): its report list must not be allocated then.
  pre_sol_.sats.reserve(kMaxSatIndex);
  aiding_.weight_scale = weight_scale_;
  aiding_.pseudorange_correction_m = correction_m_;
  aiding_.los_class = los_class_;
  aiding_.class_sensor = class_sensor_;
}

void NlosAidedWls::reset_solver() {
  wls_.reset();
  pre_.reset();
  have_fix_ = false;
  los_cn0_.reset();
  n_results_ = 0;
  weight_scale_.fill(1.0);
  correction_m_.fill(NAN);
  los_class_.fill(LosClass::kUnknown);
  class_sensor_.fill(NlosSensor::kNone);
}

void NlosAidedWls::set_initial_position(const Eigen::Vector3d& ecef_m) {
  wls_.set_initial_position(ecef_m);
  pre_.set_initial_position(ecef_m);
}

void NlosAidedWls::solve(const EpochContext& ctx, PositionSolution* out) {
  // Undo last epoch's entries only (the arrays are kMaxSatIndex long).
  for (std::size_t i = 0; i < n_results_; ++i) {
    const auto idx = static_cast<std::size_t>(results_[i].sat.index());
    weight_scale_[idx] = 1.0;
    correction_m_[idx] = NAN;
    los_class_[idx] = LosClass::kUnknown;
    class_sensor_[idx] = NlosSensor::kNone;
  }
  n_results_ = 0;
  queries_ = 0;
  const OccupancyQuery* map = ctx.lidar_map != nullptr ? ctx.lidar_map->map : nullptr;
  const Eigen::Matrix3d enu_from_lidar =
      ctx.lidar_map != nullptr ? ctx.lidar_map->enu_from_lidar : Eigen::Matrix3d::Identity();
  marcher_ = RayMarcher(map, options_.nlos);
  // The evidence this sensor mode reads: the camera mode uses the map only for the reflector
  // search, the lidar mode never looks at a mask.
  const NlosSensorMode sensor = options_.sensor;
  const SkyMaskInput* sky = sensor != NlosSensorMode::kLidar && ctx.sky_mask != nullptr &&
                                    ctx.sky_mask->camera != nullptr &&
                                    ctx.sky_mask->mask.data != nullptr
                                ? ctx.sky_mask
                                : nullptr;
  const bool ray_cast = map != nullptr && sensor != NlosSensorMode::kCamera;
  const bool classify = (ray_cast || sky != nullptr) && ctx.rover != nullptr &&
                        ctx.ephemerides != nullptr &&
                        (options_.mode != NlosMode::kWls || options_.classify_in_wls);
  if (!classify) {
    wls_.process(ctx, out);
    if (out->status == SolutionStatus::kOk && ctx.rover != nullptr) {
      have_fix_ = true;
      fix_t_ = ctx.rover->t;
      fix_ecef_m_ = out->ecef_m;
    }
    return;
  }
  const ObsEpoch& epoch = *ctx.rover;
  // Linearisation point for azimuth and elevation.
  bool have_position = false;
  Eigen::Vector3d rcv = fix_ecef_m_;
  if (have_fix_ && std::abs(epoch.t - fix_t_) <= options_.max_fix_age_s) {
    have_position = true;
  } else {
    EpochContext plain = ctx;
    plain.aiding = nullptr;
    pre_.process(plain, &pre_sol_);
    if (pre_sol_.status == SolutionStatus::kOk) {
      rcv = pre_sol_.ecef_m;
      have_position = true;
    }
  }
  const Eigen::Vector3d antenna = antenna_in_map(options_.nlos, enu_from_lidar);
  // The camera's check of the map's reflectors (SkylineModel), with a mask.
  const bool check_reflectors = sky != nullptr && options_.camera.reflection_check_range_m > 0.0;
  if (check_reflectors) {
    skyline_.begin_epoch(sky, &marcher_, antenna, options_.camera.reflection_check_range_m);
  }
  for (const SatObs& so : epoch.sats) {
    if (n_results_ >= results_.size()) break;
    NlosSatResult& res = results_[n_results_++];
    res = NlosSatResult{};
    res.sat = so.sat;
    if (!have_position) continue;
    // Transmission ~ range / c before reception; 75 ms is right to 10 ms for any MEO/GEO
    // satellite, i.e. to a few milli-degrees of azimuth and elevation.
    const std::optional<SatState> st = ctx.ephemerides->compute(so.sat, epoch.t.plus_s(-0.075));
    if (!st) continue;
    const geo::AzEl ae = geo::azimuth_elevation(rcv, st->pos_m);
    res.az_rad = ae.az_rad;
    res.el_rad = ae.el_rad;
    if (!(ae.el_rad > 0.0)) continue;
    const SignalObs* sig = primary_signal(so);
    res.cn0_dbhz = sig != nullptr ? sig->cn0_dbhz : 0.0;
    PathEvidence lidar = PathEvidence::kNone;
    if (ray_cast) {
      const RayResult ray = marcher_.march(antenna, enu_direction(ae.az_rad, ae.el_rad));
      queries_ += ray.queries;
      lidar = ray.blocked ? PathEvidence::kBlocked : PathEvidence::kClear;
      if (ray.blocked) res.blocked_m = ray.distance_m;
    }
    PathEvidence camera = PathEvidence::kNone;
    if (sky != nullptr) {
      res.sky = classify_sky(*sky, vision::SatDirection{ae.az_rad, ae.el_rad}, options_.camera,
                             &res.sky_margin_px);
      camera = camera_evidence(res.sky);
    }
    const NlosDecision decision = decide_nlos(sensor, lidar, camera);
    res.decided_by = decision.by;
    if (decision.path == PathEvidence::kNone) continue;
    if (decision.path == PathEvidence::kClear) {
      res.cls = NlosClass::kLos;
      continue;
    }
    if (options_.mode != NlosMode::kCrWls) {
      res.cls = NlosClass::kNlos;
      continue;
    }
    // Weaker than one reflection leaves a signal: no one-bounce delay to correct (los_cn0.h).
    const double level_dbhz = los_cn0_.level_dbhz(so.sat.sys, ae.el_rad);
    res.cn0_deficit_db = level_dbhz - res.cn0_dbhz;
    if (options_.nlos.max_reflection_loss_db > 0.0 && res.cn0_dbhz > 0.0 &&
        res.cn0_deficit_db > options_.nlos.max_reflection_loss_db) {
      res.cls = NlosClass::kFnlos;
      continue;
    }
    // Blocked by the camera alone with no map to search: the delay is unknown.
    if (map == nullptr) {
      res.cls = NlosClass::kFnlos;
      continue;
    }
    const Reflection refl =
        reflector_.search(antenna, ae.az_rad, ae.el_rad, check_reflectors ? &skyline_ : nullptr);
    queries_ += refl.queries;
    res.reflectors_rejected = refl.rejected_by_check;
    if (refl.found && std::isfinite(refl.excess_m)) {
      res.cls = NlosClass::kCnlos;
      res.delay_m = refl.excess_m;
      res.reflector_path_m = refl.path_m;
    } else {
      res.cls = NlosClass::kFnlos;
    }
  }
  // This epoch's LOS signals teach the level for the next epochs (causal: an epoch is never
  // judged against itself).
  for (std::size_t i = 0; i < n_results_; ++i) {
    const NlosSatResult& r = results_[i];
    if (r.cls == NlosClass::kLos) los_cn0_.add(r.sat.sys, r.el_rad, r.cn0_dbhz);
  }
  fill_nlos_aiding(options_.mode, options_.nlos.fnlos_weight_scale,
                   std::span<NlosSatResult>(results_.data(), n_results_), weight_scale_,
                   correction_m_, options_.nlos.cnlos_weight_scale);
  for (std::size_t i = 0; i < n_results_; ++i) {
    const NlosSatResult& r = results_[i];
    los_class_[static_cast<std::size_t>(r.sat.index())] = to_los_class(r.cls);
    class_sensor_[static_cast<std::size_t>(r.sat.index())] = r.decided_by;
  }
  EpochContext aided = ctx;
  if (options_.mode != NlosMode::kWls) aided.aiding = &aiding_;
  wls_.process(aided, out);
  if (out->status == SolutionStatus::kOk) {
    have_fix_ = true;
    fix_t_ = epoch.t;
    fix_ecef_m_ = out->ecef_m;
  }
}

}  // namespace canyon
