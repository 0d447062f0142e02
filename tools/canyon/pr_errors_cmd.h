// `canyon pr-errors`: every pseudorange's error against the ground truth, by line-of-sight class
// and elevation, and the Gaussian overbounds of those errors (the integrity error model's data).
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

// Registers the "pr-errors" subcommand on the application.
void add_pr_errors_command(CLI::App& app);

}  // namespace canyon
