// Hand-written encoder for canyon.dbc's layout. The DBC parser (can_dbc.cc) decodes the same
// frames generically from the file, so the two are checked against each other in the tests.
#include "daemon/can_frames.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/geo/geodesy.h"

namespace canyon {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

// Little-endian (DBC "@1") signal of `len` bits at `start`; raw is already in range.
void put_intel(std::array<std::uint8_t, 64>& data, int start, int len, std::uint64_t raw) {
  for (int i = 0; i < len; ++i) {
    const int bit = start + i;
    if ((raw >> i) & 1u) {
      data[bit / 8] |= static_cast<std::uint8_t>(1u << (bit % 8));
    } else {
      data[bit / 8] &= static_cast<std::uint8_t>(~(1u << (bit % 8)));
    }
  }
}

// Physical -> raw with the DBC's factor and range: round to the resolution, saturate.
std::uint64_t raw_unsigned(double phys, double factor, double min, double max) {
  const double v = std::clamp(std::isfinite(phys) ? phys : 0.0, min, max);
  return static_cast<std::uint64_t>(std::llround(v / factor));
}
std::uint64_t raw_signed(double phys, double factor, double min, double max, int len) {
  const double v = std::clamp(std::isfinite(phys) ? phys : 0.0, min, max);
  const std::int64_t r = std::llround(v / factor);
  const std::uint64_t mask = len >= 64 ? ~0ull : ((1ull << len) - 1);
  return static_cast<std::uint64_t>(r) & mask;
}

CanFrame frame(std::uint32_t id, bool extended, bool fd) {
  CanFrame f;
  f.id = id;
  f.extended = extended;
  f.fd = fd;
  f.len = 8;
  return f;
}

double finite_or_zero(double v) { return std::isfinite(v) ? v : 0.0; }

}  // namespace

bool valid_can_fd_length(int len) {
  return (len >= 0 && len <= 8) || len == 12 || len == 16 || len == 20 || len == 24 || len == 32 ||
         len == 48 || len == 64;
}

CanSolution to_can_solution(const PositionSolution& sol, const OutputMeta& meta,
                            int alive_counter) {
  CanSolution c;
  c.mode = meta.mode;
  c.predicted = meta.predicted;
  c.solution_status = static_cast<int>(sol.status);
  c.sats_used = sol.n_used;
  c.sats_tracked = meta.sats_tracked;
  c.gps_week = sol.t.week();
  c.tow_s = finite_or_zero(sol.t.tow_s());
  c.alive_counter = alive_counter & 0xF;
  c.integrity_status = static_cast<int>(meta.integrity.status);
  c.pl_method = static_cast<int>(meta.integrity.method);
  c.protection_valid = meta.integrity.status != IntegrityStatus::kUnavailable &&
                       std::isfinite(meta.integrity.hpl_m) && std::isfinite(meta.integrity.vpl_m);
  if (c.protection_valid) {
    c.hpl_m = meta.integrity.hpl_m;
    c.vpl_m = meta.integrity.vpl_m;
  }
  const bool fix =
      sol.status == SolutionStatus::kOk && sol.ecef_m.allFinite() && sol.ecef_m.norm() > 1.0;
  if (!fix) return c;
  c.fix_type = meta.predicted ? 5 : fix_type_code(published_quality(sol));
  c.position_valid = true;
  const Eigen::Vector3d llh = geo::ecef_to_llh(sol.ecef_m);
  c.lat_deg = llh[0] * kRadToDeg;
  c.lon_deg = llh[1] * kRadToDeg;
  c.height_m = llh[2];
  c.hdop = finite_or_zero(sol.hdop);
  if (sol.cov_enu_m2.allFinite()) {
    c.sigma_east_m = std::sqrt(std::max(0.0, sol.cov_enu_m2(0, 0)));
    c.sigma_north_m = std::sqrt(std::max(0.0, sol.cov_enu_m2(1, 1)));
    c.sigma_up_m = std::sqrt(std::max(0.0, sol.cov_enu_m2(2, 2)));
  }
  if (sol.has_velocity && sol.vel_ecef_m_s.allFinite()) {
    const Eigen::Matrix3d r = geo::ecef_to_enu_rotation(llh[0], llh[1]);
    const Eigen::Vector3d v = r * sol.vel_ecef_m_s;
    c.velocity_valid = true;
    c.vel_east_m_s = v[0];
    c.vel_north_m_s = v[1];
    c.vel_up_m_s = v[2];
    const double speed = std::hypot(v[0], v[1]);
    if (speed >= kMinHeadingSpeed_m_s) {
      c.heading_valid = true;
      double h = std::atan2(v[0], v[1]) * kRadToDeg;
      if (h < 0) h += 360.0;
      c.heading_deg = h;
    }
    if (sol.vel_cov_ecef_m2_s2.allFinite()) {
      const Eigen::Matrix3d cv = r * sol.vel_cov_ecef_m2_s2 * r.transpose();
      c.sigma_speed_m_s = std::sqrt(std::max(0.0, cv(0, 0) + cv(1, 1)));
    }
  }
  return c;
}

std::array<CanFrame, 6> encode_can_frames(const CanSolution& s, const CanFrameIds& ids, bool fd) {
  std::array<CanFrame, 6> f{
      frame(ids.position, ids.extended, fd), frame(ids.altitude, ids.extended, fd),
      frame(ids.velocity, ids.extended, fd), frame(ids.accuracy, ids.extended, fd),
      frame(ids.status, ids.extended, fd),   frame(ids.integrity, ids.extended, fd)};
  // CANYON_Position
  put_intel(f[0].data, 0, 32, raw_signed(s.lat_deg, 1e-7, -90, 90, 32));
  put_intel(f[0].data, 32, 32, raw_signed(s.lon_deg, 1e-7, -180, 180, 32));
  // CANYON_AltitudeTime
  put_intel(f[1].data, 0, 32, raw_signed(s.height_m, 0.001, -1000, 20000, 32));
  put_intel(f[1].data, 32, 30, raw_unsigned(s.tow_s, 0.001, 0, 604799.999));
  // CANYON_Velocity
  put_intel(f[2].data, 0, 16, raw_signed(s.vel_east_m_s, 0.01, -327.68, 327.67, 16));
  put_intel(f[2].data, 16, 16, raw_signed(s.vel_north_m_s, 0.01, -327.68, 327.67, 16));
  put_intel(f[2].data, 32, 16, raw_signed(s.vel_up_m_s, 0.01, -327.68, 327.67, 16));
  // 359.996 would round to 360.00, outside the range: the clamp keeps it at 359.99.
  put_intel(f[2].data, 48, 16, raw_unsigned(s.heading_deg, 0.01, 0, 359.99));
  // CANYON_Accuracy
  put_intel(f[3].data, 0, 16, raw_unsigned(s.sigma_east_m, 0.01, 0, 655.35));
  put_intel(f[3].data, 16, 16, raw_unsigned(s.sigma_north_m, 0.01, 0, 655.35));
  put_intel(f[3].data, 32, 16, raw_unsigned(s.sigma_up_m, 0.01, 0, 655.35));
  put_intel(f[3].data, 48, 16, raw_unsigned(s.sigma_speed_m_s, 0.001, 0, 65.535));
  // CANYON_Status
  put_intel(f[4].data, 0, 4, raw_unsigned(s.fix_type, 1, 0, 15));
  put_intel(f[4].data, 4, 4, raw_unsigned(static_cast<double>(s.mode), 1, 0, 15));
  put_intel(f[4].data, 8, 8, raw_unsigned(s.solution_status, 1, 0, 255));
  put_intel(f[4].data, 16, 8, raw_unsigned(s.sats_used, 1, 0, 255));
  put_intel(f[4].data, 24, 8, raw_unsigned(s.sats_tracked, 1, 0, 255));
  put_intel(f[4].data, 32, 16, raw_unsigned(s.gps_week, 1, 0, 65535));
  put_intel(f[4].data, 48, 8, raw_unsigned(s.hdop, 0.1, 0, 25.5));
  put_intel(f[4].data, 56, 4, static_cast<std::uint64_t>(s.alive_counter & 0xF));
  put_intel(f[4].data, 60, 1, s.position_valid ? 1 : 0);
  put_intel(f[4].data, 61, 1, s.velocity_valid ? 1 : 0);
  put_intel(f[4].data, 62, 1, s.heading_valid ? 1 : 0);
  put_intel(f[4].data, 63, 1, s.predicted ? 1 : 0);
  // CANYON_Integrity
  put_intel(f[5].data, 0, 16, raw_unsigned(s.hpl_m, 0.01, 0, 655.35));
  put_intel(f[5].data, 16, 16, raw_unsigned(s.vpl_m, 0.01, 0, 655.35));
  put_intel(f[5].data, 32, 2, raw_unsigned(s.integrity_status, 1, 0, 3));
  put_intel(f[5].data, 34, 2, raw_unsigned(s.pl_method, 1, 0, 3));
  put_intel(f[5].data, 36, 1, s.protection_valid ? 1 : 0);
  return f;
}

}  // namespace canyon
