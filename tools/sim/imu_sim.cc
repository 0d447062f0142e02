// AHRS simulation: trajectory -> specific force, rate, attitude with errors -> MTData2 stream.
#include "tools/sim/imu_sim.h"

#include <algorithm>
#include <cmath>

namespace canyon::sim {
namespace {

// Step for the central difference giving angular acceleration (lever-arm term): the trajectory
// is C1 in heading, so omega is continuous and a few ms resolve any turn onset.
constexpr double kAlphaStepS = 0.005;
// The MTi counts SampleTimeFine from power-on; the simulated one was switched on 60 s before
// the scenario starts, so the counter does not begin at a suspicious zero.
constexpr std::uint32_t kPowerOnTicks = 600'000;
constexpr std::int64_t kNsPerTick = 100'000;  // 10 kHz

std::int64_t floor_mod(std::int64_t a, std::int64_t b) {
  const std::int64_t m = a % b;
  return m < 0 ? m + b : m;
}

std::uint64_t splitmix(std::uint64_t* state) {
  std::uint64_t z = (*state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

Error out_of_range(const char* key, double v, const char* range) {
  return Error{std::string("imu.") + key + ": " + std::to_string(v) + " outside " + range};
}

}  // namespace

double ImuSimulator::normal() {
  // Marsaglia's polar method on SplitMix64: the same numbers with every standard library.
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  double u = 0.0, v = 0.0, s = 0.0;
  do {
    u = (static_cast<double>(splitmix(&rng_) >> 11) + 0.5) * (2.0 / 9007199254740992.0) - 1.0;
    v = (static_cast<double>(splitmix(&rng_) >> 11) + 0.5) * (2.0 / 9007199254740992.0) - 1.0;
    s = u * u + v * v;
  } while (s >= 1.0 || s == 0.0);
  const double f = std::sqrt(-2.0 * std::log(s) / s);
  spare_ = v * f;
  has_spare_ = true;
  return u * f;
}

ImuTruth imu_truth(const Trajectory& trajectory, const Mount& mount, double t_s) {
  const VehicleState s = trajectory.at(t_s);
  const Eigen::Matrix3d rb = s.body_to_enu.toRotationMatrix();
  const Eigen::Vector3d r = mount.imu_to_body.translation();
  return ImuTruth{rb * mount.imu_to_body.rotation(), s.pos_m + rb * r,
                  s.vel_m_s + rb * s.omega_body_rad_s.cross(r)};
}

Result<ImuSimulator> ImuSimulator::create(const Trajectory& trajectory, const Mount& mount,
                                          const ImuSimOptions& o) {
  if (!(o.rate_hz >= 1.0 && o.rate_hz <= 2000.0))
    return out_of_range("rate_hz", o.rate_hz, "[1, 2000] Hz");
  if (!(o.gyro_noise_rad_s >= 0.0 && o.gyro_noise_rad_s <= 1.0))
    return out_of_range("gyro_noise_rad_s", o.gyro_noise_rad_s, "[0, 1] rad/s");
  if (!(o.accel_noise_m_s2 >= 0.0 && o.accel_noise_m_s2 <= 10.0))
    return out_of_range("accel_noise_m_s2", o.accel_noise_m_s2, "[0, 10] m/s^2");
  if (!(o.gyro_bias_rad_s >= 0.0 && o.gyro_bias_rad_s <= 1.0))
    return out_of_range("gyro_bias_rad_s", o.gyro_bias_rad_s, "[0, 1] rad/s");
  if (!(o.accel_bias_m_s2 >= 0.0 && o.accel_bias_m_s2 <= 10.0))
    return out_of_range("accel_bias_m_s2", o.accel_bias_m_s2, "[0, 10] m/s^2");
  if (!(o.roll_pitch_sigma_rad >= 0.0 && o.roll_pitch_sigma_rad <= 0.2))
    return out_of_range("roll_pitch_sigma_rad", o.roll_pitch_sigma_rad, "[0, 0.2] rad");
  if (!(o.roll_pitch_correlation_s > 0.0 && o.roll_pitch_correlation_s <= 1e5))
    return out_of_range("roll_pitch_correlation_s", o.roll_pitch_correlation_s, "(0, 1e5] s");
  if (!(o.heading_drift_rad_per_s >= 0.0 && o.heading_drift_rad_per_s <= 0.01))
    return out_of_range("heading_drift_rad_per_s", o.heading_drift_rad_per_s, "[0, 0.01] rad/s");
  if (!(o.heading_random_walk_rad_per_sqrt_s >= 0.0 && o.heading_random_walk_rad_per_sqrt_s <= 0.1))
    return out_of_range("heading_random_walk_rad_per_sqrt_s", o.heading_random_walk_rad_per_sqrt_s,
                        "[0, 0.1] rad/sqrt(s)");
  if (!(o.gravity_m_s2 >= 9.7 && o.gravity_m_s2 <= 9.9))
    return out_of_range("gravity_m_s2", o.gravity_m_s2, "[9.7, 9.9] m/s^2");
  const double duration_s = trajectory.duration_s();
  if (!(duration_s >= 0.0) || !std::isfinite(duration_s)) {
    return Error{"imu: trajectory has no duration"};
  }

  ImuSimulator sim;
  sim.trajectory_ = &trajectory;
  sim.mount_ = mount;
  sim.options_ = o;
  sim.sample_count_ = static_cast<std::int64_t>(std::floor(duration_s * o.rate_hz + 1e-9)) + 1;
  sim.rng_ = o.seed;
  auto sign = [&sim]() { return (splitmix(&sim.rng_) & 1) != 0 ? 1.0 : -1.0; };
  for (int i = 0; i < 3; ++i) {
    sim.gyro_bias_[i] = sign() * o.gyro_bias_rad_s;
    sim.accel_bias_[i] = sign() * o.accel_bias_m_s2;
  }
  sim.drift_rad_s_ = sign() * o.heading_drift_rad_per_s;
  // The filter has converged at switch-on: start in the error's stationary distribution.
  sim.tilt_east_rad_ = o.roll_pitch_sigma_rad * sim.normal();
  sim.tilt_north_rad_ = o.roll_pitch_sigma_rad * sim.normal();
  return sim;
}

bool ImuSimulator::next(ImuMeasurement* out) {
  if (k_ >= sample_count_) return false;
  const ImuSimOptions& o = options_;
  const double period_s = 1.0 / o.rate_hz;
  if (k_ > 0) {
    const double phi = std::exp(-period_s / o.roll_pitch_correlation_s);
    const double q = o.roll_pitch_sigma_rad * std::sqrt(1.0 - phi * phi);
    tilt_east_rad_ = phi * tilt_east_rad_ + q * normal();
    tilt_north_rad_ = phi * tilt_north_rad_ + q * normal();
    heading_walk_rad_ += o.heading_random_walk_rad_per_sqrt_s * std::sqrt(period_s) * normal();
  }
  const auto t_ns =
      static_cast<std::int64_t>(std::llround(static_cast<double>(k_) * 1e9 / o.rate_hz));
  const double duration_s = trajectory_->duration_s();
  const double t_s = std::min(static_cast<double>(t_ns) * 1e-9, duration_s);

  const VehicleState s = trajectory_->at(t_s);
  const Eigen::Matrix3d r_wb = s.body_to_enu.toRotationMatrix();
  const Eigen::Matrix3d r_bi = mount_.imu_to_body.linear();
  const Eigen::Vector3d lever_b = mount_.imu_to_body.translation();
  const Eigen::Matrix3d r_wi = r_wb * r_bi;
  // Angular acceleration by central difference (one-sided at the ends).
  const double ta = std::max(0.0, t_s - kAlphaStepS);
  const double tb = std::min(duration_s, t_s + kAlphaStepS);
  Eigen::Vector3d alpha_b = Eigen::Vector3d::Zero();
  if (tb > ta) {
    alpha_b =
        (trajectory_->at(tb).omega_body_rad_s - trajectory_->at(ta).omega_body_rad_s) / (tb - ta);
  }
  const Eigen::Vector3d& w_b = s.omega_body_rad_s;
  const Eigen::Vector3d a_imu_w =
      s.accel_m_s2 + r_wb * (alpha_b.cross(lever_b) + w_b.cross(w_b.cross(lever_b)));
  const Eigen::Vector3d up(0.0, 0.0, o.gravity_m_s2);

  out->t_ns = t_ns;
  out->time = GnssTime{o.t0.ns + t_ns};
  out->true_accel_m_s2 = r_wi.transpose() * (a_imu_w + up);
  out->true_gyro_rad_s = r_bi.transpose() * w_b;
  for (int i = 0; i < 3; ++i) {
    out->accel_m_s2[i] = out->true_accel_m_s2[i] + accel_bias_[i] + o.accel_noise_m_s2 * normal();
    out->gyro_rad_s[i] = out->true_gyro_rad_s[i] + gyro_bias_[i] + o.gyro_noise_rad_s * normal();
  }
  out->true_enu_from_sensor = Eigen::Quaterniond(r_wi).normalized();
  const double heading_err = drift_rad_s_ * t_s + heading_walk_rad_;
  out->attitude_error_rad = Eigen::Vector3d(tilt_east_rad_, tilt_north_rad_, heading_err);
  const Eigen::Quaterniond err = Eigen::AngleAxisd(heading_err, Eigen::Vector3d::UnitZ()) *
                                 Eigen::AngleAxisd(tilt_north_rad_, Eigen::Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(tilt_east_rad_, Eigen::Vector3d::UnitX());
  Eigen::Quaterniond q = (err * out->true_enu_from_sensor).normalized();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();  // one of the two signs, always the same one
  out->enu_from_sensor = q;

  MtData2Sample& w = out->wire;
  w.packet_counter = static_cast<std::uint16_t>(k_ & 0xFFFF);
  w.sample_time_fine = static_cast<std::uint32_t>(
      (static_cast<std::uint64_t>(kPowerOnTicks) + static_cast<std::uint64_t>(t_ns / kNsPerTick)) &
      0xFFFFFFFFULL);
  const std::int64_t utc_ns = gpst_to_utc_ns(out->time);
  const std::int64_t frac_ns = floor_mod(utc_ns, kNsPerSecond);
  const CalendarTime cal = to_calendar(GnssTime{out->time.ns - frac_ns}, TimeSystem::kUtc);
  w.utc_ns = static_cast<std::uint32_t>(frac_ns);
  w.utc_year = static_cast<std::uint16_t>(cal.year);
  w.utc_month = static_cast<std::uint8_t>(cal.month);
  w.utc_day = static_cast<std::uint8_t>(cal.day);
  w.utc_hour = static_cast<std::uint8_t>(cal.hour);
  w.utc_minute = static_cast<std::uint8_t>(cal.minute);
  w.utc_second = static_cast<std::uint8_t>(std::lround(std::floor(cal.second + 1e-6)));
  w.utc_flags = 0x07;  // date valid, time of day valid, fully resolved (GNSS-synchronised MTi)
  w.quaternion = {static_cast<float>(q.w()), static_cast<float>(q.x()), static_cast<float>(q.y()),
                  static_cast<float>(q.z())};
  for (int i = 0; i < 3; ++i) {
    w.acceleration_m_s2[static_cast<std::size_t>(i)] = static_cast<float>(out->accel_m_s2[i]);
    w.rate_of_turn_rad_s[static_cast<std::size_t>(i)] = static_cast<float>(out->gyro_rad_s[i]);
  }
  ++k_;
  return true;
}

Result<std::int64_t> write_imu_xbus(const Trajectory& trajectory, const Mount& mount,
                                    const ImuSimOptions& options, const std::string& path) {
  auto sim = ImuSimulator::create(trajectory, mount, options);
  if (!sim.ok()) return sim.error();
  XbusWriter writer;
  if (auto r = writer.open(path); !r.ok()) return r.error();
  ImuMeasurement m;
  while (sim->next(&m)) {
    if (auto r = writer.write(m.wire); !r.ok()) return r.error();
  }
  if (auto r = writer.close(); !r.ok()) return r.error();
  return writer.messages();
}

}  // namespace canyon::sim
