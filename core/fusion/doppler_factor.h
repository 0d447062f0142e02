// The Doppler factor of the fusion window (seed B Eq. 20-21, signs derived here): one rover
// satellite's Doppler against the antenna velocity and the receiver clock drift.
//
// The carrier phase (metres) grows with rho + c (b - dts) (+ atmosphere, slow), and RINEX
// Doppler is the negative rate of the phase in cycles: D = -(d rho/dt + c db/dt - c ddts/dt) /
// lambda. rho is the range plus Sagnac (geo::geometric_range), so its rate is e . (v_s - v_r)
// with e the unit vector receiver -> satellite, plus omega_e / c (vx_s y_r + x_s vy_r - vy_s x_r
// - y_s vx_r) (geo::geometric_range_rate). The residual in m/s,
//   r = d rho/dt + d - c ddts/dt + lambda D,
// d = c db/dt the clock drift state (m/s, one block per GNSS epoch), the receiver velocity
// v_r = R_enu_to_ecef Rz(yaw) (v + R (w x l)) (gnss_link.h: Eq. 20's lever-arm term, here with
// the IMU-propagated velocity of the epoch). Eq. 20 prints e . (v_s - v_r) with a plus on the
// satellite clock and a minus on the Doppler; with RINEX's sign the measured term enters with a
// plus and the satellite drift with a minus.
//
// Parameter blocks: pose (7), motion (9), link (4), clock drift (1); one factor per epoch.
#pragma once

#include <ceres/dynamic_autodiff_cost_function.h>

#include <Eigen/Core>
#include <utility>
#include <vector>

#include "core/fusion/gnss_link.h"
#include "core/gnss/constants.h"
#include "core/gnss/types.h"

namespace canyon::fusion {

struct DopplerObs {
  SatId sat;
  Eigen::Vector3d sat_pos_ecef_m = Eigen::Vector3d::Zero();  // at the transmit time
  Eigen::Vector3d sat_vel_ecef_m_s = Eigen::Vector3d::Zero();
  double sat_clock_drift_s_s = 0.0;
  double wavelength_m = 0.0;
  double doppler_hz = 0.0;  // RINEX sign: positive when approaching
  double sigma_m_s = 0.1;   // of lambda D
};

// One factor per epoch, a residual per satellite: the antenna's state is computed once.
class DopplerFactor {
 public:
  DopplerFactor(const EpochLink& link, std::vector<DopplerObs> obs)
      : link_(link), obs_(std::move(obs)) {}

  template <typename T>
  bool operator()(const T* const* x, T* residual) const {
    Eigen::Matrix<T, 3, 1> p, v;
    antenna_ecef<T>(link_, x[0], x[1], x[2], &p, &v);
    for (std::size_t i = 0; i < obs_.size(); ++i) {
      const DopplerObs& o = obs_[i];
      const T rate = geo::geometric_range_rate<T>(o.sat_pos_ecef_m, o.sat_vel_ecef_m_s, p, v);
      residual[i] = (rate + x[3][0] +
                     static_cast<T>(o.wavelength_m * o.doppler_hz -
                                    kSpeedOfLight_m_s * o.sat_clock_drift_s_s)) /
                    static_cast<T>(o.sigma_m_s);
    }
    return true;
  }

  // Parameter blocks: pose (7), motion (9), link (4), clock drift (1).
  static ceres::CostFunction* create(const EpochLink& link, std::vector<DopplerObs> obs) {
    const int n = static_cast<int>(obs.size());
    auto* c = new ceres::DynamicAutoDiffCostFunction<DopplerFactor, 4>(
        new DopplerFactor(link, std::move(obs)));
    c->AddParameterBlock(7);
    c->AddParameterBlock(9);
    c->AddParameterBlock(kLinkSize);
    c->AddParameterBlock(1);
    c->SetNumResiduals(n);
    return c;
  }

 private:
  EpochLink link_;
  std::vector<DopplerObs> obs_;
};

}  // namespace canyon::fusion
