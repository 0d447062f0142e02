// `canyon skyseg`: the sky mask of one fisheye image (U-net through OpenCV dnn, or Otsu-blue).
#pragma once

#include <CLI/CLI.hpp>

namespace canyon {

// Registers the "skyseg" subcommand on the application.
void add_skyseg_command(CLI::App& app);

}  // namespace canyon
