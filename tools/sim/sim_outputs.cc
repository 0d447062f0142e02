// GNSS outputs of `canyon sim` (obs, nav, truth, labels, clocks, scenario copy) and overrides.
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "tools/sim/gnss_sim.h"
#include "tools/sim/rinex_writer.h"
#include "tools/sim/scene.h"
#include "tools/sim/sim.h"
#include "tools/sim/trajectory.h"

namespace canyon::sim {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

Result<bool> write_text(const std::filesystem::path& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) return Error{path.string() + ": cannot create"};
  f.write(text.data(), static_cast<std::streamsize>(text.size()));
  f.close();
  if (!f) return Error{path.string() + ": write failed"};
  return true;
}

std::string tow_text(GnssTime t) {
  const double tow = t.tow_s();
  char buf[32];
  if (tow == static_cast<double>(static_cast<std::int64_t>(tow))) {
    std::snprintf(buf, sizeof(buf), "%.0f", tow);
  } else {
    std::snprintf(buf, sizeof(buf), "%.3f", tow);
  }
  return buf;
}

std::string run_date(GnssTime start) {
  const CalendarTime c = to_calendar(start, TimeSystem::kUtc);
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%04d%02d%02d %02d%02d%02d UTC", c.year, c.month, c.day, c.hour,
                c.minute, static_cast<int>(c.second));
  return buf;
}

std::string clock_csv(const std::vector<ClockTruth>& rows) {
  std::string out = "week,tow,bias_s,drift_s_s\n";
  char buf[128];
  for (const ClockTruth& r : rows) {
    std::snprintf(buf, sizeof(buf), "%d,%s,%.15e,%.15e\n", r.t.week(), tow_text(r.t).c_str(),
                  r.bias_s, r.drift_s_s);
    out += buf;
  }
  return out;
}

}  // namespace

Result<std::string> apply_overrides(const ScenarioOverrides& o, Scenario* sc) {
  if (o.nav_paths.empty() && o.start_gpst.empty() && o.duration_s <= 0.0 && o.seed < 0 &&
      o.fisheye_yaml.empty() && !o.forward_camera) {
    return sc->text;
  }
  YAML::Node root;
  try {
    root = YAML::Load(sc->text);
  } catch (const YAML::Exception& e) {
    return Error{std::string("scenario YAML: ") + e.what()};
  }
  std::string note = "# " + (sc->name.empty() ? std::string("scenario") : sc->name) +
                     (sc->source_path.empty() ? "" : " (" + sc->source_path + ")") +
                     " as run by canyon sim with";
  if (!o.nav_paths.empty()) {
    YAML::Node nav(YAML::NodeType::Sequence);
    for (const std::string& p : o.nav_paths) {
      nav.push_back(std::filesystem::absolute(p).lexically_normal().string());
    }
    root["nav"] = nav;
    note += " --nav";
  }
  if (!o.start_gpst.empty()) {
    root["start_gpst"] = o.start_gpst;
    note += " --start " + o.start_gpst;
  }
  if (o.duration_s > 0.0) {
    root["duration_s"] = o.duration_s;
    note += " --duration";
  }
  if (o.seed >= 0) {
    root["seed"] = o.seed;
    note += " --seed " + std::to_string(o.seed);
  }
  if (!o.fisheye_yaml.empty()) {
    YAML::Node f;
    try {
      f = YAML::Load(o.fisheye_yaml);
    } catch (const YAML::Exception& e) {
      return Error{std::string("--fisheye YAML: ") + e.what()};
    }
    if (!f.IsMap()) return Error{"--fisheye: expected a map of the fisheye section's keys"};
    if (!f["enabled"]) f["enabled"] = true;
    root["fisheye"] = f;
    note += " --fisheye";
  }
  if (o.forward_camera) {
    if (!root["camera"].IsDefined() || root["camera"].IsNull()) root["camera"] = YAML::Node();
    root["camera"]["enabled"] = true;
    note += " --forward-camera";
  }
  YAML::Emitter em;
  em << root;
  const std::string text = note + "\n" + em.c_str() + "\n";
  Result<Scenario> re = parse_scenario(text, sc->paths);
  if (!re) return Error{"with the overrides: " + re.error().message};
  const std::string source = sc->source_path;
  *sc = std::move(*re);
  sc->source_path = source;
  return text;
}

Result<EphemerisStore> load_nav(const Scenario& sc) {
  NavData all;
  for (const std::string& path : sc.nav_paths) {
    Result<std::string> text = read_file(path);
    if (!text) return Error{"nav " + path + ": " + text.error().message};
    Result<NavData> nav = parse_rinex_nav(*text, path);
    if (!nav) return Error{nav.error().message};
    merge_nav(&all, *nav);
  }
  if (all.kepler.empty()) return Error{"nav: no GPS/GAL/BDS/QZS ephemeris in the nav file(s)"};
  return EphemerisStore(std::move(all));
}

Result<SimReport> write_gnss_outputs(const Scenario& sc, const std::string& scenario_copy,
                                     const std::string& out_dir) {
  Result<EphemerisStore> eph = load_nav(sc);
  if (!eph) return eph.error();
  const Scene scene(sc);
  Result<WaypointTrajectory> traj = WaypointTrajectory::build(sc.trajectory, sc.duration_s);
  if (!traj) return traj.error();
  Result<GnssSimOutput> sim = simulate_gnss(sc, *eph, scene, *traj);
  if (!sim) return sim.error();
  Result<SimReport> rep = write_gnss_files(sc, *eph, *sim, scenario_copy, out_dir);
  if (!rep) return rep;
  rep->drive_time_s = traj->drive_time_s();
  rep->path_length_m = traj->length_m();
  rep->stopped_time_s = traj->stopped_time_s();
  return rep;
}

Result<SimReport> write_gnss_files(const Scenario& sc, const EphemerisStore& eph_store,
                                   const GnssSimOutput& g, const std::string& scenario_copy,
                                   const std::string& out_dir) {
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return Error{out_dir + ": " + ec.message()};
  const std::filesystem::path dir(out_dir);
  const EphemerisStore* eph = &eph_store;
  const std::string date = run_date(sc.start);
  const int leap = eph->leap_seconds() >= 0 ? eph->leap_seconds() : gpst_minus_utc_s(sc.start);

  ObsHeaderInfo rover;
  rover.marker_name = (sc.name.empty() ? std::string("sim") : sc.name) + " rover";
  rover.run_date = date;
  rover.approx_pos_m = g.rover_approx_ecef_m;
  rover.interval_s = sc.interval_s;
  rover.leap_seconds = leap;
  if (auto r = write_text(dir / "rover.obs", write_rinex_obs(rover, g.rover)); !r) return r.error();
  if (!g.base.empty()) {
    ObsHeaderInfo base = rover;
    base.marker_name = (sc.name.empty() ? std::string("sim") : sc.name) + " base";
    base.marker_type = "GEODETIC";
    base.approx_pos_m = g.base_ecef_m;
    if (auto r = write_text(dir / "base.obs", write_rinex_obs(base, g.base)); !r) return r.error();
    if (auto r = write_text(dir / "base_clock.csv", clock_csv(g.base_clock)); !r) return r.error();
  }
  std::vector<KeplerEphemeris> used;
  for (int i : g.used_kepler) used.push_back(eph->nav().kepler[static_cast<std::size_t>(i)]);
  std::stable_sort(used.begin(), used.end(),
                   [](const KeplerEphemeris& a, const KeplerEphemeris& b) {
                     return a.sat != b.sat ? a.sat < b.sat : a.toc < b.toc;
                   });
  NavData header;
  header.gps_iono = eph->gps_iono();
  header.bds_iono = eph->bds_iono();
  header.leap_seconds = leap;
  if (auto r = write_text(dir / "nav.rnx", write_rinex_nav(header, used, date)); !r) {
    return r.error();
  }

  std::string truth;
  char buf[160];
  for (std::size_t i = 0; i < g.truth_t.size(); ++i) {
    const Eigen::Vector3d& llh = g.truth_llh[i];
    std::snprintf(buf, sizeof(buf), "%d,%s,%.9f,%.9f,%.4f\n", g.truth_t[i].week(),
                  tow_text(g.truth_t[i]).c_str(), llh.x() * kRadToDeg, llh.y() * kRadToDeg,
                  llh.z());
    truth += buf;
  }
  if (auto r = write_text(dir / "truth.csv", truth); !r) return r.error();

  std::string labels = "week,tow,sat,class,excess_m\n";
  for (const SignalLabel& l : g.labels) {
    std::snprintf(buf, sizeof(buf), "%d,%.3f,%s,%s,%.3f\n", l.t.week(), l.t.tow_s(),
                  l.sat.to_string().c_str(), std::string(to_string(l.cls)).c_str(), l.excess_m);
    labels += buf;
  }
  if (auto r = write_text(dir / "labels.csv", labels); !r) return r.error();
  std::string classes = "week,tow,sat,az_deg,el_deg,class,excess_m,cn0_dbhz,tracked\n";
  for (const SatClassRow& c : g.sat_classes) {
    std::snprintf(buf, sizeof(buf), "%d,%.3f,%s,%.2f,%.2f,%s,%.3f,%.2f,%d\n", c.t.week(),
                  c.t.tow_s(), c.sat.to_string().c_str(), c.az_rad * kRadToDeg,
                  c.el_rad * kRadToDeg, std::string(to_string(c.mechanism)).c_str(), c.excess_m,
                  c.cn0_dbhz, c.tracked ? 1 : 0);
    classes += buf;
  }
  if (auto r = write_text(dir / "sat_classes.csv", classes); !r) return r.error();
  if (auto r = write_text(dir / "rover_clock.csv", clock_csv(g.rover_clock)); !r) {
    return r.error();
  }
  if (!scenario_copy.empty()) {
    if (auto r = write_text(dir / "scenario.yaml", scenario_copy); !r) return r.error();
  }

  SimReport rep;
  rep.rover_epochs = static_cast<int>(g.rover.size());
  rep.base_epochs = static_cast<int>(g.base.size());
  rep.los = g.n_los;
  rep.nlos = g.n_nlos;
  rep.multipath = g.n_multipath;
  rep.blocked = g.n_blocked;
  rep.ephemerides = static_cast<int>(used.size());
  return rep;
}

std::string default_scenario_dir() {
  return (std::filesystem::path(CANYON_SOURCE_DIR) / "config" / "scenarios").string();
}

std::string default_shared_data_dir() { return CANYON_DEFAULT_SHARED_DATA; }

std::string default_receiver_dir() {
  return (std::filesystem::path(CANYON_SOURCE_DIR) / "config" / "receivers").string();
}

Result<std::string> resolve_receiver(const std::string& name_or_path, const std::string& dir) {
  const std::filesystem::path p(name_or_path);
  const std::string ext = p.extension().string();
  if (name_or_path.find('/') != std::string::npos || ext == ".yaml" || ext == ".yml") {
    return name_or_path;
  }
  const std::filesystem::path named = std::filesystem::path(dir) / (name_or_path + ".yaml");
  std::error_code ec;
  if (!name_or_path.empty() && std::filesystem::is_regular_file(named, ec)) return named.string();
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    if (e.path().extension() == ".yaml") names.push_back(e.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  std::string known;
  for (const std::string& n : names) known += (known.empty() ? "" : ", ") + n;
  return Error{"no receiver model '" + name_or_path + "' in " + dir + " (known: " +
               (known.empty() ? std::string("none") : known) + "; or give a path to a .yaml file)"};
}

}  // namespace canyon::sim
