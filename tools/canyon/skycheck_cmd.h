// `canyon skycheck`: the real static sky-camera check (tools/lib/sky_check.h) on one still
// image of the sky, a real receiver's observations and an optional building model.
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

// Registers the "skycheck" subcommand on the application.
void add_skycheck_command(CLI::App& app);

}  // namespace canyon
