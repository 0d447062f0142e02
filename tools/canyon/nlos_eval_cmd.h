// `canyon nlos-eval`: LiDAR NLOS classification of sat logs scored against simulator labels.
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

// Registers the "nlos-eval" subcommand on the application.
void add_nlos_eval_command(CLI::App& app);

}  // namespace canyon
