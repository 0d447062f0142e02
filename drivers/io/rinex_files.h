// Loading RINEX navigation files from disk into one NavData (gzip accepted).
#pragma once

#include <string>
#include <vector>

#include "core/common/result.h"
#include "core/gnss/types.h"

namespace canyon {

// Reads and merges every file; the first unreadable one is an Error naming file and line.
Result<NavData> load_nav_files(const std::vector<std::string>& paths);

}  // namespace canyon
