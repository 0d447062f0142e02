// Seed B's GNSS-VI initialization (see the header).
#include "core/fusion/gnss_vi_init.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

#include "core/geo/geodesy.h"

namespace canyon::fusion {
namespace {

const ParamSpec<GnssViInitOptions> kGnssViInitParams[] = {
    {"cauchy_c", "1", 0.5, 100.0, &GnssViInitOptions::cauchy_c, false,
     "Cauchy scale of the whitened rows and the alignment residuals"},
    {"max_iterations", "1", 1.0, 100.0, &GnssViInitOptions::max_iterations, true,
     "Gauss-Newton / IRLS iterations"},
    {"ambiguity_prior_sigma_m", "m", 1.0, 1e6, &GnssViInitOptions::ambiguity_prior_sigma_m, false,
     "weak prior pinning the DD blocks' common SD ambiguity"},
    {"min_epochs", "1", 2.0, 1000.0, &GnssViInitOptions::min_epochs, true,
     "GNSS epochs the position set needs"},
};

double cauchy_weight(double z, double c) { return 1.0 / (1.0 + (z / c) * (z / c)); }

// The DD rows of one block at one epoch: residuals and the Jacobian on the epoch's position.
struct BlockRows {
  Eigen::VectorXd r;
  Eigen::MatrixXd j_pos;  // rows x 3
};

BlockRows block_rows(const DdBlock& b, const Eigen::Vector3d& p, const std::vector<double>& amb,
                     const std::vector<int>& amb_of_sat, int amb_of_ref) {
  const int n = static_cast<int>(b.sats.size());
  BlockRows out;
  out.r.resize(n);
  out.j_pos.resize(n, 3);
  auto sd = [&](const DdSignal& s, int a, Eigen::Vector3d* d_dp) {
    const Eigen::Vector3d los = s.sat_pos_ecef_m - p;
    *d_dp = -los.normalized();
    double r = geo::geometric_range_m(s.sat_pos_ecef_m, p) + s.rest_m - s.observed_m;
    if (a >= 0) r += amb[static_cast<std::size_t>(a)];
    return r;
  };
  Eigen::Vector3d d_ref;
  const double r_ref = sd(b.ref, amb_of_ref, &d_ref);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d d_i;
    out.r(i) =
        sd(b.sats[static_cast<std::size_t>(i)], amb_of_sat[static_cast<std::size_t>(i)], &d_i) -
        r_ref;
    out.j_pos.row(i) = (d_i - d_ref).transpose();
  }
  return out;
}

}  // namespace

std::span<const ParamSpec<GnssViInitOptions>> gnss_vi_init_params() { return kGnssViInitParams; }

bool GnssViInitOptions::is_valid(std::string* error) const {
  return check_params(*this, gnss_vi_init_params(), error);
}

Result<PositionSet> estimate_position_set(std::span<const GnssInitEpoch> epochs,
                                          const GnssViInitOptions& options) {
  std::string err;
  if (!options.is_valid(&err)) return Error{"gnss-vi init: " + err};
  const int k_epochs = static_cast<int>(epochs.size());
  if (k_epochs < static_cast<int>(options.min_epochs)) {
    return Error{"gnss-vi init: " + std::to_string(k_epochs) + " epochs, need " +
                 std::to_string(static_cast<int>(options.min_epochs))};
  }
  // Ambiguity unknowns: one per lock of each (satellite, slot) carrier, a new one at a restart.
  // amb_index[k][block][row] (row -1: the reference), -1 for code blocks.
  std::map<std::pair<int, int>, int> current;
  std::vector<std::vector<std::vector<int>>> amb_sat(static_cast<std::size_t>(k_epochs));
  std::vector<std::vector<int>> amb_ref(static_cast<std::size_t>(k_epochs));
  std::vector<double> amb;
  auto lock_of = [&](const DdSignal& s, const Eigen::Vector3d& lin) {
    const std::pair<int, int> key(s.sat.index(), s.slot);
    auto it = current.find(key);
    if (it == current.end() || s.restarted) {
      amb.push_back(s.observed_m - geo::geometric_range_m(s.sat_pos_ecef_m, lin) - s.rest_m);
      it = current.insert_or_assign(key, static_cast<int>(amb.size()) - 1).first;
    }
    return it->second;
  };
  int code_rows = 0, carrier_rows = 0;
  for (int k = 0; k < k_epochs; ++k) {
    const GnssInitEpoch& e = epochs[static_cast<std::size_t>(k)];
    auto& sats = amb_sat[static_cast<std::size_t>(k)];
    auto& refs = amb_ref[static_cast<std::size_t>(k)];
    bool has_code = false;
    for (const DdBlock& b : e.blocks) {
      std::vector<int> a(b.sats.size(), -1);
      int a_ref = -1;
      if (b.phase && options.use_carrier) {
        a_ref = lock_of(b.ref, e.lin_ecef_m);
        for (std::size_t i = 0; i < b.sats.size(); ++i) a[i] = lock_of(b.sats[i], e.lin_ecef_m);
        carrier_rows += static_cast<int>(b.sats.size());
      } else if (!b.phase) {
        code_rows += static_cast<int>(b.sats.size());
        has_code = has_code || !b.sats.empty();
      }
      sats.push_back(std::move(a));
      refs.push_back(a_ref);
    }
    if (!has_code) return Error{"gnss-vi init: epoch " + std::to_string(k) + " has no DD code"};
  }
  const int n_amb = static_cast<int>(amb.size());
  const int n = 3 * k_epochs + n_amb;
  const std::vector<double> amb0 = amb;
  std::vector<Eigen::Vector3d> pos(static_cast<std::size_t>(k_epochs));
  for (int k = 0; k < k_epochs; ++k)
    pos[static_cast<std::size_t>(k)] = epochs[static_cast<std::size_t>(k)].lin_ecef_m;

  Eigen::MatrixXd h(n, n);
  Eigen::VectorXd g(n);
  PositionSet out;
  int downweighted = 0;
  const int iterations = static_cast<int>(options.max_iterations);
  for (int it = 0; it < iterations; ++it) {
    h.setZero();
    g.setZero();
    downweighted = 0;
    const double prior_w =
        1.0 / (options.ambiguity_prior_sigma_m * options.ambiguity_prior_sigma_m);
    for (int a = 0; a < n_amb; ++a) {
      const int ia = 3 * k_epochs + a;
      h(ia, ia) += prior_w;
      g(ia) += prior_w * (amb[static_cast<std::size_t>(a)] - amb0[static_cast<std::size_t>(a)]);
    }
    for (int k = 0; k < k_epochs; ++k) {
      const GnssInitEpoch& e = epochs[static_cast<std::size_t>(k)];
      for (std::size_t bi = 0; bi < e.blocks.size(); ++bi) {
        const DdBlock& b = e.blocks[bi];
        if (b.sats.empty() || (b.phase && !options.use_carrier)) continue;
        const std::vector<int>& a_sat = amb_sat[static_cast<std::size_t>(k)][bi];
        const int a_ref = amb_ref[static_cast<std::size_t>(k)][bi];
        const BlockRows rows = block_rows(b, pos[static_cast<std::size_t>(k)], amb, a_sat, a_ref);
        const Eigen::MatrixXd w = dd_block_sqrt_information(b);
        const int m = static_cast<int>(b.sats.size());
        // Whitened rows on the full unknown vector (position block, then the ambiguities).
        Eigen::MatrixXd j = Eigen::MatrixXd::Zero(m, n);
        j.block(0, 3 * k, m, 3) = rows.j_pos;
        if (b.phase) {
          for (int i = 0; i < m; ++i) {
            j(i, 3 * k_epochs + a_sat[static_cast<std::size_t>(i)]) += 1.0;
            j(i, 3 * k_epochs + a_ref) -= 1.0;
          }
        }
        Eigen::VectorXd z = w * rows.r;
        Eigen::MatrixXd jw = w * j;
        if (it > 0) {  // the first pass unweighted: the ambiguities' first guesses carry clocks
          for (int i = 0; i < m; ++i) {
            const double wt = cauchy_weight(z(i), options.cauchy_c);
            downweighted += wt < 0.5 ? 1 : 0;
            const double s = std::sqrt(wt);
            z(i) *= s;
            jw.row(i) *= s;
          }
        }
        h.noalias() += jw.transpose() * jw;
        g.noalias() += jw.transpose() * z;
      }
    }
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(h);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) {
      return Error{"gnss-vi init: singular normal equations (too few satellites)"};
    }
    const Eigen::VectorXd dx = -ldlt.solve(g);
    if (!dx.allFinite()) return Error{"gnss-vi init: the least squares diverged"};
    double max_dp = 0.0;
    for (int k = 0; k < k_epochs; ++k) {
      pos[static_cast<std::size_t>(k)] += dx.segment<3>(3 * k);
      max_dp = std::max(max_dp, dx.segment<3>(3 * k).norm());
    }
    for (int a = 0; a < n_amb; ++a) amb[static_cast<std::size_t>(a)] += dx(3 * k_epochs + a);
    out.iterations = it + 1;
    // At least one weighted pass, then until the positions settle.
    if (it > 0 && max_dp < 1e-4) break;
  }
  const Eigen::MatrixXd cov = h.ldlt().solve(Eigen::MatrixXd::Identity(n, n));
  out.ecef_m = pos;
  out.cov_ecef_m2.resize(static_cast<std::size_t>(k_epochs));
  for (int k = 0; k < k_epochs; ++k)
    out.cov_ecef_m2[static_cast<std::size_t>(k)] = cov.block<3, 3>(3 * k, 3 * k);
  out.code_rows = code_rows;
  out.carrier_rows = carrier_rows;
  out.ambiguities = n_amb;
  out.rows_downweighted = downweighted;
  return out;
}

Result<LinkAlignment> align_yaw_translation(std::span<const AlignmentSample> samples,
                                            const GnssViInitOptions& options) {
  std::string err;
  if (!options.is_valid(&err)) return Error{"gnss-vi alignment: " + err};
  const std::size_t n = samples.size();
  std::vector<double> wp(n, 0.0), wv(n, 0.0);  // robust weights x 1 / sigma^2
  int n_pos = 0, n_vel = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const AlignmentSample& s = samples[i];
    if (s.position_sigma_m > 0.0) {
      wp[i] = 1.0 / (s.position_sigma_m * s.position_sigma_m);
      ++n_pos;
    }
    if (s.velocity_sigma_m_s > 0.0) {
      wv[i] = 1.0 / (s.velocity_sigma_m_s * s.velocity_sigma_m_s);
      ++n_vel;
    }
  }
  if (n_pos < 2 && n_vel < 1) return Error{"gnss-vi alignment: fewer than two positions"};
  std::vector<double> rp(n, 1.0), rv(n, 1.0);  // Cauchy factors
  LinkAlignment out;
  out.positions = n_pos;
  out.velocities = n_vel;
  auto rot = [](double yaw, const Eigen::Vector3d& v) {
    const double c = std::cos(yaw), s = std::sin(yaw);
    return Eigen::Vector3d(c * v.x() - s * v.y(), s * v.x() + c * v.y(), v.z());
  };
  const int iterations = static_cast<int>(options.max_iterations);
  for (int it = 0; it < iterations; ++it) {
    double sw = 0.0;
    Eigen::Vector3d pm = Eigen::Vector3d::Zero(), qm = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      const double w = wp[i] * rp[i];
      sw += w;
      pm += w * samples[i].gnss_enu_m;
      qm += w * samples[i].local_m;
    }
    if (sw > 0.0) {
      pm /= sw;
      qm /= sw;
    }
    // a . R(psi) b = cos psi (ax bx + ay by) + sin psi (ay bx - ax by), summed over both kinds.
    double c_sum = 0.0, s_sum = 0.0;
    auto add = [&](double w, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
      c_sum += w * (a.x() * b.x() + a.y() * b.y());
      s_sum += w * (a.y() * b.x() - a.x() * b.y());
    };
    for (std::size_t i = 0; i < n; ++i) {
      if (wp[i] > 0.0) add(wp[i] * rp[i], samples[i].gnss_enu_m - pm, samples[i].local_m - qm);
      if (wv[i] > 0.0) add(wv[i] * rv[i], samples[i].gnss_vel_enu_m_s, samples[i].local_vel_m_s);
    }
    if (std::hypot(c_sum, s_sum) <= 1e-12) {
      return Error{"gnss-vi alignment: no horizontal extent (standing still)"};
    }
    out.yaw_rad = std::atan2(s_sum, c_sum);
    out.translation_m = pm - rot(out.yaw_rad, qm);
    // Residuals, their RMS and the next pass's Cauchy factors (a sample's horizontal residual
    // over its sigma, 2 degrees of freedom).
    double sp = 0.0, sv = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      const AlignmentSample& s = samples[i];
      if (wp[i] > 0.0) {
        const Eigen::Vector3d e = s.gnss_enu_m - rot(out.yaw_rad, s.local_m) - out.translation_m;
        sp += e.squaredNorm();
        rp[i] = cauchy_weight(e.head<2>().norm() / s.position_sigma_m / std::sqrt(2.0),
                              options.cauchy_c);
      }
      if (wv[i] > 0.0) {
        const Eigen::Vector3d e = s.gnss_vel_enu_m_s - rot(out.yaw_rad, s.local_vel_m_s);
        sv += e.squaredNorm();
        rv[i] = cauchy_weight(e.head<2>().norm() / s.velocity_sigma_m_s / std::sqrt(2.0),
                              options.cauchy_c);
      }
    }
    out.position_rms_m = n_pos > 0 ? std::sqrt(sp / n_pos) : 0.0;
    out.velocity_rms_m_s = n_vel > 0 ? std::sqrt(sv / n_vel) : 0.0;
  }
  return out;
}

}  // namespace canyon::fusion
