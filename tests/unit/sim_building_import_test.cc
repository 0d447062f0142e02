// Building import: PolyU KML models and the PLATEAU OBJ mesh, checked against SOURCES.md figures
// and hand-derived geodesy (meridian / prime-vertical radii, meridian arc series).
#include <gtest/gtest.h>
#include <unistd.h>

#include <GeographicLib/LocalCartesian.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <string>

#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"
#include "tools/sim/building_import.h"

namespace canyon::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr char kTstKml[] = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml";
constexpr char kWhampoaKml[] = "hk_tst_whampoa_3d_building_kml/Wampoa_elite.kml.gz";
constexpr char kPlateauObj[] = "plateau_tokyo_static_53394603_lod1/53394603_bldg_6677.obj.gz";

// WGS84 by hand: semi-major axis, first eccentricity squared.
constexpr double kA = 6378137.0;
constexpr double kF = 1.0 / 298.257223563;
constexpr double kE2 = kF * (2.0 - kF);

// UrbanNav 2019 TST: first ground-truth fix (groundTruth_TST.csv row 1) and the 1.9 m antenna.
Eigen::Vector3d tst_origin() { return {22.30115538 * kDeg, 114.17900033 * kDeg, 6.59589290 - 1.9}; }

double polygon_area(const std::vector<Eigen::Vector2d>& p) {
  double a2 = 0.0;
  for (std::size_t i = 0, j = p.size() - 1; i < p.size(); j = i++) {
    a2 += p[j].x() * p[i].y() - p[i].x() * p[j].y();
  }
  return 0.5 * a2;
}

double convex_hull_area(std::vector<Eigen::Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const auto& a, const auto& b) {
    return a.x() != b.x() ? a.x() < b.x() : a.y() < b.y();
  });
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
  };
  std::vector<Eigen::Vector2d> h(2 * p.size());
  std::size_t k = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(h[k - 2], h[k - 1], p[i]) <= 0) --k;
    h[k++] = p[i];
  }
  for (std::size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return polygon_area(h);
}

std::string write_temp(const std::string& name, const std::string& text) {
  const auto path = std::filesystem::temp_directory_path() /
                    ("canyon_building_import_" + std::to_string(::getpid()) + "_" + name);
  std::ofstream(path) << text;
  return path.string();
}

TEST(BuildingImport, TstKmlCountsHeightsAndClosing) {
  CANYON_REQUIRE_SHARED(kTstKml);
  auto rep = read_kml_buildings(testing::shared_data(kTstKml), tst_origin());
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  // SOURCES.md: 39 extruded footprints, 38/39 rings explicitly closed, roof heights 18-118 m.
  EXPECT_EQ(rep->placemarks, 39);
  EXPECT_EQ(rep->rings, 39);
  EXPECT_EQ(rep->rings_closed_here, 1);
  EXPECT_EQ(rep->below_ground, 0);
  EXPECT_EQ(rep->degenerate, 0);
  ASSERT_EQ(rep->buildings.size(), 39U);
  double lo = 1e9, hi = -1e9;
  const double ground = tst_origin().z();
  for (const ImportedBuilding& b : rep->buildings) {
    lo = std::min(lo, b.roof_h_m);
    hi = std::max(hi, b.roof_h_m);
    // Height above the scene's z = 0: the KML's ellipsoidal roof minus the origin's road.
    EXPECT_NEAR(b.building.height_m, b.roof_h_m - ground, 1e-9) << b.name;
    EXPECT_GT(polygon_area(b.building.footprint_m), 0.0) << b.name << " not counter-clockwise";
  }
  EXPECT_DOUBLE_EQ(lo, 18.0);
  EXPECT_DOUBLE_EQ(hi, 118.0);
}

TEST(BuildingImport, TstKmlVertexPositionByHandAndRoundTrip) {
  CANYON_REQUIRE_SHARED(kTstKml);
  const Eigen::Vector3d o = tst_origin();
  auto rep = read_kml_buildings(testing::shared_data(kTstKml), o);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  // b17 (a 58 m tier; b17a on the same corner is 74 m), first vertex of its ring in the file:
  // 114.1772621294604,22.29842880200087,58.
  const auto it = std::find_if(rep->buildings.begin(), rep->buildings.end(),
                               [](const ImportedBuilding& b) { return b.name == "b17"; });
  ASSERT_NE(it, rep->buildings.end());
  EXPECT_DOUBLE_EQ(it->roof_h_m, 58.0);
  const double lat = 22.29842880200087, lon = 114.1772621294604;
  // By hand: east = dlon N cos(lat), north = dlat M, with the radii at the mid latitude
  // (second-order terms are below 1 mm over these ~400 m).
  const double phi = 0.5 * (lat * kDeg + o.x());
  const double w = std::sqrt(1.0 - kE2 * std::sin(phi) * std::sin(phi));
  const double n_radius = kA / w, m_radius = kA * (1.0 - kE2) / (w * w * w);
  const double east = (lon * kDeg - o.y()) * (n_radius + o.z()) * std::cos(phi);
  const double north = (lat * kDeg - o.x()) * (m_radius + o.z());
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector2d found = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& v : it->building.footprint_m) {
    const double d = std::hypot(v.x() - east, v.y() - north);
    if (d < best) {
      best = d;
      found = v;
    }
  }
  EXPECT_LT(best, 0.05) << "hand east/north " << east << " " << north;
  // Back to geodetic through the inverse of the scene frame: the file's digits again.
  const GeographicLib::LocalCartesian lc(o.x() / kDeg, o.y() / kDeg, o.z());
  double lat2 = 0, lon2 = 0, h2 = 0;
  lc.Reverse(found.x(), found.y(), 0.0, lat2, lon2, h2);
  EXPECT_NEAR(lat2, lat, 1e-9);
  EXPECT_NEAR(lon2, lon, 1e-9);
}

TEST(BuildingImport, WhampoaGzipKml) {
  CANYON_REQUIRE_SHARED(kWhampoaKml);
  // The wall foot at h = 0, as PolyU's own reader (SOURCES.md): every roof is above it.
  const Eigen::Vector3d origin(22.3055 * kDeg, 114.1878 * kDeg, 0.0);
  auto rep = read_kml_buildings(testing::shared_data(kWhampoaKml), origin);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  // SOURCES.md: 624 buildings, 621/624 rings closed, roof heights 5-234 m.
  EXPECT_EQ(rep->placemarks, 624);
  EXPECT_EQ(rep->rings, 624);
  EXPECT_EQ(rep->rings_closed_here, 3);
  EXPECT_EQ(rep->buildings.size() + static_cast<std::size_t>(rep->degenerate), 624U);
  EXPECT_LE(rep->degenerate, 3);
  double lo = 1e9, hi = -1e9;
  for (const ImportedBuilding& b : rep->buildings) {
    lo = std::min(lo, b.roof_h_m);
    hi = std::max(hi, b.roof_h_m);
  }
  EXPECT_NEAR(lo, 5.0, 0.5);
  EXPECT_NEAR(hi, 234.0, 0.5);
}

TEST(BuildingImport, KmlErrorsNameFileLineAndReason) {
  const std::string bad = write_temp("bad.kml",
                                     "<?xml version=\"1.0\"?>\n<kml><Document>\n<Placemark>\n"
                                     "<name>x</name><LineString><altitudeMode>absolute"
                                     "</altitudeMode>\n<coordinates>\n114.1,22.3,10 "
                                     "114.2;22.3,10\n</coordinates></LineString></Placemark>\n"
                                     "</Document></kml>\n");
  auto r = import_kml(bad, tst_origin());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find(bad + ":6:"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("114.2;22.3,10"), std::string::npos) << r.error().message;

  const std::string clamp = write_temp(
      "clamp.kml",
      "<kml:kml xmlns:kml=\"http://www.opengis.net/kml/2.2\"><kml:Placemark><kml:name>c</kml:name>"
      "<kml:Polygon><kml:outerBoundaryIs><kml:LinearRing><kml:coordinates>114.1,22.3 114.11,22.3 "
      "114.11,22.31</kml:coordinates></kml:LinearRing></kml:outerBoundaryIs></kml:Polygon>"
      "</kml:Placemark></kml:kml>");
  r = import_kml(clamp, tst_origin());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("clampToGround"), std::string::npos) << r.error().message;

  // Namespaced Polygon with a courtyard, relativeToGround, open ring: one prism, 20 m high.
  const std::string poly = write_temp(
      "poly.kml",
      "<kml:kml xmlns:kml=\"x\">\n<kml:Placemark><kml:Polygon>\n"
      "<kml:altitudeMode>relativeToGround</kml:altitudeMode><kml:outerBoundaryIs><kml:LinearRing>"
      "<kml:coordinates>\n 114.1790,22.3011,20\n 114.1792,22.3011,20\n 114.1792,22.3013,20\n"
      " 114.1790,22.3013,20 </kml:coordinates></kml:LinearRing></kml:outerBoundaryIs>"
      "<kml:innerBoundaryIs><kml:LinearRing><kml:coordinates>114.17905,22.30115,20 "
      "114.17915,22.30115,20 114.17915,22.30125,20</kml:coordinates></kml:LinearRing>"
      "</kml:innerBoundaryIs></kml:Polygon></kml:Placemark></kml:kml>\n");
  auto rep = read_kml_buildings(poly, tst_origin());
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  ASSERT_EQ(rep->buildings.size(), 1U);
  EXPECT_EQ(rep->rings_closed_here, 1);
  EXPECT_DOUBLE_EQ(rep->buildings[0].building.height_m, 20.0);
  EXPECT_EQ(rep->buildings[0].building.footprint_m.size(), 4U);
  // 0.0002 deg x 0.0002 deg at 22.3 N: ~20.6 m east x ~22.1 m north.
  EXPECT_NEAR(polygon_area(rep->buildings[0].building.footprint_m), 20.60 * 22.12, 5.0);
  for (const std::string& p : {bad, clamp, poly}) std::filesystem::remove(p);
}

// Meridian arc length from the equator (Helmert series to e^6: < 1 mm).
double meridian_arc(double phi, double a, double f) {
  const double e2 = f * (2 - f), e4 = e2 * e2, e6 = e4 * e2;
  return a * ((1 - e2 / 4 - 3 * e4 / 64 - 5 * e6 / 256) * phi -
              (3 * e2 / 8 + 3 * e4 / 32 + 45 * e6 / 1024) * std::sin(2 * phi) +
              (15 * e4 / 256 + 45 * e6 / 1024) * std::sin(4 * phi) -
              (35 * e6 / 3072) * std::sin(6 * phi));
}

TEST(BuildingImport, ProjectionsAgainstHandValues) {
  // Zone IX origin (36 N, 139 50 E) maps to (0, 0); along the central meridian the northing is
  // k0 times the meridian arc from the origin latitude.
  auto ix = projected_crs(6677);
  ASSERT_TRUE(ix.ok());
  EXPECT_DOUBLE_EQ(ix->lon0_deg, 139.0 + 50.0 / 60.0);
  Eigen::Vector2d g = geodetic_to_grid(*ix, 36.0, 139.0 + 50.0 / 60.0);
  EXPECT_NEAR(g.x(), 0.0, 1e-6);
  EXPECT_NEAR(g.y(), 0.0, 1e-6);
  const double grs80_f = 1.0 / 298.257222101;
  g = geodetic_to_grid(*ix, 35.67, 139.0 + 50.0 / 60.0);
  EXPECT_NEAR(
      g.y(),
      0.9999 * (meridian_arc(35.67 * kDeg, kA, grs80_f) - meridian_arc(36.0 * kDeg, kA, grs80_f)),
      1e-3);
  // Zone I (EPSG 6669) and XIX (6687): the first and last published origins.
  EXPECT_DOUBLE_EQ(projected_crs(6669)->lat0_deg, 33.0);
  EXPECT_DOUBLE_EQ(projected_crs(6669)->lon0_deg, 129.5);
  EXPECT_DOUBLE_EQ(projected_crs(6687)->lat0_deg, 26.0);
  EXPECT_DOUBLE_EQ(projected_crs(6687)->lon0_deg, 154.0);
  // UTM 50N (Hong Kong): 500 km false easting on the 117 E meridian.
  auto utm = projected_crs(32650);
  ASSERT_TRUE(utm.ok());
  g = geodetic_to_grid(*utm, 22.3, 117.0);
  EXPECT_NEAR(g.x(), 500000.0, 1e-6);
  EXPECT_NEAR(g.y(), 0.9996 * meridian_arc(22.3 * kDeg, kA, kF), 1e-3);
  auto utm_s = projected_crs(32750);
  ASSERT_TRUE(utm_s.ok());
  g = geodetic_to_grid(*utm_s, -22.3, 117.0);
  EXPECT_NEAR(g.y(), 10000000.0 - 0.9996 * meridian_arc(22.3 * kDeg, kA, kF), 1e-3);
  // Off the meridian: grid -> geodetic -> grid closes.
  const Eigen::Vector2d ll = grid_to_geodetic_deg(*utm, 812345.0, 2468000.0);
  g = geodetic_to_grid(*utm, ll.x(), ll.y());
  EXPECT_NEAR(g.x(), 812345.0, 1e-6);
  EXPECT_NEAR(g.y(), 2468000.0, 1e-6);
  EXPECT_FALSE(projected_crs(4326).ok());
  EXPECT_FALSE(projected_crs(6688).ok());
}

TEST(BuildingImport, PlateauObjPrismsHeightsAndFootprints) {
  CANYON_REQUIRE_SHARED(kPlateauObj);
  // The ge_fisheye_static_tokyo point, its ground taken at T.P. 0 (+ N).
  const Eigen::Vector3d origin(35.667387 * kDeg, 139.791677 * kDeg, kTokyoPlateauGeoidOffsetM);
  auto rep = read_obj_buildings(testing::shared_data(kPlateauObj), 6677, origin,
                                kTokyoPlateauGeoidOffsetM);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  // SOURCES.md: about 2,800 LOD1 prisms, heights up to 66 m.
  EXPECT_GT(rep->buildings.size(), 2500U);
  EXPECT_LT(rep->buildings.size(), 3100U);
  double max_own = 0.0;
  for (const ImportedBuilding& b : rep->buildings) max_own = std::max(max_own, b.own_height_m);
  EXPECT_NEAR(max_own, 66.0, 1.5);
  std::printf(
      "PLATEAU: %d faces, %d components, %zu prisms (%d degenerate, %d below ground), "
      "max height %.2f m\n",
      rep->faces, rep->components, rep->buildings.size(), rep->degenerate, rep->below_ground,
      max_own);

  // The file's first prism (lines 9-46): a 19-vertex footprint, base 0.769, top 15.573 T.P.
  const ImportedBuilding& first = rep->buildings.front();
  EXPECT_NEAR(first.base_h_m, 0.769 + kTokyoPlateauGeoidOffsetM, 1e-9);
  EXPECT_NEAR(first.roof_h_m, 15.573 + kTokyoPlateauGeoidOffsetM, 1e-9);
  EXPECT_NEAR(first.own_height_m, 15.573 - 0.769, 1e-9);
  EXPECT_NEAR(first.building.height_m, 15.573, 1e-9);
  EXPECT_EQ(first.building.footprint_m.size(), 19U);
  // Not the convex hull: the outline of an irregular block encloses clearly less.
  const double area = polygon_area(first.building.footprint_m);
  const double hull = convex_hull_area(first.building.footprint_m);
  EXPECT_GT(area, 0.0);
  EXPECT_LT(area, 0.95 * hull) << "area " << area << " hull " << hull;

  // A mesh vertex reprojected lands in the mesh's documented bbox (SOURCES.md: lat
  // 35.6663-35.6751, lon 139.7885-139.8005); and by hand, northing / (k0 M) and easting /
  // (k0 N cos lat) from the zone origin give the same point within ~1e-5 deg.
  auto crs = projected_crs(6677);
  const Eigen::Vector2d ll = grid_to_geodetic_deg(*crs, -3040.300000, -36297.472000);
  EXPECT_GT(ll.x(), 35.6663);
  EXPECT_LT(ll.x(), 35.6751);
  EXPECT_GT(ll.y(), 139.7885);
  EXPECT_LT(ll.y(), 139.8005);
  const double grs80_f = 1.0 / 298.257222101;
  // Latitude by inverting the meridian arc (bisection on the hand series).
  const double target = meridian_arc(36.0 * kDeg, kA, grs80_f) + (-36297.472) / 0.9999;
  double lo = 35.0 * kDeg, hi = 36.0 * kDeg;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (meridian_arc(mid, kA, grs80_f) < target ? lo : hi) = mid;
  }
  const double lat_hand = 0.5 * (lo + hi) / kDeg;
  const double w = std::sqrt(1.0 - kE2 * std::sin(lat_hand * kDeg) * std::sin(lat_hand * kDeg));
  const double lon_hand =
      139.0 + 50.0 / 60.0 - 3040.3 / (0.9999 * kA / w * std::cos(lat_hand * kDeg)) / kDeg;
  EXPECT_NEAR(ll.x(), lat_hand, 2e-5);
  EXPECT_NEAR(ll.y(), lon_hand, 2e-5);
}

TEST(BuildingImport, ObjTouchingBlocksSteppedRoofAndErrors) {
  // Two unit-square prisms sharing the wall x = 1 (welded vertices): heights 10 and 20 over a
  // base at 2. Coordinates: UTM 50N around 812 km E, 2468 km N.
  std::string obj = "# two touching blocks\n";
  const double e0 = 812000.0, n0 = 2468000.0;
  auto v = [&](double x, double y, double z) {
    char b[96];
    std::snprintf(b, sizeof(b), "v %.3f %.3f %.3f\n", e0 + x, n0 + y, z);
    obj += b;
  };
  // Block A: x 0..10, y 0..10; block B: x 10..20 (corners 1-8, 9-16).
  for (double z : {2.0, 12.0}) {
    v(0, 0, z), v(10, 0, z), v(10, 10, z), v(0, 10, z);
  }
  for (double z : {2.0, 22.0}) {
    v(10, 0, z), v(20, 0, z), v(20, 10, z), v(10, 10, z);
  }
  // Roofs (counter-clockwise from above), bottoms (clockwise), and walls as quads.
  obj += "f 5 6 7\nf 5 7 8\nf 1 3 2\nf 1 4 3\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";
  obj +=
      "f 13/1 14/1 15/1 16/1\nf 9 11 10\nf -8 -5 -6\nf 9 10 14 13\nf 10 11 15 14\n"
      "f 11 12 16 15\nf 12 9 13 16\n";
  const std::string path = write_temp("blocks.obj", obj);
  const Eigen::Vector2d ll = grid_to_geodetic_deg(*projected_crs(32650), e0, n0);
  const Eigen::Vector3d origin(ll.x() * kDeg, ll.y() * kDeg, 2.0);
  auto rep = read_obj_buildings(path, 32650, origin, 0.0);
  ASSERT_TRUE(rep.ok()) << rep.error().message;
  EXPECT_EQ(rep->components, 1);  // the shared wall joins them
  ASSERT_EQ(rep->buildings.size(), 2U);
  std::vector<double> heights{rep->buildings[0].building.height_m,
                              rep->buildings[1].building.height_m};
  std::sort(heights.begin(), heights.end());
  EXPECT_NEAR(heights[0], 10.0, 1e-9);
  EXPECT_NEAR(heights[1], 20.0, 1e-9);
  for (const ImportedBuilding& b : rep->buildings) {
    EXPECT_EQ(b.building.footprint_m.size(), 4U);
    // Grid scale there: 0.9996 (1 + x^2 / 2R^2), x = 312 km: 1.0008, so 99.84 m^2 on the ground.
    EXPECT_NEAR(polygon_area(b.building.footprint_m), 99.84, 0.05);
  }
  auto bad =
      read_obj_buildings(write_temp("bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\n"), 32650, origin, 0.0);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find(":3: face vertex 3 not defined"), std::string::npos)
      << bad.error().message;
  auto no_epsg = read_obj_buildings(path, 4326, origin, 0.0);
  ASSERT_FALSE(no_epsg.ok());
  EXPECT_NE(no_epsg.error().message.find("EPSG:4326"), std::string::npos);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace canyon::sim
