// `canyon sim-vs-real`: a simulated rover file (`canyon sim --scene --gnss`) against the real one
// of the same epochs, by the model's class of each satellite (tools/lib/sim_vs_real.h).
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

// Registers the "sim-vs-real" subcommand on the application.
void add_sim_vs_real_command(CLI::App& app);

}  // namespace canyon
