// The files and devices a canyond configuration names, and `--check-config`'s checks of them.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "config/canyond_config.h"

namespace canyon {

// What canyond does with a path, which decides what is checked.
enum class PathUse {
  kInputFile,   // read at start-up: exists, a regular file, readable
  kSecretFile,  // as kInputFile, and not readable by others (a password)
  kDevice,      // a serial / video device opened read-write
  kOutputFile,  // created or appended: its folder exists and is writable
};

// One path in use by the configuration (disabled sources and outputs name none).
struct ConfigPath {
  std::string key;  // full key path, e.g. sources.rtcm3.password_file
  std::string value;
  PathUse use = PathUse::kInputFile;
};

// Every path the configuration will open, in document order.
std::vector<ConfigPath> config_paths(const DaemonConfig& config);

// A finding of check_config_paths(): an error makes --check-config fail; a warning is printed
// and the check still passes.
struct PathFinding {
  bool error = true;
  // "<origin>:<line>:<column>: <key>: '<value>' <what is wrong>" (line and column of the value
  // when the file spells the key; a default value has only the origin), as the loader's errors.
  std::string message;
};

// Checks each config_paths() entry from this process's point of view (run it as the service
// user to see what canyond will see):
// - input files: exist, are regular files (or FIFOs / character devices for streams), and open
//   for reading;
// - secrets: as input files, and an error when world-readable, a warning when group-readable
//   (the documented mode is 0600, owner the canyon user);
// - devices: a missing device is a warning (a USB receiver may be unplugged while the
//   configuration is checked; canyond fails at start-up without it); a path that exists but is
//   not a character device, or is not readable and writable, is an error;
// - output files: the folder exists and is writable; an existing file must be writable and not
//   a directory.
// yaml_text is the configuration's text, used only to find the line of each key.
std::vector<PathFinding> check_config_paths(const DaemonConfig& config, std::string_view yaml_text,
                                            std::string_view origin);

}  // namespace canyon
