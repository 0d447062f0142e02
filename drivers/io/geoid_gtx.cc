// GTX geoid grid reader (NOAA VDatum / PROJ format).
#include "drivers/io/geoid_gtx.h"

#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>

namespace canyon {
namespace {

constexpr std::size_t kHeaderBytes = 4 * 8 + 2 * 4;

template <typename U>
U load_be(const char* p) {
  U v = 0;
  for (std::size_t i = 0; i < sizeof(U); ++i) {
    v = static_cast<U>((v << 8) | static_cast<U>(static_cast<unsigned char>(p[i])));
  }
  return v;
}

double be_double(const char* p) { return std::bit_cast<double>(load_be<std::uint64_t>(p)); }
float be_float(const char* p) { return std::bit_cast<float>(load_be<std::uint32_t>(p)); }
std::int32_t be_int32(const char* p) {
  return std::bit_cast<std::int32_t>(load_be<std::uint32_t>(p));
}

}  // namespace

Result<GeoidModel> load_gtx_geoid(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{path + ": cannot open: " + std::strerror(errno)};
  std::ostringstream buf;
  buf << in.rdbuf();
  if (in.bad()) return Error{path + ": read error"};
  const std::string bytes = buf.str();
  if (bytes.size() < kHeaderBytes) {
    return Error{path + ": " + std::to_string(bytes.size()) +
                 " bytes, shorter than a GTX header (40 bytes)"};
  }
  GeoidModel m;
  m.path = path;
  m.lat0_deg = be_double(bytes.data());
  m.lon0_deg = be_double(bytes.data() + 8);
  m.dlat_deg = be_double(bytes.data() + 16);
  m.dlon_deg = be_double(bytes.data() + 24);
  const std::int32_t rows = be_int32(bytes.data() + 32);
  const std::int32_t cols = be_int32(bytes.data() + 36);
  if (rows < 2 || cols < 2 || rows > 100000 || cols > 100000) {
    return Error{path + ": GTX header: " + std::to_string(rows) + " x " + std::to_string(cols) +
                 " nodes, not a grid (2..100000 each)"};
  }
  const std::size_t count = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
  if (bytes.size() != kHeaderBytes + 4 * count) {
    return Error{path + ": " + std::to_string(bytes.size()) + " bytes; the GTX header's " +
                 std::to_string(rows) + " x " + std::to_string(cols) + " grid needs " +
                 std::to_string(kHeaderBytes + 4 * count)};
  }
  m.rows = rows;
  m.cols = cols;
  m.n_m.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    const float v = be_float(bytes.data() + kHeaderBytes + 4 * i);
    if (!std::isfinite(v)) {
      return Error{path + ": node " + std::to_string(i / cols) + "," + std::to_string(i % cols) +
                   " is not a finite number"};
    }
    m.n_m[i] = v;
  }
  if (!m.grid().valid()) {
    std::ostringstream what;
    what << path << ": GTX header: origin (" << m.lat0_deg << ", " << m.lon0_deg
         << ") deg, spacing (" << m.dlat_deg << ", " << m.dlon_deg << ") deg, " << rows << " x "
         << cols << " nodes is not a grid within latitudes [-90, 90] and 360 deg of longitude";
    return Error{what.str()};
  }
  return m;
}

}  // namespace canyon
