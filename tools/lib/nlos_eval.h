// NLOS detection scoring of a `canyon solve --sat-log` against the simulator's labels.csv:
// precision / recall of the LiDAR classification and the CNLOS excess-delay error.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "tools/lib/truth.h"
#include "tools/sim/scenario.h"
#include "tools/sim/scene.h"

namespace canyon {

struct NlosEvalOptions {
  // Epochs of the two files match when their times differ by at most this.
  double match_tolerance_s = 0.05;
};

struct NlosEvalResult {
  // Satellite-epochs present in both files with a LiDAR class (UNKNOWN rows are not scored).
  std::size_t matched = 0;
  std::size_t unclassified = 0;  // sat-log rows with class UNKNOWN (or empty) that have a label
  std::size_t unclassified_nlos = 0;  // of those, labelled NLOS (an aided solver weighs them LOS)
  std::size_t unlabelled = 0;         // classified sat-log rows without a label
  // Positive = NLOS (truth: label NLOS; LOS and MULTIPATH have a direct path, so negative).
  std::size_t tp = 0, fp = 0, fn = 0, tn = 0;
  double precision = 0.0;  // tp / (tp + fp); NaN without detections
  double recall = 0.0;     // tp / (tp + fn); NaN without truly NLOS satellites
  // tp / (tp + fn + unclassified_nlos): the share of all labelled NLOS found (a classifier that
  // abstains, as the camera at a mask edge, is not scored on what it skipped by `recall`).
  double recall_all = 0.0;
  // CNLOS rows whose label is NLOS with a finite true excess: |delay_m - excess_m|.
  std::size_t cnlos_true_nlos = 0;
  double cnlos_delay_err_median_m = 0.0;  // NaN when none
  double cnlos_delay_err_p90_m = 0.0;
  std::size_t cnlos = 0, fnlos = 0;  // among the matched rows
};

// In-memory form for tests: the text of labels.csv (week,tow,sat,class,excess_m) and of a sat log
// with at least the columns week,tow,sat,class,delay_m (any order, found by header name).
Result<NlosEvalResult> evaluate_nlos(std::string_view labels_csv, std::string_view sat_log_csv,
                                     const NlosEvalOptions& options = NlosEvalOptions{});
// Accumulates several runs (e.g. both canyons) into one score.
NlosEvalResult merge_nlos_results(const std::vector<NlosEvalResult>& parts,
                                  const std::vector<std::vector<double>>& delay_errors);
// The same from files; delay_errors_m (optional) receives the individual CNLOS errors.
Result<NlosEvalResult> evaluate_nlos_files(const std::string& labels_path,
                                           const std::string& sat_log_path,
                                           const NlosEvalOptions& options = NlosEvalOptions{},
                                           std::vector<double>* delay_errors_m = nullptr);
Result<NlosEvalResult> evaluate_nlos(std::string_view labels_csv, std::string_view sat_log_csv,
                                     const NlosEvalOptions& options,
                                     std::vector<double>* delay_errors_m);

// One human-readable line block.
std::string format_nlos_eval(const NlosEvalResult& r, std::string_view label);

// ---- Reach ceiling: the NLOS recall any sliding-window map of a level LiDAR can reach ----
//
// A satellite is detected as NLOS when its ray meets map points before it leaves the map. In the
// simulator's scene the ray from the true antenna position enters its blocking building through a
// facade at height z (Scene::first_facade_hit). A level LiDAR with top beam elevation b and range
// R puts no facade point higher than z_lidar + R tan b into any map, and a map reaching W m back
// along the drive holds facade points up to z_lidar + tan b * min(hypot(W, d), R) (d: horizontal
// distance from the antenna to the entry). A labelled NLOS whose entry lies above that is beyond
// every map of this sensor. A ray without a facade entry is blocked by a bus (or, with the solver's
// az/el rather than the truth's, by nothing at all): a bus is low, so that counts as reachable.

struct ReachOptions {
  double window_m = 80.0;  // the map's reach back along the drive (40 keyframes x 2 m)
  // The sensor; reach_options_from_scenario fills them from the scenario's LiDAR.
  double top_beam_deg = 0.0;           // elevation of the highest beam (sensor level)
  double range_m = 0.0;                // maximum range
  double lidar_below_antenna_m = 0.0;  // LiDAR origin below the antenna phase centre
  double match_tolerance_s = 0.05;     // epoch match between labels, sat log and truth
};

// Top beam from the scenario's HDL-32E calibration (the factory table without one), range from
// lidar.max_range_m, LiDAR height from mount.lidar_to_body; window and tolerance as given.
Result<ReachOptions> reach_options_from_scenario(const sim::Scenario& sc, ReachOptions base);
// Empty when valid, otherwise `key: value outside [min, max] unit`.
std::string validate_reach_options(const ReachOptions& o);

// What the satellite ray from the antenna meets first among the blockers that matter.
enum class ReachBlocker : std::uint8_t { kFacade, kBus, kNone };
struct ReachRay {
  ReachBlocker blocker = ReachBlocker::kNone;
  double entry_horizontal_m = 0.0;  // kFacade: horizontal distance antenna -> entry
  double entry_height_m = 0.0;      // kFacade: height of the entry above the ground (z = 0)
  bool bus_in_front = false;        // kFacade: a bus also blocks the ray before the facade
};
// Traces the ray antenna_m + s u (scene ENU) through the scene at t_s (buses move).
ReachRay trace_reach_ray(const sim::Scene& scene, const Eigen::Vector3d& antenna_m,
                         const Eigen::Vector3d& u, double t_s);

struct ReachDecision {
  bool any_window = false;  // some map of this sensor can hold the entry point
  bool window = false;      // a map reaching window_m back can
};
// antenna_z_m: antenna height in the scene (z = 0 on the ground).
ReachDecision decide_reach(const ReachRay& ray, double antenna_z_m, const ReachOptions& o);

struct ReachResult {
  // Sat-log rows labelled NLOS with a truth position and an az/el.
  std::size_t labelled_nlos = 0;
  std::size_t detected = 0;      // of those, class NLOS, CNLOS or FNLOS in the sat log
  std::size_t reach_window = 0;  // of those, decide_reach(...).window
  std::size_t reach_any = 0;
  std::size_t no_direction = 0;  // labelled NLOS rows without az/el (no fix): left out
  std::size_t no_truth = 0;      // labelled NLOS rows without a truth epoch: left out
  // How the labelled_nlos rays end (trace_reach_ray).
  std::size_t facade = 0, facade_bus_in_front = 0, bus_only = 0, no_blocker = 0;
  double recall = 0.0;          // detected / labelled_nlos (NaN when none)
  double ceiling_window = 0.0;  // reach_window / labelled_nlos
  double ceiling_any = 0.0;
};

// Antenna positions in the scene frame, from the simulator's truth.csv.
struct ScenePoint {
  GnssTime t;
  Eigen::Vector3d enu_m = Eigen::Vector3d::Zero();
};
std::vector<ScenePoint> truth_in_scene(const Truth& truth, const sim::Scenario& sc);

// labels_csv as for evaluate_nlos; sat_log_csv needs week,tow,sat,az_deg,el_deg,class.
// Bus positions are taken at t - sc.start.
Result<ReachResult> evaluate_reach(std::string_view labels_csv, std::string_view sat_log_csv,
                                   const std::vector<ScenePoint>& truth, const sim::Scenario& sc,
                                   const sim::Scene& scene, const ReachOptions& o);
std::string format_reach(const ReachResult& r, const ReachOptions& o, std::string_view label);

}  // namespace canyon
