// `canyon listen`: subscribes to canyond's DDS topics and prints each sample as a JSON line.
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

// Registers the "listen" subcommand on the application.
void add_listen_command(CLI::App& app);

}  // namespace canyon
