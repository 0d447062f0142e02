// RINEX navigation file loading shared by `canyon solve` and `canyond`.
#include "drivers/io/rinex_files.h"

#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"

namespace canyon {

Result<NavData> load_nav_files(const std::vector<std::string>& paths) {
  NavData nav;
  for (const auto& path : paths) {
    auto text = read_file(path);
    if (!text) return text.error();
    auto parsed = parse_rinex_nav(*text, path);
    if (!parsed) return parsed.error();
    merge_nav(&nav, *parsed);
  }
  return nav;
}

}  // namespace canyon
