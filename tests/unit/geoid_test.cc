// Geoid undulation: core/geo bilinear interpolation on synthetic grids (exact for bilinear
// functions, nodes exact, longitude wrap, outside = NaN), the GTX reader (drivers/io) and EGM96
// from Debian's proj-data against independent readings of the same file: Python's struct (stored
// node values, its own bilinear interpolation) and PROJ's vgridshift (interpolated values),
// tests/support/geoid_oracle.py.
#include "core/geo/geoid.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "drivers/io/geoid_gtx.h"
#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;
using geo::geoid_undulation_m;
using geo::GeoidGrid;

constexpr const char* kEgm96 = "/usr/share/proj/egm96_15.gtx";

// f = 1 + 2 lat + 3 lon + 0.5 lat lon: bilinear, so bilinear interpolation reproduces it
// everywhere inside the grid; at the integer nodes below it is exact in float.
double bilinear_f(double lat, double lon) { return 1.0 + 2.0 * lat + 3.0 * lon + 0.5 * lat * lon; }

struct SyntheticGrid {
  std::vector<float> values;
  GeoidGrid grid;
};

// Latitudes 10..14, longitudes 20..26, 1 degree apart: a regional grid, no wrap.
SyntheticGrid regional() {
  SyntheticGrid s;
  const int rows = 5, cols = 7;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      s.values.push_back(static_cast<float>(bilinear_f(10.0 + r, 20.0 + c)));
    }
  }
  s.grid = {10.0, 20.0, 1.0, 1.0, rows, cols, s.values};
  return s;
}

TEST(GeoidGrid, ReproducesABilinearFunctionInsideTheGrid) {
  const SyntheticGrid s = regional();
  ASSERT_TRUE(s.grid.valid());
  EXPECT_FALSE(s.grid.wraps_longitude());
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> lat(10.0, 14.0), lon(20.0, 26.0);
  for (int i = 0; i < 1000; ++i) {
    const double a = lat(rng), b = lon(rng);
    EXPECT_NEAR(geoid_undulation_m(s.grid, a, b), bilinear_f(a, b), 1e-9) << a << " " << b;
  }
  // The edges and corners belong to the grid.
  EXPECT_NEAR(geoid_undulation_m(s.grid, 14.0, 26.0), bilinear_f(14.0, 26.0), 1e-12);
  EXPECT_NEAR(geoid_undulation_m(s.grid, 10.0, 23.5), bilinear_f(10.0, 23.5), 1e-12);
}

TEST(GeoidGrid, NodesAreTheStoredValuesExactly) {
  const SyntheticGrid s = regional();
  for (int r = 0; r < s.grid.rows; ++r) {
    for (int c = 0; c < s.grid.cols; ++c) {
      EXPECT_EQ(geoid_undulation_m(s.grid, 10.0 + r, 20.0 + c),
                static_cast<double>(s.values[static_cast<std::size_t>(r * s.grid.cols + c)]));
    }
  }
}

TEST(GeoidGrid, OutsideIsNanAndBadGridsAreRefused) {
  const SyntheticGrid s = regional();
  EXPECT_TRUE(std::isnan(geoid_undulation_m(s.grid, 9.99, 22.0)));
  EXPECT_TRUE(std::isnan(geoid_undulation_m(s.grid, 14.01, 22.0)));
  EXPECT_TRUE(std::isnan(geoid_undulation_m(s.grid, 12.0, 19.99)));
  EXPECT_TRUE(std::isnan(geoid_undulation_m(s.grid, 12.0, 26.01)));
  EXPECT_TRUE(std::isnan(geoid_undulation_m(s.grid, NAN, 22.0)));
  EXPECT_TRUE(std::isnan(geoid_undulation_m(s.grid, 12.0, INFINITY)));
  // A regional grid is still found 360 degrees away.
  EXPECT_NEAR(geoid_undulation_m(s.grid, 12.5, 22.5 + 360.0), bilinear_f(12.5, 22.5), 1e-9);
  EXPECT_NEAR(geoid_undulation_m(s.grid, 12.5, 22.5 - 720.0), bilinear_f(12.5, 22.5), 1e-9);
  GeoidGrid bad = s.grid;
  bad.rows = 4;  // size no longer matches
  EXPECT_FALSE(bad.valid());
  EXPECT_TRUE(std::isnan(geoid_undulation_m(bad, 12.0, 22.0)));
  bad = s.grid;
  bad.dlat_deg = 0.0;
  EXPECT_FALSE(bad.valid());
  bad = s.grid;
  bad.lat0_deg = 87.0;  // 87 + 4 > 90
  EXPECT_FALSE(bad.valid());
}

// A global grid 90 degrees apart: rows at -90, 0, 90; columns at -180, -90, 0, 90 (and 180 is
// column 0 again).
TEST(GeoidGrid, GlobalGridWrapsInLongitude) {
  const std::vector<float> v = {
      0,  0,  0,  0,   // -90
      10, 20, 30, 40,  // 0
      5,  5,  5,  5,   // 90
  };
  const GeoidGrid g{-90.0, -180.0, 90.0, 90.0, 3, 4, v};
  ASSERT_TRUE(g.valid());
  ASSERT_TRUE(g.wraps_longitude());
  // Between lon 90 (40) and lon 180 = -180 (10) on the equator, by hand: 40 + (10 - 40) * t.
  EXPECT_NEAR(geoid_undulation_m(g, 0.0, 135.0), 25.0, 1e-12);
  EXPECT_NEAR(geoid_undulation_m(g, 0.0, 170.0), 40.0 - 30.0 * 80.0 / 90.0, 1e-12);
  EXPECT_NEAR(geoid_undulation_m(g, 0.0, -190.0), 40.0 - 30.0 * 80.0 / 90.0, 1e-12);
  EXPECT_NEAR(geoid_undulation_m(g, 0.0, 530.0), 40.0 - 30.0 * 80.0 / 90.0, 1e-12);
  EXPECT_EQ(geoid_undulation_m(g, 0.0, 180.0), 10.0);
  EXPECT_EQ(geoid_undulation_m(g, 0.0, -180.0), 10.0);
  // Half way to the north pole between lon 0 (30) and 90 (40): 0.5 * (35 + 5).
  EXPECT_NEAR(geoid_undulation_m(g, 45.0, 45.0), 20.0, 1e-12);
  EXPECT_EQ(geoid_undulation_m(g, 90.0, 33.0), 5.0);
  EXPECT_EQ(geoid_undulation_m(g, -90.0, -33.0), 0.0);
  EXPECT_TRUE(std::isnan(geoid_undulation_m(g, 90.5, 0.0)));
}

// ---- EGM96 from proj-data ----

struct OracleRow {
  double lat, lon, node;
  std::string proj;  // "none" without libproj
  double bilinear;   // the script's own interpolation
};

using testing::run_capture;

class Egm96 : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kEgm96)) {
      GTEST_SKIP() << kEgm96 << " not found (apt-get install proj-data)";
    }
    auto m = load_gtx_geoid(kEgm96);
    ASSERT_TRUE(m.ok()) << m.error().message;
    model_ = std::move(m).value();
  }

  // The oracle's answers for these points; header_out gets its header line.
  std::vector<OracleRow> oracle(const std::vector<std::pair<double, double>>& points,
                                std::string* header_out) {
    const fs::path in = fs::temp_directory_path() / ("canyon_geoid_" + std::to_string(getpid()));
    {
      std::ofstream f(in);
      f.precision(17);
      for (const auto& [lat, lon] : points) f << lat << " " << lon << "\n";
    }
    const std::string script =
        (fs::path(CANYON_TEST_DATA) / ".." / "support" / "geoid_oracle.py").string();
    int rc = -1;
    const std::string out = run_capture(
        "/usr/bin/python3 " + script + " " + kEgm96 + " < " + in.string() + " 2>&1", &rc);
    fs::remove(in);
    EXPECT_EQ(rc, 0) << out;
    std::istringstream lines(out);
    std::getline(lines, *header_out);
    std::vector<OracleRow> rows;
    for (OracleRow r; lines >> r.lat >> r.lon >> r.node >> r.proj >> r.bilinear;) {
      rows.push_back(r);
    }
    EXPECT_EQ(rows.size(), points.size()) << out;
    return rows;
  }

  GeoidModel model_;
};

TEST_F(Egm96, HeaderAndNodesAsPythonReadsThem) {
  std::vector<std::pair<double, double>> nodes;
  std::mt19937 rng(96);
  std::uniform_int_distribution<int> row(0, model_.rows - 1), col(0, model_.cols - 1);
  nodes.reserve(302);
  for (int i = 0; i < 300; ++i) {
    nodes.emplace_back(model_.lat0_deg + row(rng) * model_.dlat_deg,
                       model_.lon0_deg + col(rng) * model_.dlon_deg);
  }
  nodes.emplace_back(-90.0, -180.0);
  nodes.emplace_back(90.0, 179.75);
  std::string header;
  const std::vector<OracleRow> rows = oracle(nodes, &header);
  char expected[160];
  std::snprintf(expected, sizeof(expected), "header %.1f %.1f %.2f %.2f %d %d", model_.lat0_deg,
                model_.lon0_deg, model_.dlat_deg, model_.dlon_deg, model_.rows, model_.cols);
  EXPECT_EQ(header, expected);
  const geo::GeoidGrid g = model_.grid();
  ASSERT_TRUE(g.valid());
  EXPECT_TRUE(g.wraps_longitude());
  for (const OracleRow& r : rows) {
    // At a node the interpolation is the stored float, exactly.
    EXPECT_EQ(geoid_undulation_m(g, r.lat, r.lon), r.node) << r.lat << " " << r.lon;
  }
}

TEST_F(Egm96, InterpolationMatchesProjAndStaysInsideTheCell) {
  std::vector<std::pair<double, double>> points = {
      {22.30, 114.18},      // Hong Kong (the UrbanNav and canyon-1 drives)
      {22.3039, 114.1794},  // HKSC, the Hong Kong base station
      {35.1547, 136.9656},  // Nagoya
      {48.1173, 11.5167},   // Munich
      {31.5, 35.5},         // Dead Sea
      {-8.0, 147.0},        // New Guinea (EGM96 maximum region)
      {4.7, 78.8},          // Indian Ocean low
      {0.1, 179.9},         // across the date line (column 1439 to column 0)
      {-0.1, -179.95},     {89.9, 45.0}, {-89.99, -120.0},
  };
  std::mt19937 rng(15);
  std::uniform_real_distribution<double> lat(-90.0, 90.0), lon(-180.0, 180.0);
  for (int i = 0; i < 500; ++i) points.emplace_back(lat(rng), lon(rng));
  std::string header;
  const std::vector<OracleRow> rows = oracle(points, &header);
  const geo::GeoidGrid g = model_.grid();
  bool have_proj = false;
  double worst = 0.0;
  for (const OracleRow& r : rows) {
    const double n = geoid_undulation_m(g, r.lat, r.lon);
    ASSERT_TRUE(std::isfinite(n)) << r.lat << " " << r.lon;
    // Inside the hull of the four surrounding nodes.
    const int row =
        std::min(static_cast<int>(std::floor((r.lat - g.lat0_deg) / g.dlat_deg)), g.rows - 2);
    const double x = std::fmod(r.lon - g.lon0_deg + 360.0, 360.0) / g.dlon_deg;
    const int col = static_cast<int>(std::floor(x)) % g.cols;
    const int col1 = (col + 1) % g.cols;
    const auto at = [&](int rr, int cc) {
      return static_cast<double>(
          model_.n_m[static_cast<std::size_t>(rr) * static_cast<std::size_t>(g.cols) +
                     static_cast<std::size_t>(cc)]);
    };
    const double lo = std::min({at(row, col), at(row, col1), at(row + 1, col), at(row + 1, col1)});
    const double hi = std::max({at(row, col), at(row, col1), at(row + 1, col), at(row + 1, col1)});
    EXPECT_GE(n, lo - 1e-9) << r.lat << " " << r.lon;
    EXPECT_LE(n, hi + 1e-9) << r.lat << " " << r.lon;
    EXPECT_NEAR(n, r.bilinear, 1e-9) << r.lat << " " << r.lon;
    if (r.proj != "none") {
      have_proj = true;
      const double p = std::stod(r.proj);
      worst = std::max(worst, std::fabs(n - p));
      EXPECT_NEAR(n, p, 1e-6) << r.lat << " " << r.lon;
    }
  }
  for (std::size_t i = 0; i < 8; ++i) {
    std::printf("EGM96 N at (%.4f, %.4f): %.3f m (PROJ %s)\n", rows[i].lat, rows[i].lon,
                geoid_undulation_m(g, rows[i].lat, rows[i].lon), rows[i].proj.c_str());
  }
  if (!have_proj) {
    GTEST_SKIP() << "libproj not installed (apt-get install libproj25): only the node and hull "
                    "checks ran";
  }
  std::printf("%zu points, largest |canyon - PROJ| %.3g m\n", rows.size(), worst);
}

TEST(GeoidGtx, DamagedFilesAreErrorsThatSayWhy) {
  if (!fs::exists(kEgm96)) GTEST_SKIP() << kEgm96 << " not found (apt-get install proj-data)";
  const fs::path dir = fs::temp_directory_path() / ("canyon_gtx_" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::ifstream in(kEgm96, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto write = [&](const std::string& name, const std::string& content) {
    std::ofstream(dir / name, std::ios::binary) << content;
    return (dir / name).string();
  };
  const std::string cut = write("cut.gtx", bytes.substr(0, bytes.size() - 4));
  auto r = load_gtx_geoid(cut);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message, cut + ": " + std::to_string(bytes.size() - 4) +
                                   " bytes; the GTX header's 721 x 1440 grid needs " +
                                   std::to_string(bytes.size()));
  const std::string tiny = write("tiny.gtx", bytes.substr(0, 12));
  r = load_gtx_geoid(tiny);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("shorter than a GTX header"), std::string::npos);
  std::string nan_node = bytes;
  nan_node.replace(40 + 4 * 1441, 4, std::string("\x7f\xc0\x00\x00", 4));  // quiet NaN
  r = load_gtx_geoid(write("nan.gtx", nan_node));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("node 1,1 is not a finite number"), std::string::npos)
      << r.error().message;
  std::string wide = bytes;
  wide.replace(24, 8, std::string("\x3f\xd0\xa3\xd7\x0a\x3d\x70\xa4", 8));  // dlon 0.26
  r = load_gtx_geoid(write("wide.gtx", wide));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("is not a grid within latitudes"), std::string::npos)
      << r.error().message;
  r = load_gtx_geoid((dir / "absent.gtx").string());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("cannot open"), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
