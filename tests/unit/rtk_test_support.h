// Shared helpers of the RTK tests: load a rover/base/nav set and run the RTK stage over it.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "core/geo/geodesy.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/gnss/rtk/rtk_stage.h"
#include "drivers/io/file_reader.h"

namespace canyon::rtk::testing {

inline RinexObsFile load_obs(const std::string& path) {
  auto text = read_file(path);
  EXPECT_TRUE(text.ok()) << path;
  if (!text) return {};
  auto obs = parse_rinex_obs(*text, path);
  EXPECT_TRUE(obs.ok()) << (obs ? "" : obs.error().message);
  return obs ? std::move(*obs) : RinexObsFile{};
}

inline NavData load_nav(const std::string& path) {
  auto text = read_file(path);
  EXPECT_TRUE(text.ok()) << path;
  if (!text) return {};
  auto nav = parse_rinex_nav(*text, path);
  EXPECT_TRUE(nav.ok()) << (nav ? "" : nav.error().message);
  return nav ? std::move(*nav) : NavData{};
}

struct RtkEpoch {
  GnssTime t;
  RtkQuality q = RtkQuality::kNone;
  Eigen::Vector3d ecef_m = Eigen::Vector3d::Zero();
  RtkInfo info;
};

// The base epoch nearest t, searching forward from *bi (rover epochs come in time order); null
// when the base has none.
inline const ObsEpoch* nearest_base_epoch(const RinexObsFile& base, GnssTime t, std::size_t* bi) {
  if (base.epochs.empty()) return nullptr;
  while (*bi + 1 < base.epochs.size() &&
         std::fabs(base.epochs[*bi + 1].t - t) <= std::fabs(base.epochs[*bi].t - t))
    ++*bi;
  return &base.epochs[*bi];
}

// Each rover epoch with the nearest base epoch, as `canyon solve --mode rtk` pairs them.
inline std::vector<RtkEpoch> run_rtk(const RinexObsFile& rover, const RinexObsFile& base,
                                     const EphemerisStore& eph, const Eigen::Vector3d& base_pos,
                                     const RtkOptions& options) {
  RtkStage stage(options);
  BaseStation station;
  station.ecef_m = base_pos;
  std::vector<RtkEpoch> out;
  PositionSolution sol;
  std::size_t bi = 0;
  for (const ObsEpoch& e : rover.epochs) {
    EpochContext ctx;
    ctx.rover = &e;
    ctx.base = nearest_base_epoch(base, e.t, &bi);
    ctx.base_station = &station;
    ctx.ephemerides = &eph;
    stage.process(ctx, &sol);
    if (sol.status != SolutionStatus::kOk) continue;
    out.push_back({e.t, stage.info().quality, sol.ecef_m, stage.info()});
  }
  return out;
}

inline Eigen::Vector3d llh_deg_to_ecef(double lat_deg, double lon_deg, double h_m) {
  return geo::llh_to_ecef(Eigen::Vector3d(lat_deg * M_PI / 180.0, lon_deg * M_PI / 180.0, h_m));
}

// "lat lon h" (degrees, metres) as written in the data sets' *_position.txt files, to ECEF.
inline Eigen::Vector3d read_position_file(const std::string& path) {
  std::ifstream f(path);
  double lat = 0, lon = 0, h = 0;
  f >> lat >> lon >> h;
  EXPECT_TRUE(static_cast<bool>(f)) << path;
  return llh_deg_to_ecef(lat, lon, h);
}

}  // namespace canyon::rtk::testing
