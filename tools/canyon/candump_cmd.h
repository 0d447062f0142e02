// `canyon candump-decode`: decodes `candump -L` logs with a DBC (canyon.dbc by default).
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

// Registers the "candump-decode" subcommand on the application.
void add_candump_command(CLI::App& app);

}  // namespace canyon
