// canyon: the multi-command tool (solve, eval, ...).
#include <CLI/CLI.hpp>

int main(int argc, char** argv) {
  CLI::App app{"canyon - LiDAR/vision-aided GNSS positioning tools"};
  app.require_subcommand(1);
  CLI11_PARSE(app, argc, argv);
  return 0;
}
