// DD blocks from canyon's single differences, and the block covariance's whitening.
#include "core/fusion/dd_factor.h"

#include <cmath>

namespace canyon::fusion {
namespace {

DdSignal signal_of(const rtk::SingleDifference& s, bool phase, double phase_sigma_ratio) {
  DdSignal d;
  d.sat = s.sat;
  d.slot = s.slot;
  d.sat_pos_ecef_m = Eigen::Vector3d(s.sat_pos_m[0], s.sat_pos_m[1], s.sat_pos_m[2]);
  d.rest_m = s.model_m - s.rover_range_m;
  d.observed_m = phase ? s.phase_m : s.code_m;
  d.wavelength_m = s.wavelength_m;
  const double code_sigma_m = std::sqrt(s.var_code_m2);
  d.sigma_m = !phase                    ? code_sigma_m
              : phase_sigma_ratio > 0.0 ? code_sigma_m / phase_sigma_ratio
                                        : std::sqrt(s.var_phase_m2);
  d.restarted = s.restarted;
  d.fixable = s.fixable;
  d.el_rad = s.el_rad;
  return d;
}

template <typename Functor>
ceres::CostFunction* block_cost(Functor* f, int rows, int n_amb) {
  // Stride 4: the link's size, the smallest block.
  auto* c = new ceres::DynamicAutoDiffCostFunction<Functor, 4>(f);
  c->AddParameterBlock(7);
  c->AddParameterBlock(9);
  c->AddParameterBlock(kLinkSize);
  for (int i = 0; i < n_amb; ++i) c->AddParameterBlock(1);
  c->SetNumResiduals(rows);
  return c;
}

}  // namespace

std::vector<DdBlock> dd_blocks(std::span<const rtk::SingleDifference> sd,
                               double phase_sigma_ratio) {
  const rtk::References refs = rtk::select_references(sd);
  std::vector<rtk::DoubleDifference> dd(2 * sd.size());
  const int n = rtk::form_double_differences(sd, refs, dd);
  std::vector<DdBlock> out;
  for (int i = 0; i < n; ++i) {
    const rtk::DoubleDifference& d = dd[static_cast<std::size_t>(i)];
    DdBlock* b = nullptr;
    for (DdBlock& x : out)
      if (x.phase == d.phase && x.ref.sat == sd[d.ref].sat && x.ref.slot == sd[d.ref].slot) b = &x;
    if (b == nullptr) {
      out.push_back(DdBlock{d.phase, signal_of(sd[d.ref], d.phase, phase_sigma_ratio), {}});
      b = &out.back();
    }
    b->sats.push_back(signal_of(sd[d.sat], d.phase, phase_sigma_ratio));
  }
  return out;
}

Eigen::MatrixXd dd_block_sqrt_information(const DdBlock& block) {
  const int n = static_cast<int>(block.sats.size());
  const double var_ref = block.ref.sigma_m * block.ref.sigma_m;
  Eigen::MatrixXd cov = Eigen::MatrixXd::Constant(n, n, var_ref);
  for (int k = 0; k < n; ++k) {
    const double s = block.sats[static_cast<std::size_t>(k)].sigma_m;
    cov(k, k) += s * s;
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(cov);
  return llt.matrixL().solve(Eigen::MatrixXd::Identity(n, n));
}

DdBlockCost::DdBlockCost(const EpochLink& link, const DdBlock& block)
    : link_(link), block_(block), sqrt_info_(dd_block_sqrt_information(block)) {}

ceres::CostFunction* DdPseudorangeFactor::create(const EpochLink& link, const DdBlock& block) {
  auto* f = new DdPseudorangeFactor(link, block);
  return block_cost(f, f->cost_.rows(), 0);
}

ceres::CostFunction* DdCarrierFactor::create(const EpochLink& link, const DdBlock& block) {
  auto* f = new DdCarrierFactor(link, block);
  return block_cost(f, f->cost_.rows(), 1 + f->cost_.rows());
}

}  // namespace canyon::fusion
