// canyon-listen: the `canyon listen` command as its own program, so that only it loads Cyclone DDS.
#include <CLI/CLI.hpp>

#include "tools/canyon/listen_cmd.h"

int main(int argc, char** argv) {
  CLI::App app{"canyon listen - canyond's DDS topics as JSON lines"};
  app.require_subcommand(1);
  canyon::add_listen_command(app);
  CLI11_PARSE(app, argc, argv);
  return 0;
}
