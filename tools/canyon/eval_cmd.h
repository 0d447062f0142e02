// `canyon eval`: accuracy and availability of .pos solutions against a ground truth.
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

// Registers the "eval" subcommand on the application.
void add_eval_command(CLI::App& app);

}  // namespace canyon
