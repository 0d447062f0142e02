// `canyon solve`: RINEX observations + broadcast navigation -> RTKLIB .pos, NMEA, satellite log.
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

void add_solve_command(CLI::App& app);

}  // namespace canyon
