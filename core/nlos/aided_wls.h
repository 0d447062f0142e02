// The LiDAR-aided WLS stage: NLOS detection, reflector correction and remodeling in front of the
// WLS stage, one instance per mode of the seed's Table 1 (wls, wls-ne, r-wls, cr-wls).
#pragma once

#include <Eigen/Core>
#include <array>
#include <span>
#include <string>
#include <string_view>

#include "core/estimator/snapshot_stage.h"
#include "core/estimator/stage.h"
#include "core/gnss/spp.h"
#include "core/nlos/camera_nlos.h"
#include "core/nlos/detect.h"
#include "core/nlos/los_cn0.h"
#include "core/nlos/nlos_options.h"
#include "core/nlos/occupancy.h"
#include "core/nlos/reflect.h"
#include "core/nlos/weights.h"
#include "core/time/gnss_time.h"

namespace canyon {

struct NlosStageOptions {
  NlosMode mode = NlosMode::kCrWls;
  NlosOptions nlos;
  SppOptions spp;
  // Satellite azimuth/elevation come from the previous fix when it is at most this old (1 min
  // of driving at 20 m/s moves the receiver 1.2 km: 0.003 deg at GNSS orbit distances), else
  // from an unaided WLS fix of this epoch.
  double max_fix_age_s = 60.0;
  // Classify even in mode wls (for the sat-log class column), without aiding the fix.
  bool classify_in_wls = true;
  // Whose evidence classifies (camera_nlos.h): the LiDAR map (default), the sky mask
  // (EpochContext::sky_mask), or both fused. The reflector search needs the map in every case.
  NlosSensorMode sensor = NlosSensorMode::kLidar;
  CameraNlosOptions camera;

  bool is_valid(std::string* error) const;
};

// Usage per epoch: process() with EpochContext::lidar_map pointing at this epoch's map (the
// sliding-window map or the LIO's) and, for the camera and fused sensor modes,
// EpochContext::sky_mask at the epoch's sky mask. Without the evidence its sensor mode reads (no
// map in lidar mode, neither map nor mask in the others) it is the plain WLS stage and
// classifies nothing. process() allocates nothing after the first epochs (its
// scratch is sized at construction; the wrapped WLS stages keep their own promise).
class NlosAidedWls final : public SnapshotStage {
 public:
  explicit NlosAidedWls(const NlosStageOptions& options = NlosStageOptions{},
                        const MotionHoldOptions& prediction = MotionHoldOptions{});
  // The reflector search points at this instance's marcher.
  NlosAidedWls(const NlosAidedWls&) = delete;
  NlosAidedWls& operator=(const NlosAidedWls&) = delete;

  std::string_view name() const override { return to_string(options_.mode); }

  void set_initial_position(const Eigen::Vector3d& ecef_m);

  // The satellites of the last epoch, in the epoch's order (unknown where not classified).
  std::span<const NlosSatResult> sats() const { return {results_.data(), n_results_}; }
  // The aiding handed to the WLS stage in the last epoch (kMaxSatIndex long).
  std::span<const double> weight_scale() const { return weight_scale_; }
  std::span<const double> correction_m() const { return correction_m_; }
  std::span<const LosClass> los_class() const { return los_class_; }
  // The last epoch's classification as aiding for another stage (RTK-NE), valid until the next
  // process().
  const SppAiding& aiding() const { return aiding_; }
  const NlosStageOptions& options() const { return options_; }
  const WlsStage& wls() const { return wls_; }
  // Map queries spent by detection and correction in the last epoch.
  long long queries() const { return queries_; }

 private:
  void solve(const EpochContext& ctx, PositionSolution* out) override;
  void reset_solver() override;
  NlosStageOptions options_;
  WlsStage wls_;  // the final, aided fix
  WlsStage pre_;  // an unaided fix for az/el when no recent fix exists
  RayMarcher marcher_;
  ReflectorSearch reflector_;
  SkylineModel skyline_;  // the camera's check of the reflector (fused / camera)
  LosCn0Level los_cn0_;
  bool have_fix_ = false;
  GnssTime fix_t_;
  Eigen::Vector3d fix_ecef_m_ = Eigen::Vector3d::Zero();
  PositionSolution pre_sol_;
  std::array<NlosSatResult, kMaxSatIndex> results_{};
  std::size_t n_results_ = 0;
  std::array<double, kMaxSatIndex> weight_scale_{};
  std::array<double, kMaxSatIndex> correction_m_{};
  std::array<LosClass, kMaxSatIndex> los_class_{};
  std::array<NlosSensor, kMaxSatIndex> class_sensor_{};
  SppAiding aiding_;
  long long queries_ = 0;
};

}  // namespace canyon
