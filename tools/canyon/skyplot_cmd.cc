// `canyon skyplot`: one LiDAR scan through the seed-A front end (ground removal, sliding-window
// map), the map's elevation mask per azimuth and every broadcast satellite classified LOS /
// CNLOS / FNLOS from that position, drawn as the seed's Fig. 6.
#include "tools/canyon/skyplot_cmd.h"

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "core/geo/geodesy.h"
#include "core/gnss/ephemeris.h"
#include "core/lidar/lidar_odometry.h"
#include "core/lidar/pcd.h"
#include "core/nlos/detect.h"
#include "core/nlos/reflect.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "tools/lib/lidar_aiding.h"
#include "tools/lib/skyplot.h"
#include "tools/lib/truth.h"

namespace canyon {
namespace {

struct SkyplotArgs {
  std::string pcd_path;
  std::string lidar_path;
  std::vector<std::string> nav_paths;
  std::string time;
  std::string pos;
  double heading_deg = 0.0;
  double elev_mask_deg = 0.0;
  std::string config_path;
  std::string out_path;
};

int run_skyplot(const SkyplotArgs& a) {
  if (a.pcd_path.empty() == a.lidar_path.empty()) {
    std::fprintf(stderr, "canyon skyplot: give exactly one of --pcd, --lidar\n");
    return 2;
  }
  auto cfg = a.config_path.empty() ? Result<SeedaConfig>(default_seeda_config())
                                   : load_seeda_config(a.config_path);
  if (!cfg) {
    std::fprintf(stderr, "canyon skyplot: %s\n", cfg.error().message.c_str());
    return 2;
  }
  auto t = parse_time_spec(a.time);
  if (!t) {
    std::fprintf(stderr, "canyon skyplot: --time: %s\n", t.error().message.c_str());
    return 2;
  }
  double lat = 0, lon = 0, h = 0;
  char extra = 0;
  if (std::sscanf(a.pos.c_str(), "%lf,%lf,%lf%c", &lat, &lon, &h, &extra) != 3) {
    std::fprintf(stderr, "canyon skyplot: --pos: expected lat,lon,h (deg, deg, m)\n");
    return 2;
  }
  const Eigen::Vector3d rcv =
      geo::llh_to_ecef(Eigen::Vector3d(lat * M_PI / 180.0, lon * M_PI / 180.0, h));

  PointCloud cloud;
  if (!a.pcd_path.empty()) {
    auto bytes = read_file(a.pcd_path);
    if (!bytes) {
      std::fprintf(stderr, "canyon skyplot: %s\n", bytes.error().message.c_str());
      return 1;
    }
    auto c = parse_pcd(*bytes);
    if (!c) {
      std::fprintf(stderr, "canyon skyplot: %s: %s\n", a.pcd_path.c_str(),
                   c.error().message.c_str());
      return 1;
    }
    cloud = std::move(*c);
  } else {
    auto reader = VelodyneScanReader::open(a.lidar_path);
    if (!reader) {
      std::fprintf(stderr, "canyon skyplot: %s\n", reader.error().message.c_str());
      return 1;
    }
    // The revolution that ends nearest after --time.
    bool found = false;
    for (;;) {
      auto more = (*reader)->next(&cloud);
      if (!more) {
        std::fprintf(stderr, "canyon skyplot: %s\n", more.error().message.c_str());
        return 1;
      }
      if (!*more) break;
      found = true;
      if (scan_end_ns(cloud) >= t->ns) break;
    }
    if (!found) {
      std::fprintf(stderr, "canyon skyplot: %s holds no time-stamped revolution\n",
                   a.lidar_path.c_str());
      return 1;
    }
  }
  cloud.t_start_mono_ns = t->ns;

  // Body attitude from the heading alone (a parked vehicle): yaw about ENU up, heading from
  // north clockwise = 90 deg - ENU yaw.
  const double yaw_rad = (90.0 - a.heading_deg) * M_PI / 180.0;
  const std::array<AttitudeSample, 2> att = {
      AttitudeSample{t->ns - 1'000'000'000,
                     Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()))},
      AttitudeSample{t->ns + 1'000'000'000,
                     Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()))}};
  LidarOdometry odometry(cfg->lidar, cfg->body_T_lidar);
  ScanInput in;
  in.cloud = &cloud;
  in.attitude = att;
  const ScanResult sr = odometry.process(in);

  auto nav = load_nav_files(a.nav_paths);
  if (!nav) {
    std::fprintf(stderr, "canyon skyplot: %s\n", nav.error().message.c_str());
    return 1;
  }
  std::set<SatId> ids;
  for (const auto& e : nav->kepler) ids.insert(e.sat);
  for (const auto& e : nav->glonass) ids.insert(e.sat);
  const EphemerisStore eph(std::move(*nav));

  const RayMarcher marcher(&odometry.map(), cfg->nlos);
  ReflectorSearch reflector(&marcher);
  const Eigen::Vector3d antenna = antenna_in_map(cfg->nlos, sr.world_T_lidar.rotation());
  std::array<double, kMaskBins> mask{};
  elevation_mask_deg(marcher, antenna, mask);

  std::vector<SkyplotSat> sats;
  int n_los = 0, n_cnlos = 0, n_fnlos = 0;
  for (const SatId& id : ids) {
    const auto st = eph.compute(id, *t);
    if (!st) continue;
    const geo::AzEl ae = geo::azimuth_elevation(rcv, st->pos_m);
    if (ae.el_rad * 180.0 / M_PI < a.elev_mask_deg) continue;
    SkyplotSat s;
    s.label = id.to_string();
    s.az_deg = ae.az_rad * 180.0 / M_PI;
    s.el_deg = ae.el_rad * 180.0 / M_PI;
    const RayResult ray = marcher.march(antenna, enu_direction(ae.az_rad, ae.el_rad));
    if (!ray.blocked) {
      s.cls = "LOS";
      ++n_los;
    } else {
      const Reflection r = reflector.search(antenna, ae.az_rad, ae.el_rad);
      s.cls = r.found ? "CNLOS" : "FNLOS";
      ++(r.found ? n_cnlos : n_fnlos);
      if (r.found)
        std::fprintf(stderr, "canyon skyplot: %s CNLOS delay %.2f m (facade %.1f m)\n",
                     s.label.c_str(), r.excess_m, r.wall_distance_m);
    }
    sats.push_back(s);
  }
  double mask_max = 0.0, mask_mean = 0.0;
  for (double m : mask) {
    mask_max = std::max(mask_max, m);
    mask_mean += m / kMaskBins;
  }
  SkyplotOptions so;
  so.title =
      "LiDAR SWM sky mask and satellites, " + to_iso_string(*t, TimeSystem::kGpst, 0) + " GPST";
  std::ofstream out(a.out_path, std::ios::binary);
  out << render_skyplot_svg(mask, sats, so);
  out.close();
  if (!out) {
    std::fprintf(stderr, "canyon skyplot: cannot write %s\n", a.out_path.c_str());
    return 1;
  }
  std::fprintf(stderr,
               "canyon skyplot: %zu map points (%zu obstacle, %zu ground in the scan), mask mean "
               "%.1f deg max %.1f deg; %zu satellites: %d LOS, %d CNLOS, %d FNLOS -> %s\n",
               odometry.map().size(), sr.obstacle_points, sr.ground_points, mask_mean, mask_max,
               sats.size(), n_los, n_cnlos, n_fnlos, a.out_path.c_str());
  return 0;
}

}  // namespace

void add_skyplot_command(CLI::App& app) {
  auto args = std::make_shared<SkyplotArgs>();
  CLI::App* cmd = app.add_subcommand(
      "skyplot", "SVG sky plot of a LiDAR scan's elevation mask with satellites (seed Fig. 6)");
  cmd->add_option("--pcd", args->pcd_path, "One scan as PCD (LiDAR frame, .gz accepted)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--lidar", args->lidar_path, "Velodyne pcap: the revolution ending at --time")
      ->check(CLI::ExistingFile);
  cmd->add_option("--nav", args->nav_paths, "Broadcast navigation file(s)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--time", args->time, "GPST instant: WEEK,TOW or YYYY-MM-DDThh:mm:ss")
      ->required();
  cmd->add_option("--pos", args->pos, "Receiver lat,lon,h (deg, deg, m ellipsoidal)")->required();
  cmd->add_option("--heading", args->heading_deg, "Vehicle heading (deg from north, clockwise)")
      ->check(CLI::Range(-360.0, 360.0))
      ->capture_default_str();
  cmd->add_option("--elev-mask", args->elev_mask_deg, "Hide satellites below (deg)")
      ->check(CLI::Range(-10.0, 90.0))
      ->capture_default_str();
  cmd->add_option("--config", args->config_path, "Seed-A parameters YAML (lidar, nlos, extrinsic)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", args->out_path, "Output SVG")->required();
  cmd->callback([args] {
    const int rc = run_skyplot(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
