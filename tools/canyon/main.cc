// canyon: the multi-command tool (solve, eval, ...).
#include <CLI/CLI.hpp>

#include "tools/canyon/candump_cmd.h"
#include "tools/canyon/decode_cmd.h"
#include "tools/canyon/eval_cmd.h"
#include "tools/canyon/listen_cmd.h"
#include "tools/canyon/nlos_eval_cmd.h"
#include "tools/canyon/sim_cmd.h"
#include "tools/canyon/skyplot_cmd.h"
#include "tools/canyon/solve_cmd.h"

int main(int argc, char** argv) {
  CLI::App app{"canyon - LiDAR/vision-aided GNSS positioning for urban canyons"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "canyon 0.1.0");
  canyon::add_solve_command(app);
  canyon::add_eval_command(app);
  canyon::add_sim_command(app);
  canyon::add_decode_command(app);
  canyon::add_listen_command(app);
  canyon::add_candump_command(app);
  canyon::add_skyplot_command(app);
  canyon::add_nlos_eval_command(app);
  CLI11_PARSE(app, argc, argv);
  return 0;
}
