// Reads a whole file into memory, transparently inflating gzip (.gz) content.
#pragma once

#include <string>

#include "core/common/result.h"

namespace canyon {

// The file's bytes; gzip content (magic 1f 8b) is decompressed whatever the file name.
Result<std::string> read_file(const std::string& path);

}  // namespace canyon
