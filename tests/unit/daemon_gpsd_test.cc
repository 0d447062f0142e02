// canyond's NMEA read by gpsd (Debian's gpsd 3.22 through gpsfake): every sentence within 82
// characters, and gpsd's altMSL is canyond's ellipsoidal height minus the EGM96 undulation at
// the fix, N taken from an independent reading of the geoid grid (PROJ's vgridshift, or the
// oracle script's own interpolation without libproj: tests/support/geoid_oracle.py).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "test_data.h"
#include "text_util.h"

namespace canyon {
namespace {

namespace fs = std::filesystem;

constexpr const char* kEgm96 = "/usr/share/proj/egm96_15.gtx";

using testing::run_capture;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// The number after "key": in a JSON object line (NaN when absent).
double json_number(const std::string& line, const std::string& key) {
  const auto p = line.find("\"" + key + "\":");
  if (p == std::string::npos) return NAN;
  return std::strtod(line.c_str() + p + key.size() + 3, nullptr);
}

std::string json_string(const std::string& line, const std::string& key) {
  const auto p = line.find("\"" + key + "\":\"");
  if (p == std::string::npos) return "";
  const auto start = p + key.size() + 4;
  return line.substr(start, line.find('"', start) - start);
}

struct Fix {
  double lat_deg = 0, lon_deg = 0, h_m = 0;
  double n_m = NAN;  // the oracle's undulation
};

// A replay folder in dir: canyond --replay --fast with NMEA (file) and JSON lines, the NMEA fed
// to gpsd, each TPV compared with the JSON fix of the same time. Returns the epochs gpsd
// reported; *holds gets the GGA sentences of hold epochs (quality 6).
std::size_t check_through_gpsd(const fs::path& dir, std::size_t* holds) {
  const fs::path nmea = dir / "out.nmea";
  const fs::path json = dir / "out.jsonl";
  std::ofstream(dir / "canyond.yaml")
      << "estimator:\n  mode: wls\n  output_rate_hz: 0\noutputs:\n  dds:\n    enabled: false\n"
      << "  nmea:\n    enabled: true\n    target: file:" << nmea.string()
      << "\n    geoid_path: " << kEgm96
      << "\n  json:\n    enabled: true\n    path: " << json.string() << "\n    health: false\n";
  int rc = -1;
  const std::string log = run_capture(std::string(CANYON_BIN_DIR) + "/canyond --config " +
                                          (dir / "canyond.yaml").string() + " --replay " +
                                          dir.string() + " --fast 2>&1",
                                      &rc);
  EXPECT_EQ(rc, 0) << log;

  // canyond's outputs in publication order: one GGA per JSON solution record.
  std::vector<std::string> gga_times;
  std::vector<int> decimals;
  std::map<int, std::size_t> by_decimals;
  std::size_t sentences = 0, longest = 0;
  *holds = 0;
  {
    std::istringstream in(slurp(nmea));
    for (std::string line; std::getline(in, line);) {
      ++sentences;
      longest = std::max(longest, line.size() + 1);  // getline drops the '\n' of the CRLF
      EXPECT_LE(line.size() + 1, 82u) << line;
      if (line.size() > 6 && line.compare(3, 4, "GGA,") == 0) {
        gga_times.push_back(line.substr(7, line.find(',', 7) - 7));
        // Decimals of the altitude (field 9): 3, fewer when the sentence would pass 82.
        std::vector<std::string> f;
        std::stringstream ss(line);
        for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
        const auto dot = f.size() > 9 ? f[9].find('.') : std::string::npos;
        decimals.push_back(dot == std::string::npos ? 0 : static_cast<int>(f[9].size() - dot - 1));
        ++by_decimals[decimals.back()];
        if (line.find(",E,6,") != std::string::npos || line.find(",W,6,") != std::string::npos) {
          ++*holds;
        }
      }
    }
  }
  std::vector<Fix> fixes;
  {
    std::istringstream in(slurp(json));
    for (std::string line; std::getline(in, line);) {
      if (json_string(line, "type") != "solution") continue;
      fixes.push_back(
          {json_number(line, "lat_deg"), json_number(line, "lon_deg"), json_number(line, "h_m")});
    }
  }
  EXPECT_EQ(gga_times.size(), fixes.size());
  if (gga_times.size() != fixes.size() || fixes.empty()) return 0;
  std::printf("%zu sentences, longest %zu characters; %zu GGA, %zu of them hold epochs;", sentences,
              longest, gga_times.size(), *holds);
  for (const auto& [d, count] : by_decimals) std::printf(" %zu with %d decimals", count, d);
  std::printf("\n");

  // N at every fix from the oracle.
  {
    std::ofstream points(dir / "points.txt");
    points.precision(17);
    for (const Fix& f : fixes) points << f.lat_deg << " " << f.lon_deg << "\n";
  }
  const std::string script =
      (fs::path(CANYON_TEST_DATA) / ".." / "support" / "geoid_oracle.py").string();
  const std::string oracle = run_capture(
      "/usr/bin/python3 " + script + " " + kEgm96 + " < " + (dir / "points.txt").string() + " 2>&1",
      &rc);
  EXPECT_EQ(rc, 0) << oracle;
  {
    std::istringstream in(oracle);
    std::string header;
    std::getline(in, header);
    std::size_t i = 0;
    double lat = 0, lon = 0, node = 0, bilinear = 0;
    std::string proj;
    while (i < fixes.size() && in >> lat >> lon >> node >> proj >> bilinear) {
      fixes[i++].n_m = proj == "none" ? bilinear : std::stod(proj);
    }
    EXPECT_EQ(i, fixes.size()) << oracle;
  }
  std::map<std::string, std::size_t> by_time;
  for (std::size_t i = 0; i < fixes.size(); ++i) by_time[gga_times[i]] = i;

  // gpsd reads the file through a pty, sentence by sentence; -p prints its JSON reports.
  const std::string port = std::to_string(20000 + getpid() % 20000);
  const std::string reports = run_capture(
      "timeout 300 gpsfake -1 -q -c 0.001 -P " + port + " -p " + nmea.string() + " 2>/dev/null",
      &rc);
  EXPECT_EQ(rc, 0) << reports.substr(0, 2000);
  double worst_msl = 0, worst_hae = 0, worst_sep = 0;
  std::map<std::string, bool> seen;
  std::istringstream in(reports);
  for (std::string line; std::getline(in, line);) {
    if (json_string(line, "class") != "TPV") continue;
    const std::string t = json_string(line, "time");  // 2024-06-24T08:19:42.000Z
    const double alt_msl = json_number(line, "altMSL");
    if (t.size() < 22 || std::isnan(alt_msl)) continue;
    const std::string key = t.substr(11, 2) + t.substr(14, 2) + t.substr(17, 5);  // 081942.00
    const auto it = by_time.find(key);
    EXPECT_NE(it, by_time.end()) << line;
    if (it == by_time.end()) continue;
    const Fix& f = fixes[it->second];
    const double msl_error = std::fabs(alt_msl - (f.h_m - f.n_m));
    const double hae_error = std::fabs(json_number(line, "altHAE") - f.h_m);
    const double sep_error = std::fabs(json_number(line, "geoidSep") - f.n_m);
    // The acceptance is 0.5 m. What the sentence carries: the separation N rounded to
    // the printed resolution u, the altitude h - (rounded N) rounded to u, so gpsd's altMSL is
    // within u of h - N and its altHAE (altitude + separation) within u / 2 of h; gpsd prints
    // 4 and 3 decimals (1e-4 of slack).
    const double u = std::pow(10.0, -decimals[it->second]);
    EXPECT_LE(msl_error, 0.5) << line;
    EXPECT_LE(msl_error, u + 1e-4) << line;
    EXPECT_LE(hae_error, 0.5 * u + 1e-4) << line;
    EXPECT_LE(sep_error, 0.5 * u + 1e-4) << line;
    worst_msl = std::max(worst_msl, msl_error);
    worst_hae = std::max(worst_hae, hae_error);
    worst_sep = std::max(worst_sep, sep_error);
    seen[key] = true;
  }
  std::printf(
      "gpsd: %zu of %zu epochs; |altMSL - (h - N)| <= %.4f m, |altHAE - h| <= %.4f m, "
      "|geoidSep - N| <= %.4f m (N = %.3f m at the first fix)\n",
      seen.size(), fixes.size(), worst_msl, worst_hae, worst_sep, fixes.front().n_m);
  EXPECT_EQ(seen.size(), fixes.size());
  return seen.size();
}

bool have_gpsd_and_geoid(std::string* why) {
  if (!fs::exists("/usr/bin/gpsfake")) {
    *why = "gpsfake not installed (apt-get install gpsd gpsd-clients)";
  } else if (!fs::exists(kEgm96)) {
    *why = std::string(kEgm96) + " not found (apt-get install proj-data)";
  }
  return why->empty();
}

fs::path fresh_dir(const std::string& tag) {
  fs::path dir =
      fs::temp_directory_path() / ("canyon_gpsd_" + tag + "_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// The bundled static drive (301 epochs at Nagoya, N about 37.5 m).
TEST(Gpsd, ReadsCanyondNmeaWithAltitudeAboveTheGeoid) {
  std::string why;
  if (!have_gpsd_and_geoid(&why)) GTEST_SKIP() << why;
  const fs::path dir = fresh_dir("nagoya");
  fs::create_symlink(testing::test_data("nagoya_static/rover.obs.gz"), dir / "rover.obs.gz");
  fs::create_symlink(testing::test_data("nagoya_static/base.nav"), dir / "base.nav");
  std::size_t holds = 0;
  EXPECT_EQ(check_through_gpsd(dir, &holds), 301u);
  fs::remove_all(dir);
}

// The acceptance: the UrbanNav TST drive (Hong Kong, N about -2.1 m) with its hold
// epochs, whose HDOP/PDOP run to 10^7.
TEST(Gpsd, UrbanNavTstWithHoldEpochs) {
  std::string why;
  if (!have_gpsd_and_geoid(&why)) GTEST_SKIP() << why;
  const std::string rel = "urbannav_hk_20190428_tst/COM3_190428_124409.obs.gz";
  CANYON_REQUIRE_SHARED(rel);
  const fs::path dir = fresh_dir("tst");
  fs::create_symlink(testing::shared_data(rel), dir / "rover.obs.gz");
  for (const char* nav : {"hksc1180.19n", "hksc1180.19b"}) {
    fs::create_symlink(testing::shared_data(std::string("urbannav_hk_20190428_tst/") + nav),
                       dir / nav);
  }
  std::size_t holds = 0;
  EXPECT_GT(check_through_gpsd(dir, &holds), 1000u);
  EXPECT_GT(holds, 0u);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace canyon
