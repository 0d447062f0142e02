// `canyon solve`: reads RINEX obs/nav, runs the chosen estimator stage epoch by epoch, writes
// the solution as RTKLIB .pos (plus optional NMEA and a per-satellite CSV log).
#include "tools/canyon/solve_cmd.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/gnss/spp.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "drivers/nmea/nmea_writer.h"
#include "tools/lib/pos_format.h"
#include "tools/lib/progress.h"
#include "tools/lib/sat_log.h"

namespace canyon {
namespace {

struct SolveArgs {
  std::string obs_path;
  std::vector<std::string> nav_paths;
  std::string systems = "GRECJ";
  std::string mode = "wls";
  std::string out_path;
  std::string nmea_path;
  std::string sat_log_path;
  double elev_mask_deg = 10.0;
  std::string robust = "cauchy";
  bool fde = true;
  std::string weighting = "cn0";
  bool quiet = false;
};

// Applies the --systems letters to the options; false with a message on an unknown letter.
bool apply_systems(const std::string& systems, SppOptions* o, std::string* error) {
  o->use_gps = o->use_glonass = o->use_galileo = o->use_beidou = o->use_qzss = false;
  for (char c : systems) {
    switch (c) {
      case 'G':
        o->use_gps = true;
        break;
      case 'R':
        o->use_glonass = true;
        break;
      case 'E':
        o->use_galileo = true;
        break;
      case 'C':
        o->use_beidou = true;
        break;
      case 'J':
        o->use_qzss = true;
        break;
      default:
        *error = std::string("--systems: '") + c + "' is not one of G R E C J";
        return false;
    }
  }
  if (systems.empty()) {
    *error = "--systems: empty (use letters from GRECJ)";
    return false;
  }
  return true;
}

int run_solve(const SolveArgs& args) {
  SppOptions options;
  std::string error;
  if (!apply_systems(args.systems, &options, &error)) {
    std::fprintf(stderr, "canyon solve: %s\n", error.c_str());
    return 2;
  }
  options.elevation_mask_rad = args.elev_mask_deg * M_PI / 180.0;
  options.fde = args.fde;
  if (args.robust == "none") {
    options.robust_loss = RobustLoss::kNone;
  } else if (args.robust == "huber") {
    options.robust_loss = RobustLoss::kHuber;
    options.robust_threshold = 1.345;
  } else {
    options.robust_loss = RobustLoss::kCauchy;
  }
  options.weighting.model =
      args.weighting == "elevation" ? WeightingModel::kElevation : WeightingModel::kCn0Elevation;
  if (!options.is_valid(&error)) {
    std::fprintf(stderr, "canyon solve: invalid options: %s\n", error.c_str());
    return 2;
  }

  auto nav = load_nav_files(args.nav_paths);
  if (!nav) {
    std::fprintf(stderr, "canyon solve: %s\n", nav.error().message.c_str());
    return 1;
  }
  const EphemerisStore ephemerides(std::move(nav).value());

  auto obs_text = read_file(args.obs_path);
  if (!obs_text) {
    std::fprintf(stderr, "canyon solve: %s\n", obs_text.error().message.c_str());
    return 1;
  }
  auto reader = RinexObsReader::open(*obs_text, args.obs_path);
  if (!reader) {
    std::fprintf(stderr, "canyon solve: %s\n", reader.error().message.c_str());
    return 1;
  }

  std::unique_ptr<EstimatorStage> stage;
  if (args.mode == "wls") {
    auto wls = std::make_unique<WlsStage>(options);
    if (reader->header().approx_pos_m.norm() > 6.0e6) {
      wls->set_initial_position(reader->header().approx_pos_m);
    }
    stage = std::move(wls);
  } else {
    std::fprintf(stderr, "canyon solve: --mode %s is not available (modes: wls)\n",
                 args.mode.c_str());
    return 2;
  }

  std::ofstream pos_out(args.out_path, std::ios::binary);
  if (!pos_out) {
    std::fprintf(stderr, "canyon solve: cannot write %s\n", args.out_path.c_str());
    return 1;
  }
  std::ofstream nmea_out;
  if (!args.nmea_path.empty()) {
    nmea_out.open(args.nmea_path, std::ios::binary);
    if (!nmea_out) {
      std::fprintf(stderr, "canyon solve: cannot write %s\n", args.nmea_path.c_str());
      return 1;
    }
  }
  std::ofstream sat_out;
  if (!args.sat_log_path.empty()) {
    sat_out.open(args.sat_log_path, std::ios::binary);
    if (!sat_out) {
      std::fprintf(stderr, "canyon solve: cannot write %s\n", args.sat_log_path.c_str());
      return 1;
    }
    sat_out << sat_log_header();
  }

  // The .pos header names the observation span, so read every epoch first (the whole file is in
  // memory anyway), then solve.
  std::vector<ObsEpoch> epochs;
  for (;;) {
    ObsEpoch epoch;
    auto more = reader->next(&epoch);
    if (!more) {
      std::fprintf(stderr, "canyon solve: %s\n", more.error().message.c_str());
      return 1;
    }
    if (!*more) break;
    epochs.push_back(std::move(epoch));
  }
  for (const auto& w : reader->warnings())
    std::fprintf(stderr, "canyon solve: warning: %s\n", w.c_str());

  PosHeader header;
  header.inp_files.push_back(args.obs_path);
  for (const auto& n : args.nav_paths) header.inp_files.push_back(n);
  if (!epochs.empty()) {
    header.obs_start = epochs.front().t;
    header.obs_end = epochs.back().t;
  }
  PosProcessingInfo info;
  info.elev_mask_deg = args.elev_mask_deg;
  for (char c : args.systems) {
    if (auto sys = constellation_from_letter(c)) info.navi_sys.push_back(*sys);
  }
  header.options = info;
  const PosWriteOptions pos_options;
  pos_out << format_pos_header(header, pos_options);

  ProgressBar progress("solve", epochs.size());
  PositionSolution sol;
  std::size_t n_ok = 0;
  std::size_t n_fail = 0;
  std::array<std::size_t, 8> fail_by_status{};
  for (std::size_t i = 0; i < epochs.size(); ++i) {
    EpochContext ctx;
    ctx.rover = &epochs[i];
    ctx.ephemerides = &ephemerides;
    stage->process(ctx, &sol);
    if (sol.status == SolutionStatus::kOk) {
      ++n_ok;
      pos_out << format_pos_line(sol, PosQuality::kSingle, pos_options);
      if (nmea_out.is_open()) nmea_out << format_nmea_epoch(sol);
    } else {
      ++n_fail;
      ++fail_by_status[static_cast<std::size_t>(sol.status)];
    }
    if (sat_out.is_open()) sat_out << format_sat_log_rows(epochs[i].t, sol);
    progress.update(i + 1);
  }
  progress.finish();
  if (!args.quiet) {
    std::fprintf(stderr, "canyon solve: %zu epochs, %zu solved (%.1f %%)", epochs.size(), n_ok,
                 epochs.empty() ? 0.0 : 100.0 * static_cast<double>(n_ok) / epochs.size());
    for (std::size_t s = 1; s < fail_by_status.size(); ++s) {
      if (fail_by_status[s] == 0) continue;
      std::fprintf(stderr, ", %zu %s", fail_by_status[s],
                   std::string(to_string(static_cast<SolutionStatus>(s))).c_str());
    }
    std::fprintf(stderr, "\n");
  }
  return 0;
}

}  // namespace

void add_solve_command(CLI::App& app) {
  auto args = std::make_shared<SolveArgs>();
  CLI::App* cmd = app.add_subcommand("solve", "Solve RINEX observations epoch by epoch");
  cmd->add_option("--obs", args->obs_path, "Rover RINEX observation file (.gz accepted)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--nav", args->nav_paths, "Broadcast navigation file(s), any system mix")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--systems", args->systems, "Constellations to use, letters of GRECJ")
      ->capture_default_str();
  cmd->add_option("--mode", args->mode, "Estimator: wls")->capture_default_str();
  cmd->add_option("--out", args->out_path, "Output solution, RTKLIB .pos format")->required();
  cmd->add_option("--nmea", args->nmea_path, "Also write NMEA GGA/RMC/GSA/GST");
  cmd->add_option("--sat-log", args->sat_log_path, "Per-satellite CSV log, one row per sat/epoch");
  cmd->add_option("--elev-mask", args->elev_mask_deg, "Elevation mask in degrees")
      ->check(CLI::Range(0.0, 60.0))
      ->capture_default_str();
  cmd->add_option("--robust", args->robust, "M-estimator: none, huber, cauchy")
      ->check(CLI::IsMember({"none", "huber", "cauchy"}))
      ->capture_default_str();
  cmd->add_option("--weighting", args->weighting, "Weight model: cn0 (seed A Eq. 12), elevation")
      ->check(CLI::IsMember({"cn0", "elevation"}))
      ->capture_default_str();
  cmd->add_flag("!--no-fde", args->fde, "Disable residual fault detection and exclusion");
  cmd->add_flag("--quiet", args->quiet, "No summary on stderr");
  cmd->callback([args] {
    const int rc = run_solve(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
