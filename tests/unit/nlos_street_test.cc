// NLOS detection, elevation mask, reflector search, remodeling weights and the sky plot on an
// analytic street (facade point grids counted exactly, no LiDAR code involved).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <regex>
#include <string>
#include <vector>

#include "core/nlos/camera_nlos.h"
#include "core/nlos/detect.h"
#include "core/nlos/nlos_options.h"
#include "core/nlos/reflect.h"
#include "core/nlos/weights.h"
#include "core/vision/fisheye_camera.h"
#include "tools/lib/skyplot.h"

namespace canyon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// A rectangular grid of points origin + i s a + j s b (i < na, j < nb), a and b orthonormal.
// count_within is exact: it visits the grid columns that cross the sphere's disc in the plane.
struct PointGrid {
  Eigen::Vector3d origin, a, b;
  double spacing_m;
  int na, nb;

  int count_within(const Eigen::Vector3d& p, double r, int stop_after) const {
    const Eigen::Vector3d w = p - origin;
    const double h = w.dot(a.cross(b));
    if (std::abs(h) > r) return 0;
    const double rho2 = r * r - h * h;
    const double rho = std::sqrt(rho2);
    const double u = w.dot(a), v = w.dot(b);
    const int i0 = std::max(0, static_cast<int>(std::ceil((u - rho) / spacing_m)));
    const int i1 = std::min(na - 1, static_cast<int>(std::floor((u + rho) / spacing_m)));
    int n = 0;
    for (int i = i0; i <= i1; ++i) {
      const double du = i * spacing_m - u;
      const double rem = rho2 - du * du;
      if (rem < 0.0) continue;
      const double half = std::sqrt(rem);
      const int j0 = std::max(0, static_cast<int>(std::ceil((v - half) / spacing_m)));
      const int j1 = std::min(nb - 1, static_cast<int>(std::floor((v + half) / spacing_m)));
      if (j1 >= j0) n += j1 - j0 + 1;
      if (n >= stop_after) return n;
    }
    return n;
  }
  std::size_t size() const { return static_cast<std::size_t>(na) * nb; }
};

class GridMap final : public OccupancyQuery {
 public:
  void add(const PointGrid& g) { grids_.push_back(g); }
  // A vertical facade in the plane x = x_m, from y0 to y1, from z0 up to z_top.
  void facade_x(double x_m, double y0, double y1, double z0, double z_top, double s) {
    add({Eigen::Vector3d(x_m, y0, z0), Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ(), s,
         static_cast<int>((y1 - y0) / s) + 1, static_cast<int>((z_top - z0) / s) + 1});
  }
  // An axis-aligned box's four sides and top.
  void box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double s) {
    const Eigen::Vector3d d = hi - lo;
    auto n = [&](double len) { return static_cast<int>(len / s) + 1; };
    const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(),
                          Z = Eigen::Vector3d::UnitZ();
    add({lo, Y, Z, s, n(d.y()), n(d.z())});
    add({Eigen::Vector3d(hi.x(), lo.y(), lo.z()), Y, Z, s, n(d.y()), n(d.z())});
    add({lo, X, Z, s, n(d.x()), n(d.z())});
    add({Eigen::Vector3d(lo.x(), hi.y(), lo.z()), X, Z, s, n(d.x()), n(d.z())});
    add({Eigen::Vector3d(lo.x(), lo.y(), hi.z()), X, Y, s, n(d.x()), n(d.y())});
  }
  int count_within(const Eigen::Vector3d& p, double r, int stop_after) const override {
    int n = 0;
    for (const PointGrid& g : grids_) {
      n += g.count_within(p, r, stop_after - n);
      if (n >= stop_after) return n;
    }
    return n;
  }
  std::size_t size() const override {
    std::size_t n = 0;
    for (const PointGrid& g : grids_) n += g.size();
    return n;
  }

 private:
  std::vector<PointGrid> grids_;
};

// The street: runs north-south, antenna (= LiDAR centre, map origin) on its centre line 1.8 m
// above the road; east facade at x = +d_east, west facade at x = -d_west, 300 m long.
struct Street {
  double d_east = 10.0, d_west = 10.0;
  double h_east = 30.0, h_west = 30.0;  // building heights above the road
  double ground_z = -1.8;
  double spacing = 0.1;
  GridMap map;
  void build() {
    map.facade_x(d_east, -150.0, 150.0, ground_z, ground_z + h_east, spacing);
    if (h_west > 0.0) map.facade_x(-d_west, -150.0, 150.0, ground_z, ground_z + h_west, spacing);
  }
  double top_east() const { return ground_z + h_east; }
  double top_west() const { return ground_z + h_west; }
};

NlosOptions fine_options() {
  NlosOptions o;
  o.step_m = 0.5;
  o.search_radius_m = 0.5;
  return o;
}

TEST(NlosOptions, DefaultsValidAndTableMatches) {
  NlosOptions o;
  std::string err;
  EXPECT_TRUE(o.is_valid(&err)) << err;
  EXPECT_EQ(nlos_params().size(), 12u);
  o.max_reflection_loss_db = 41.0;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_EQ(err, "max_reflection_loss_db: 41 outside [0, 40] dB");
  o = NlosOptions{};
  const auto* spec = find_param(nlos_params(), "neighbour_threshold");
  ASSERT_NE(spec, nullptr);
  EXPECT_TRUE(spec->integer);
  EXPECT_EQ(o.*(spec->member), 3.0);
  o.search_radius_m = 20.0;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_EQ(err, "search_radius_m: 20 outside [0.05, 10] m");
  o = NlosOptions{};
  o.neighbour_threshold = 2.5;
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_EQ(err, "neighbour_threshold: 2.5 is not a whole number");
  o = NlosOptions{};
  o.step_m = 3.0;  // > 2 x radius: a facade could fall between two search points
  EXPECT_FALSE(o.is_valid(&err));
  EXPECT_NE(err.find("step_m"), std::string::npos);
  WeightingOptions w;
  EXPECT_TRUE(check_params(w, cn0_weighting_params(), &err)) << err;
  ASSERT_NE(find_param(cn0_weighting_params(), "cn0_threshold_dbhz"), nullptr);
  EXPECT_EQ(w.*(find_param(cn0_weighting_params(), "cn0_threshold_dbhz")->member), 50.0);
}

TEST(NlosDetect, BehindFacadeNlosAlongStreetAndHighLos) {
  Street st;
  st.build();
  for (const NlosOptions& o : {NlosOptions{}, fine_options()}) {
    RayMarcher m(&st.map, o);
    const Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    // East, 40 deg: the facade 10 m away reaches 28.2 m, i.e. 70.5 deg.
    RayResult east = m.march(origin, enu_direction(90 * kDeg, 40 * kDeg));
    EXPECT_TRUE(east.blocked);
    // The ray meets x = 10 at 10 / cos(40 deg) = 13.05 m; blocked once within r of the plane
    // (dense grid), i.e. at the first search point past (10 - r) / cos(40 deg).
    const double first = (10.0 - o.search_radius_m) / std::cos(40 * kDeg);
    EXPECT_GE(east.distance_m, first - 1e-9);
    EXPECT_LE(east.distance_m, first + o.step_m + 1e-9);
    EXPECT_TRUE(m.march(origin, enu_direction(250 * kDeg, 30 * kDeg)).blocked);
    EXPECT_FALSE(m.march(origin, enu_direction(0.0, 20 * kDeg)).blocked);  // along the street
    EXPECT_FALSE(m.march(origin, enu_direction(180 * kDeg, 5 * kDeg)).blocked);
    EXPECT_FALSE(m.march(origin, enu_direction(90 * kDeg, 85 * kDeg)).blocked);  // high
    EXPECT_FALSE(m.march(origin, enu_direction(300 * kDeg, 80 * kDeg)).blocked);
  }
}

TEST(NlosDetect, SkippingMarchEqualsPlainMarch) {
  Street st;
  st.build();
  st.map.box(Eigen::Vector3d(2.0, -14.0, -1.5), Eigen::Vector3d(4.5, -3.0, 2.6), 0.1);  // a bus
  RayMarcher m(&st.map, NlosOptions{});
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> az(0.0, 2 * std::numbers::pi), el(0.0, 1.5);
  int blocked = 0;
  long long q_skip = 0, q_plain = 0;
  for (int i = 0; i < 400; ++i) {
    const Eigen::Vector3d d = enu_direction(az(rng), el(rng));
    const RayResult a = m.march(Eigen::Vector3d::Zero(), d);
    const RayResult b = m.march_plain(Eigen::Vector3d::Zero(), d);
    ASSERT_EQ(a.blocked, b.blocked) << i;
    if (a.blocked) {
      ASSERT_EQ(a.distance_m, b.distance_m) << i;
      ++blocked;
    }
    q_skip += a.queries;
    q_plain += b.queries;
  }
  EXPECT_GT(blocked, 100);
  EXPECT_LT(blocked, 390);
  EXPECT_LT(q_skip, q_plain / 2);  // the point of skipping
}

TEST(NlosDetect, BusBlocksLowSatelliteNearby) {
  Street st;
  st.build();
  st.map.box(Eigen::Vector3d(2.0, -14.0, -1.5), Eigen::Vector3d(4.5, -3.0, 2.6), 0.1);
  const NlosOptions o = fine_options();
  RayMarcher m(&st.map, o);
  // Azimuth 160, elevation 15 deg: the ray reaches the bus side x = 2 after 2 / sin(160 deg) =
  // 5.85 m horizontally (y = -5.5, z = 1.57 m: on the side), 6.05 m along the ray.
  const double along = 2.0 / std::sin(160 * kDeg) / std::cos(15 * kDeg);
  const double incidence_cos = std::sin(160 * kDeg) * std::cos(15 * kDeg);  // ray . (-x)
  const RayResult r = m.march(Eigen::Vector3d::Zero(), enu_direction(160 * kDeg, 15 * kDeg));
  ASSERT_TRUE(r.blocked);
  const double first = along - o.search_radius_m / incidence_cos;
  EXPECT_GE(r.distance_m, first - o.step_m);
  EXPECT_LE(r.distance_m, first + o.step_m + 1e-9);
  // Above the bus roof (4.4 m at 4.5 m) but below the facade: still NLOS, blocked by the
  // facade at ~10 / sin(160) m, far beyond the bus.
  const RayResult f = m.march(Eigen::Vector3d::Zero(), enu_direction(160 * kDeg, 45 * kDeg));
  ASSERT_TRUE(f.blocked);
  EXPECT_GT(f.distance_m, 30.0);
}

// Where the classification of a ray at azimuth az must flip for a facade plane at
// perpendicular distance d (|sin| of the angle between the ray's azimuth and the facade line:
// s) whose points reach z_top. Lower bound: the ray meets the plane below the edge,
// el < atan(z_top s / d), so search points next to the crossing have a full disc of points
// (dense grid): blocked. Upper bound: a search point needs a map point within r, i.e. it must
// be within r of the plane — reached (d - r) / s horizontally from the antenna — and at most r
// above the edge: el <= atan((z_top + r) s / (d - r)).
struct FlipBounds {
  double lo_deg, hi_deg;
};
FlipBounds flip_bounds(double z_top, double d, double s, double r) {
  return {std::atan2(z_top * s, d) / kDeg, std::atan2((z_top + r) * s, d - r) / kDeg};
}

TEST(NlosDetect, ClassificationFlipsAtHandComputedMask) {
  Street st;
  st.build();
  for (const NlosOptions& o : {NlosOptions{}, fine_options()}) {
    RayMarcher m(&st.map, o);
    for (double az_deg : {90.0, 60.0, 120.0, 270.0, 235.0}) {
      const double s = std::abs(std::sin(az_deg * kDeg));
      const double d = az_deg < 180.0 ? st.d_east : st.d_west;
      const double top = az_deg < 180.0 ? st.top_east() : st.top_west();
      const FlipBounds b = flip_bounds(top, d, s, o.search_radius_m);
      constexpr double kStepDeg = 0.25;
      for (double el = 30.0; el <= 89.0; el += kStepDeg) {
        const bool blocked =
            m.march(Eigen::Vector3d::Zero(), enu_direction(az_deg * kDeg, el * kDeg)).blocked;
        if (el <= b.lo_deg - kStepDeg) {
          EXPECT_TRUE(blocked) << az_deg << " " << el;
        }
        if (el >= b.hi_deg + kStepDeg) {
          EXPECT_FALSE(blocked) << az_deg << " " << el;
        }
      }
      std::printf("az %5.1f: hand mask %.2f deg (+%.2f radius), r = %.2f m\n", az_deg, b.lo_deg,
                  b.hi_deg - b.lo_deg, o.search_radius_m);
    }
  }
}

TEST(NlosDetect, ElevationMaskMatchesAnalyticStreet) {
  Street st;
  st.d_east = 6.0;  // a narrow street: the seed's ~76 deg
  st.d_west = 12.0;
  st.h_west = 45.0;
  st.build();
  const NlosOptions o = fine_options();
  RayMarcher m(&st.map, o);
  std::array<double, kMaskBins> mask{};
  elevation_mask_deg(m, Eigen::Vector3d::Zero(), mask);
  int checked = 0;
  double max_mask = 0.0;
  for (int i = 0; i < kMaskBins; ++i) {
    const double az = (i + 0.5) * kDeg;
    const double s = std::sin(az);
    const bool east = s > 0.0;
    const double rho_h = (east ? st.d_east : st.d_west) / std::abs(s);
    const double top = east ? st.top_east() : st.top_west();
    const FlipBounds b =
        flip_bounds(top, east ? st.d_east : st.d_west, std::abs(s), o.search_radius_m);
    max_mask = std::max(max_mask, mask[static_cast<std::size_t>(i)]);
    // Where the roof edge is within D_thres the edge decides; along the street the facade is
    // only hit within D_thres at low elevation (cos(el) >= rho_h / D_thres).
    const double edge_dist = std::hypot(top, rho_h);
    if (edge_dist < o.max_distance_m - 2.0) {
      EXPECT_GE(mask[static_cast<std::size_t>(i)], b.lo_deg - kMaskResolutionDeg) << i;
      EXPECT_LE(mask[static_cast<std::size_t>(i)], b.hi_deg + kMaskResolutionDeg) << i;
      ++checked;
    } else if (rho_h > o.max_distance_m + o.search_radius_m) {
      EXPECT_EQ(mask[static_cast<std::size_t>(i)], 0.0) << i;
    } else {
      // Transition: the last search point (k dd <= D_thres) may touch the facade just past
      // the edge; bounded by the edge seen from the last point's distance.
      EXPECT_LE(mask[static_cast<std::size_t>(i)], b.hi_deg + 1.5) << i;
    }
  }
  EXPECT_GT(checked, 300);
  // Facing the 6 m facade: atan(28.2 / 6) = 77.99 deg.
  EXPECT_NEAR(max_mask, std::atan2(st.top_east(), 6.0) / kDeg, 3.0);
  std::printf("max mask %.2f deg (analytic %.2f)\n", max_mask,
              std::atan2(st.top_east(), 6.0) / kDeg);
}

// Exact excess of the specular reflection off the plane x = x_w (normal +-x) for a satellite
// at a finite distance: image of the antenna, specular point where the image ray crosses the
// plane, path sat -> P -> antenna minus the direct path.
double exact_excess_x_plane(const Eigen::Vector3d& antenna, double x_w, const Eigen::Vector3d& sat,
                            Eigen::Vector3d* specular) {
  Eigen::Vector3d image = antenna;
  image.x() = 2.0 * x_w - antenna.x();
  const double t = (x_w - image.x()) / (sat.x() - image.x());
  *specular = image + t * (sat - image);
  return (sat - *specular).norm() + (*specular - antenna).norm() - (sat - antenna).norm();
}

TEST(NlosReflect, ExcessFormulaMatchesHandGeometry) {
  // Wall facing east (normal +x) 10 m west of the antenna; satellite at az 60, el 45 deg.
  const Eigen::Vector3d n = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d s = enu_direction(60 * kDeg, 45 * kDeg);
  EXPECT_NEAR(reflection_excess_m(10.0, n, s), 2 * 10 * std::cos(45 * kDeg) * std::cos(30 * kDeg),
              1e-12);
  // Facing the wall: 2 D cos(el) = D sec(el) (1 + cos 2el).
  const Eigen::Vector3d s2 = enu_direction(90 * kDeg, 30 * kDeg);
  EXPECT_NEAR(reflection_excess_m(7.0, n, s2),
              7.0 / std::cos(30 * kDeg) * (1.0 + std::cos(60 * kDeg)), 1e-12);
  // Far-field vs exact at GNSS distance: sub-millimetre.
  Eigen::Vector3d p;
  const double exact = exact_excess_x_plane(Eigen::Vector3d::Zero(), -10.0, 2.02e7 * s, &p);
  EXPECT_NEAR(reflection_excess_m(10.0, n, s), exact, 1e-3);
  // Behind the wall: no specular path.
  EXPECT_TRUE(std::isnan(reflection_excess_m(10.0, n, enu_direction(270 * kDeg, 30 * kDeg))));
}

TEST(NlosReflect, FindsOppositeFacadeAndItsExcessDelay) {
  Street st;
  st.build();
  for (const NlosOptions& o : {NlosOptions{}, fine_options()}) {
    RayMarcher m(&st.map, o);
    ReflectorSearch search(&m);
    for (double az_deg : {60.0, 90.0, 110.0}) {
      const double el_deg = 45.0;
      const Eigen::Vector3d s = enu_direction(az_deg * kDeg, el_deg * kDeg);
      ASSERT_TRUE(m.march(Eigen::Vector3d::Zero(), s).blocked) << az_deg;
      const Reflection r = search.search(Eigen::Vector3d::Zero(), az_deg * kDeg, el_deg * kDeg);
      ASSERT_TRUE(r.found) << az_deg;
      // Hand: the west facade (normal +x, D = 10 m) mirrors az into 180 - az... (about the
      // normal azimuth 90: 180 - az + 180 = 360 - az), elevation kept.
      Eigen::Vector3d specular;
      const double exact =
          exact_excess_x_plane(Eigen::Vector3d::Zero(), -st.d_west, 2.02e7 * s, &specular);
      const double hand =
          2.0 * st.d_west * std::cos(el_deg * kDeg) * std::cos((az_deg - 90.0) * kDeg);
      EXPECT_NEAR(hand, exact, 1e-3);
      EXPECT_NEAR(r.excess_m, hand, 0.1) << az_deg;
      EXPECT_NEAR(r.wall_distance_m, st.d_west, 0.05) << az_deg;
      EXPECT_NEAR(r.normal.x(), 1.0, 0.01);
      // The arrival is the exact mirror ray of the fitted facade: az 360 - az_sat.
      const double daz = std::remainder(r.arrival_az_rad / kDeg - (360.0 - az_deg), 360.0);
      EXPECT_LE(std::abs(daz), 0.5) << az_deg;
      EXPECT_NEAR(r.point_m.x(), -st.d_west, 0.05);
      EXPECT_NEAR(r.point_m.y(), specular.y(), 0.2);
      EXPECT_NEAR(r.point_m.z(), specular.z(), 0.2);
      EXPECT_GT(r.rejected_blocked + r.rejected_specular, 0);
      std::printf(
          "az %.0f el %.0f: excess %.3f m (hand %.3f), D %.3f m, candidates %d "
          "(blocked %d, non-specular %d), %d queries\n",
          az_deg, el_deg, r.excess_m, hand, r.wall_distance_m, r.candidates, r.rejected_blocked,
          r.rejected_specular, r.queries);
    }
  }
}

TEST(NlosReflect, NearerLowWallIsTheReflector) {
  // A 6 m wall 4 m west in front of the 30 m facade 10 m west, a 12 m building east. Satellite
  // at az 90, el 38 deg: blocked by the east building (z = 10 tan 38 = 7.8 m < 10.2 m); the
  // low wall mirrors it at z = 4 tan 38 = 3.1 m (< 4.2 m) and the reflected path passes the
  // east roof at 18 tan 38 = 14.1 m. The west facade would mirror it into the same ray, but
  // the wall hides it.
  Street st;
  st.h_east = 12.0;
  st.build();
  st.map.facade_x(-4.0, -150.0, 150.0, st.ground_z, st.ground_z + 6.0, 0.1);
  RayMarcher m(&st.map, fine_options());
  ReflectorSearch search(&m);
  ASSERT_TRUE(m.march(Eigen::Vector3d::Zero(), enu_direction(90 * kDeg, 38 * kDeg)).blocked);
  const Reflection r = search.search(Eigen::Vector3d::Zero(), 90 * kDeg, 38 * kDeg);
  ASSERT_TRUE(r.found);
  EXPECT_NEAR(r.wall_distance_m, 4.0, 0.05);
  EXPECT_NEAR(r.excess_m, 2 * 4.0 * std::cos(38 * kDeg), 0.1);
  EXPECT_NEAR(r.point_m.z(), 4.0 * std::tan(38 * kDeg), 0.1);
}

TEST(NlosReflect, NoReflectorWhenNoFacadeCanReflect) {
  {
    // No west facade at all: nothing on the receiver's side can mirror an eastern satellite.
    Street st;
    st.h_west = 0.0;
    st.build();
    RayMarcher m(&st.map, NlosOptions{});
    ReflectorSearch search(&m);
    ASSERT_TRUE(m.march(Eigen::Vector3d::Zero(), enu_direction(70 * kDeg, 40 * kDeg)).blocked);
    const Reflection r = search.search(Eigen::Vector3d::Zero(), 70 * kDeg, 40 * kDeg);
    EXPECT_FALSE(r.found);
    EXPECT_TRUE(std::isnan(r.excess_m));
  }
  {
    // A low west facade (5 m): no ray at el 45 meets it (x = -10 is reached at z >= 10 m), and
    // every east-facade hit has the satellite behind it.
    Street st;
    st.h_west = 5.0;
    st.build();
    RayMarcher m(&st.map, fine_options());
    ReflectorSearch search(&m);
    const Reflection r = search.search(Eigen::Vector3d::Zero(), 70 * kDeg, 45 * kDeg);
    EXPECT_FALSE(r.found);
    EXPECT_GT(r.rejected_blocked, 0);
  }
  {
    // The west facade mirrors the signal, but the east facade (60 m) blocks the reflected
    // path: from the specular point (z = 9.7 m at el 40) the path over 23 m rises to 29 m.
    Street st;
    st.h_east = 60.0;
    st.build();
    RayMarcher m(&st.map, fine_options());
    ReflectorSearch search(&m);
    const Reflection r = search.search(Eigen::Vector3d::Zero(), 60 * kDeg, 40 * kDeg);
    EXPECT_FALSE(r.found);
    EXPECT_GT(r.rejected_blocked, 0);
  }
}

// The camera's veto of a map reflector (SkylineModel): the map holds the street's facades only up
// to 4 m (what the LiDAR sees), the sky mask is rendered from the true buildings. A satellite due
// east is blocked by the east building; the one-bounce path off the west facade leaves it at
// z = D tan(el) and must climb over the east building's roof 2 D further on: by hand, blocked at
// el 40 deg (8.4 + 16.8 = 25.2 m < 28.2 m), clear at el 60 deg (17.3 + 34.6 m), and clear at
// el 40 deg once the east building is 20 m tall (roof 18.2 m above the antenna).
TEST(NlosReflect, CameraSkylineVetoesTheReflectionTheOppositeRoofBlocks) {
  auto cam = vision::FisheyeCamera::create(vision::FisheyeOptions{});
  ASSERT_TRUE(cam);
  const double d_m = 10.0, ground_z = -1.8;
  GridMap map;  // what the LiDAR saw of both facades
  map.facade_x(d_m, -150.0, 150.0, ground_z, 4.0, 0.1);
  map.facade_x(-d_m, -150.0, 150.0, ground_z, 4.0, 0.1);
  const RayMarcher marcher(&map, NlosOptions{});
  GridMap tall_west;  // the west facade whole, the east one as the LiDAR saw it
  tall_west.facade_x(d_m, -150.0, 150.0, ground_z, 4.0, 0.1);
  tall_west.facade_x(-d_m, -150.0, 150.0, ground_z, ground_z + 30.0, 0.1);
  const Eigen::Matrix3d camera_to_body = Eigen::Matrix3d::Identity();
  const Eigen::Quaterniond body_to_enu = Eigen::Quaterniond::Identity();
  auto render = [&](double h_east_m) {
    const double top_east = ground_z + h_east_m, top_west = ground_z + 30.0;
    std::vector<std::uint8_t> px(static_cast<std::size_t>(cam->width()) * cam->height(), 255);
    for (int v = 0; v < cam->height(); ++v) {
      for (int u = 0; u < cam->width(); ++u) {
        Eigen::Vector3d ray;
        if (!cam->unproject(u, v, &ray)) continue;
        const Eigen::Vector3d d = body_to_enu * (camera_to_body * ray.normalized());
        if (std::abs(d.x()) < 1e-9) continue;
        const double t = d_m / std::abs(d.x());
        const double top = d.x() > 0.0 ? top_east : top_west;
        if (t * d.z() < top && std::abs(t * d.y()) < 150.0) {
          px[static_cast<std::size_t>(v) * cam->width() + u] = 0;
        }
      }
    }
    return px;
  };
  struct Case {
    double el_deg, h_east_m;
    bool blocked;
  };
  for (const Case c : {Case{40.0, 30.0, true}, Case{60.0, 30.0, false}, Case{40.0, 20.0, false}}) {
    const std::vector<std::uint8_t> px = render(c.h_east_m);
    SkyMaskInput in;
    in.mask = vision::SkyMaskView{px.data(), cam->width(), cam->height(),
                                  static_cast<std::size_t>(cam->width())};
    in.camera = &*cam;
    in.camera_to_body = camera_to_body;
    in.body_to_enu = body_to_enu;
    const double el = c.el_deg * kDeg;
    // The reflection point on the west facade and the hand check of the ray over the east roof.
    const Eigen::Vector3d p(-d_m, 0.0, d_m * std::tan(el));
    const bool hand = p.z() + 2.0 * d_m * std::tan(el) < ground_z + c.h_east_m;
    ASSERT_EQ(hand, c.blocked);
    SkylineModel skyline;
    skyline.begin_epoch(&in, &marcher, Eigen::Vector3d::Zero(), 100.0);
    int queries = 0;
    EXPECT_EQ(
        skyline.blocked(p, Eigen::Vector3d::UnitX(), enu_direction(90.0 * kDeg, el), &queries),
        c.blocked)
        << "el " << c.el_deg << " east building " << c.h_east_m << " m";
    EXPECT_GT(queries, 0);
    // The reflector search on a map that has the whole west facade finds it either way; with
    // the camera's check it is rejected where the east roof blocks the reflected ray.
    const RayMarcher tall(&tall_west, NlosOptions{});
    ReflectorSearch search(&tall);
    const Reflection plain = search.search(Eigen::Vector3d::Zero(), 90.0 * kDeg, el);
    ASSERT_TRUE(plain.found);
    EXPECT_NEAR(plain.point_m.z(), p.z(), 0.2);
    skyline.begin_epoch(&in, &tall, Eigen::Vector3d::Zero(), 100.0);
    const Reflection checked = search.search(Eigen::Vector3d::Zero(), 90.0 * kDeg, el, &skyline);
    EXPECT_EQ(checked.found, !c.blocked);
    EXPECT_EQ(checked.rejected_by_check > 0, c.blocked);
  }
  // No mask: no opinion.
  SkylineModel skyline;
  const SkyMaskInput none;
  skyline.begin_epoch(&none, &marcher, Eigen::Vector3d::Zero(), 100.0);
  EXPECT_FALSE(skyline.blocked(Eigen::Vector3d(-d_m, 0.0, 8.0), Eigen::Vector3d::UnitX(),
                               enu_direction(90.0 * kDeg, 40.0 * kDeg), nullptr));
}

TEST(NlosWeights, PerMode) {
  const double kw = 0.1;
  using C = NlosClass;
  using M = NlosMode;
  for (C c : {C::kUnknown, C::kLos, C::kNlos, C::kCnlos, C::kFnlos}) {
    EXPECT_EQ(nlos_weight_scale(M::kWls, c, kw), 1.0);
    EXPECT_TRUE(std::isnan(nlos_correction_m(M::kWls, c, 12.0)));
    EXPECT_TRUE(std::isnan(nlos_correction_m(M::kWlsNe, c, 12.0)));
    EXPECT_TRUE(std::isnan(nlos_correction_m(M::kRWls, c, 12.0)));
  }
  EXPECT_EQ(nlos_weight_scale(M::kWlsNe, C::kLos, kw), 1.0);
  EXPECT_EQ(nlos_weight_scale(M::kWlsNe, C::kUnknown, kw), 1.0);
  EXPECT_EQ(nlos_weight_scale(M::kWlsNe, C::kNlos, kw), 0.0);
  EXPECT_EQ(nlos_weight_scale(M::kWlsNe, C::kCnlos, kw), 0.0);
  EXPECT_EQ(nlos_weight_scale(M::kRWls, C::kLos, kw), 1.0);
  EXPECT_EQ(nlos_weight_scale(M::kRWls, C::kNlos, kw), kw);
  EXPECT_EQ(nlos_weight_scale(M::kRWls, C::kCnlos, kw), kw);
  EXPECT_EQ(nlos_weight_scale(M::kCrWls, C::kLos, kw), 1.0);
  EXPECT_EQ(nlos_weight_scale(M::kCrWls, C::kCnlos, kw), 1.0);
  EXPECT_EQ(nlos_weight_scale(M::kCrWls, C::kFnlos, kw), kw);
  EXPECT_EQ(nlos_weight_scale(M::kCrWls, C::kCnlos, kw, 0.4), 0.4);  // cnlos_weight_scale
  EXPECT_EQ(nlos_weight_scale(M::kRWls, C::kCnlos, kw, 0.4), kw);    // r-wls ignores it
  EXPECT_EQ(nlos_correction_m(M::kCrWls, C::kCnlos, 12.0), 12.0);
  EXPECT_TRUE(std::isnan(nlos_correction_m(M::kCrWls, C::kFnlos, 12.0)));
  EXPECT_TRUE(std::isnan(nlos_correction_m(M::kCrWls, C::kCnlos, NAN)));
  // Eq. 11 in full: scale / (sigma^2 f(el, C/N0)); FNLOS is K_w times the LOS weight.
  WeightingOptions w;
  const double los = nlos_weight_per_m2(w, M::kCrWls, C::kLos, kw, 30 * kDeg, 35.0);
  EXPECT_NEAR(los, 1.0 / pseudorange_variance_m2(w, 30 * kDeg, 35.0), 1e-15);
  EXPECT_NEAR(nlos_weight_per_m2(w, M::kCrWls, C::kFnlos, kw, 30 * kDeg, 35.0), kw * los, 1e-15);
  // The spans handed to the WLS stage.
  std::vector<double> scale(kMaxSatIndex, 1.0), corr(kMaxSatIndex, NAN);
  std::vector<NlosSatResult> sats(3);
  sats[0].sat = SatId{Constellation::kGps, 5};
  sats[0].cls = C::kLos;
  sats[1].sat = SatId{Constellation::kBeidou, 14};
  sats[1].cls = C::kCnlos;
  sats[1].delay_m = 9.5;
  sats[2].sat = SatId{Constellation::kGps, 12};
  sats[2].cls = C::kFnlos;
  fill_nlos_aiding(M::kCrWls, kw, sats, scale, corr);
  EXPECT_EQ(scale[static_cast<std::size_t>(sats[0].sat.index())], 1.0);
  EXPECT_EQ(scale[static_cast<std::size_t>(sats[1].sat.index())], 1.0);
  EXPECT_EQ(corr[static_cast<std::size_t>(sats[1].sat.index())], 9.5);
  EXPECT_EQ(scale[static_cast<std::size_t>(sats[2].sat.index())], kw);
  EXPECT_TRUE(std::isnan(corr[static_cast<std::size_t>(sats[2].sat.index())]));
  fill_nlos_aiding(M::kWlsNe, kw, sats, scale, corr);
  EXPECT_EQ(scale[static_cast<std::size_t>(sats[1].sat.index())], 0.0);
  EXPECT_TRUE(std::isnan(corr[static_cast<std::size_t>(sats[1].sat.index())]));
  EXPECT_EQ(nlos_mode_from_string("cr-wls"), M::kCrWls);
  EXPECT_EQ(nlos_mode_from_string("wls-ne"), M::kWlsNe);
  EXPECT_FALSE(nlos_mode_from_string("crwls").has_value());
  EXPECT_EQ(to_string(C::kFnlos), "FNLOS");
}

TEST(NlosSkyplot, SvgStructure) {
  std::vector<double> mask(360);
  for (int i = 0; i < 360; ++i)
    mask[static_cast<std::size_t>(i)] = 40.0 + 30.0 * std::abs(std::sin((i + 0.5) * kDeg));
  std::vector<SkyplotSat> sats = {{"G05", 90.0, 45.0, "FNLOS"},
                                  {"C14", 300.0, 45.0, "CNLOS"},
                                  {"G12", 0.0, 80.0, "LOS"},
                                  {"G30", 10.0, -3.0, "LOS"},  // below the horizon: not drawn
                                  {"E<1>", 180.0, 20.0, "LOS"}};
  const std::string svg = render_skyplot_svg(mask, sats);
  EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  auto count = [&](const std::string& needle) {
    std::size_t n = 0;
    for (std::size_t p = svg.find(needle); p != std::string::npos; p = svg.find(needle, p + 1)) ++n;
    return n;
  };
  // Legend circles carry the same classes: one each.
  EXPECT_EQ(count("class=\"sat los\" fill=\"#ffffff\""), 2u + 1u);
  EXPECT_EQ(count("class=\"sat cnlos\""), 1u + 1u);
  EXPECT_EQ(count("class=\"sat fnlos\""), 1u + 1u);
  EXPECT_NE(svg.find(">G05</text>"), std::string::npos);
  EXPECT_NE(svg.find(">C14</text>"), std::string::npos);
  EXPECT_EQ(svg.find(">G30</text>"), std::string::npos);
  EXPECT_NE(svg.find(">E&lt;1&gt;</text>"), std::string::npos);  // escaped
  // The mask path: the horizon circle (two arcs) then one vertex per azimuth bin.
  const std::size_t m0 = svg.find("<path class=\"mask\"");
  ASSERT_NE(m0, std::string::npos);
  const std::string path = svg.substr(m0, svg.find("/>", m0) - m0);
  EXPECT_EQ(std::count(path.begin(), path.end(), 'A'), 2);
  EXPECT_EQ(std::count(path.begin(), path.end(), 'L'), 359);
  EXPECT_NE(path.find("evenodd"), std::string::npos);
  // Geometry: G12 at el 80 sits 1/9 of the plot radius north of the centre (640 px canvas,
  // 48 px margins below a 24 px title band: centre (320, 344), radius 272).
  std::smatch mt;
  const std::regex g12(
      "<circle class=\"sat los\" fill=\"#ffffff\" stroke=\"#000\" cx=\"([0-9.]+)\" "
      "cy=\"([0-9.]+)\" r=\"7\"/>\\s*"
      "<text class=\"prn\" x=\"[0-9.]+\" y=\"[0-9.]+\">G12<");
  ASSERT_TRUE(std::regex_search(svg, mt, g12));
  EXPECT_NEAR(std::stod(mt[1].str()), 320.0, 0.01);
  EXPECT_NEAR(std::stod(mt[2].str()), 344.0 - 272.0 / 9.0, 0.01);
  // The first mask vertex: azimuth 0.5 deg at mask[0] = 40.26 deg elevation.
  const std::size_t mv = path.find("M", path.find("Z"));
  ASSERT_NE(mv, std::string::npos);
  double x = 0, y = 0;
  ASSERT_EQ(std::sscanf(path.c_str() + mv, "M %lf %lf", &x, &y), 2);
  const double rho = 272.0 * (90.0 - mask[0]) / 90.0;
  EXPECT_NEAR(x, 320.0 + rho * std::sin(0.5 * kDeg), 0.01);
  EXPECT_NEAR(y, 344.0 - rho * std::cos(0.5 * kDeg), 0.01);
}

}  // namespace
}  // namespace canyon
