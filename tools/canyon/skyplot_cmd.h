// `canyon skyplot`: the seed's Fig. 6 from one LiDAR scan (PCD or pcap) and broadcast nav.
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

// Registers the "skyplot" subcommand on the application.
void add_skyplot_command(CLI::App& app);

}  // namespace canyon
