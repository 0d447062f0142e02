// canyon: the multi-command tool (solve, eval, ...).
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "tools/canyon/candump_cmd.h"
#include "tools/canyon/decode_cmd.h"
#include "tools/canyon/eval_cmd.h"
#include "tools/canyon/nlos_eval_cmd.h"
#include "tools/canyon/pr_errors_cmd.h"
#include "tools/canyon/sim_cmd.h"
#include "tools/canyon/sim_vs_real_cmd.h"
#include "tools/canyon/skycheck_cmd.h"
#include "tools/canyon/skyplot_cmd.h"
#include "tools/canyon/skyseg_cmd.h"
#include "tools/canyon/solve_cmd.h"

namespace {

// `canyon listen ...` is `canyon-listen listen ...` from this program's directory (the build's
// bin/ or the install's bin/): only that program links Cyclone DDS.
int run_listen(int argc, char** argv) {
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  const std::string program =
      (ec ? std::filesystem::path(argv[0]) : self).parent_path() / "canyon-listen";
  std::vector<char*> args{const_cast<char*>(program.c_str())};
  for (int i = 1; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  execv(program.c_str(), args.data());
  std::fprintf(stderr, "canyon listen: cannot run %s: %s\n", program.c_str(), std::strerror(errno));
  return 127;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && std::string_view(argv[1]) == "listen") return run_listen(argc, argv);
  CLI::App app{"canyon - LiDAR/vision-aided GNSS positioning for urban canyons"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "canyon 0.1.0");
  canyon::add_solve_command(app);
  canyon::add_eval_command(app);
  canyon::add_sim_command(app);
  canyon::add_decode_command(app);
  // Listed for --help; run_listen() takes the command before parsing.
  app.add_subcommand("listen", "print canyond's DDS topics as JSON lines (runs canyon-listen)")
      ->allow_extras();
  canyon::add_candump_command(app);
  canyon::add_skyplot_command(app);
  canyon::add_skyseg_command(app);
  canyon::add_skycheck_command(app);
  canyon::add_nlos_eval_command(app);
  canyon::add_pr_errors_command(app);
  canyon::add_sim_vs_real_command(app);
  CLI11_PARSE(app, argc, argv);
  return 0;
}
