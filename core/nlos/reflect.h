// Reflector search in the LiDAR map and the excess path of the reflected NLOS signal (seed
// Eq. 6, claims 10-11).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "core/nlos/detect.h"

namespace canyon {

// Excess path of a signal from a distant satellite (unit direction sat_dir, ENU) reflected
// specularly by a plane with unit normal `normal` (pointing to the receiver's side) whose
// perpendicular distance from the antenna is wall_distance_m.
//
// Derivation (image method; the seed's Eq. 6 is unreadable in the text). The reflected ray
// that reaches antenna A is the straight ray that would reach the mirror image of A in the
// plane, A' = A - 2 D n (D = n . (A - p) > 0 for any point p of the plane). For a satellite at
// S with |S - A| >> D the plane wave arrives along -s, so ranges differ by the projection of
// the displacement on s: |S - A'| - |S - A| = -(A' - A) . s + O(D^2 / |S - A|) = 2 D (n . s).
// The reflected path S -> P -> A equals |S - A'| (P on the plane, |P - A| = |P - A'|), hence
//   excess = 2 D (n . s)   (error ~ D^2 / 20,000 km: micrometres).
// For a vertical wall with normal azimuth az_n and a satellite at (az, el), n . s =
// cos(el) cos(az - az_n), so excess = 2 D cos(el) cos(az - az_n); facing the wall
// (az = az_n) it is 2 D cos(el) = D sec(el) (1 + cos 2 el), the form of the NLOS error model
// in Hsu's work that the seed's Eq. 6 (with its sec) appears to be built on.
// Returns NaN when the satellite is behind the plane (n . s <= 0): no specular path exists.
double reflection_excess_m(double wall_distance_m, const Eigen::Vector3d& normal,
                           const Eigen::Vector3d& sat_dir);

// A second opinion on a candidate's reflected ray, from the reflection point to the satellite,
// by a sensor that sees what the map does not (the sky camera's skyline: SkylineModel in
// camera_nlos.h). The LiDAR map holds a street's facades only up to a few metres, so its own test
// of that ray misses the upper floors across the street.
class ReflectedRayCheck {
 public:
  virtual ~ReflectedRayCheck() = default;
  // Whether the ray from point_m (on a facade with unit normal `normal` towards the antenna)
  // along sat_dir is blocked. Adds the map queries it spends to *queries.
  virtual bool blocked(const Eigen::Vector3d& point_m, const Eigen::Vector3d& normal,
                       const Eigen::Vector3d& sat_dir, int* queries) = 0;
};

struct Reflection {
  bool found = false;
  double excess_m = NAN;         // path delay to subtract from the pseudorange
  double path_m = NAN;           // antenna -> reflection point along the arrival ray
  double wall_distance_m = NAN;  // perpendicular antenna -> facade plane (D)
  double arrival_az_rad = NAN;   // azimuth of the arrival ray (elevation = satellite's)
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();  // on the facade, map frame
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();   // facade normal towards the antenna
  // Diagnostics: blocked rays examined, rejected because the reflection point cannot see the
  // satellite, rejected by the specular test, and map queries spent.
  int candidates = 0;
  int rejected_blocked = 0;
  int rejected_specular = 0;
  int rejected_by_check = 0;  // valid in the map, blocked by the ReflectedRayCheck
  int queries = 0;
  int ring_queries = 0;  // of which spent marching the azimuth rays
};

// Claims 10-11: rays from the antenna at the satellite's elevation over all azimuths
// (0-360 deg at alpha_res), the first blocking point p_j of each ray is a candidate reflector
// when p_j's own path to the satellite is clear and the local facade would actually mirror the
// satellite's signal into that ray; the candidate nearest the antenna wins.
//
// The rays advance in lockstep rounds of kRoundM, so the search stops as soon as the nearest
// valid reflector is known instead of marching every azimuth to D_thres. The facade normal at
// a candidate is the horizontal normal of a line fitted (PCA) through the refined hit points of
// the neighbouring rays spanning >= kNormalBaselineM on either side (vertical facades: the
// elevation of a specular reflection is preserved, as the seed assumes); with fewer than two
// neighbours on the same surface (a pole, a tree trunk) the normal faces the antenna.
// Hit points are refined by bisection of the N_k > N_thres test between the last clear and
// the first blocked search point; that crossing lies about search_radius_m in front of a dense
// surface, which the wall distance adds back (bias r - sqrt(r^2 - (N_thres+1) / (pi sigma))
// for a surface density sigma: millimetres for a dense facade).
//
// A candidate within specular_tolerance_deg is then replaced by the exact mirror ray off the
// fitted facade, which must itself meet that facade unoccluded; the excess delay, reflection
// point and arrival azimuth are the mirror ray's, so the tolerance does not bias them towards
// the nearer side.
//
// Allocation-free after construction (scratch sized from alpha_res).
class ReflectorSearch {
 public:
  explicit ReflectorSearch(const RayMarcher* marcher);
  ReflectorSearch(const ReflectorSearch&) = delete;
  ReflectorSearch& operator=(const ReflectorSearch&) = delete;

  // check (optional): candidates it finds blocked are skipped, the search goes on to the next.
  Reflection search(const Eigen::Vector3d& antenna_m, double sat_az_rad, double sat_el_rad,
                    ReflectedRayCheck* check = nullptr);

  static constexpr double kRoundM = 4.0;
  static constexpr double kNormalBaselineM = 1.0;
  static constexpr int kMaxNormalHalfWindow = 10;
  static constexpr int kRefineIterations = 7;
  static constexpr double kMinLeaveRate = 0.2;

 private:
  struct Ray {
    Eigen::Vector3d dir = Eigen::Vector3d::Zero();
    RayMarcher::State state;
    bool refined = false;
    double hit_m = INFINITY;  // refined crossing distance
    Eigen::Vector3d hit_point = Eigen::Vector3d::Zero();
  };
  void refine(int i);
  // Makes sure ray i has been marched up to limit_m; true if it is blocked (then refined).
  bool blocked_within(int i, double limit_m);
  bool facade_normal(int i, Eigen::Vector3d* normal);
  int wrap(int i) const { return ((i % n_az_) + n_az_) % n_az_; }

  const RayMarcher* marcher_;
  int n_az_ = 360;
  double alpha_rad_ = 0.0;
  Eigen::Vector3d antenna_m_ = Eigen::Vector3d::Zero();
  Reflection* out_ = nullptr;
  std::vector<Ray> rays_;
  std::vector<int> round_hits_;
};

}  // namespace canyon
