// The NLOS-aided WLS stage on an epoch simulated from the real HKSC broadcast ephemerides in an
// analytic street: delays of blocked satellites come from the exact image-method geometry.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "core/geo/geodesy.h"
#include "core/gnss/atmosphere.h"
#include "core/gnss/constants.h"
#include "core/gnss/ephemeris.h"
#include "core/gnss/rinex.h"
#include "core/nlos/aided_wls.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr const char* kGpsNav = "urbannav_hk_20190428_tst/hksc1180.19n";
constexpr const char* kBdsNav = "urbannav_hk_20190428_tst/hksc1180.19b";

EphemerisStore load_store() {
  NavData nav;
  for (const char* rel : {kGpsNav, kBdsNav}) {
    const std::string path = testing::shared_data(rel);
    Result<std::string> text = read_file(path);
    EXPECT_TRUE(text.ok()) << path;
    if (!text.ok()) continue;
    Result<NavData> parsed = parse_rinex_nav(*text, path);
    EXPECT_TRUE(parsed.ok());
    if (parsed.ok()) merge_nav(&nav, *parsed);
  }
  return EphemerisStore(std::move(nav));
}

// Two facades x = +-half_width (ENU at the antenna, street along `street_az`), as exact point
// grids for the stage, and as planes for the truth.
class StreetMap final : public OccupancyQuery {
 public:
  StreetMap(double half_width_m, double top_m, double ground_m, double spacing_m,
            double street_az_rad)
      : w_(half_width_m), top_(top_m), ground_(ground_m), s_(spacing_m) {
    // Street frame: u across (towards the "east" facade), v along the street.
    const double a = street_az_rad;
    along_ = Eigen::Vector3d(std::sin(a), std::cos(a), 0.0);
    across_ = Eigen::Vector3d(std::cos(a), -std::sin(a), 0.0);
  }
  int count_within(const Eigen::Vector3d& p, double r, int stop_after) const override {
    int n = 0;
    for (double side : {1.0, -1.0}) {
      const double h = p.dot(across_) - side * w_;
      if (std::abs(h) > r) continue;
      const double rho2 = r * r - h * h;
      const double v = p.dot(along_), z = p.z();
      const double rho = std::sqrt(rho2);
      for (int i = static_cast<int>(std::ceil((v - rho) / s_));
           i <= static_cast<int>(std::floor((v + rho) / s_)); ++i) {
        if (std::abs(i * s_) > kHalfLength) continue;
        const double rem = rho2 - (i * s_ - v) * (i * s_ - v);
        if (rem < 0.0) continue;
        const double half = std::sqrt(rem);
        const int j0 = std::max(static_cast<int>(std::ceil((z - half - ground_) / s_)), 0);
        const int j1 = std::min(static_cast<int>(std::floor((z + half - ground_) / s_)),
                                static_cast<int>((top_ - ground_) / s_));
        if (j1 >= j0) n += j1 - j0 + 1;
        if (n >= stop_after) return n;
      }
    }
    return n;
  }
  std::size_t size() const override {
    const auto along = static_cast<std::size_t>(2.0 * kHalfLength / s_) + 1;
    const auto up = static_cast<std::size_t>((top_ - ground_) / s_) + 1;
    return 2 * along * up;
  }

  // Truth: is the direct path to a distant satellite in direction s blocked?
  bool blocked(const Eigen::Vector3d& s) const {
    const double su = s.dot(across_);
    if (std::abs(su) < 1e-12) return false;
    const double side = su > 0 ? 1.0 : -1.0;
    const double t = side * w_ / su;  // along s to the facade plane
    const Eigen::Vector3d p = t * s;
    return p.z() <= top_ && std::abs(p.dot(along_)) <= kHalfLength;
  }
  // Truth: exact excess of the one-bounce reflection off the facade opposite the satellite
  // (image method with the satellite position), NaN when it does not exist (specular point
  // above that facade, or the reflected path blocked by the near facade).
  // *clearance_m: height of the reflected path above the near facade's edge where it passes
  // it (+inf when it passes no facade); *leave_rate: s . n of the reflecting facade.
  double reflection_excess_m(const Eigen::Vector3d& sat_enu, double* clearance_m = nullptr,
                             double* leave_rate = nullptr) const {
    const double su = sat_enu.dot(across_);
    const double side = su > 0 ? -1.0 : 1.0;  // reflecting facade: opposite the satellite
    // Street coordinates: u across, v along, z up.
    const double su_pos = sat_enu.dot(across_), sv = sat_enu.dot(along_), sz = sat_enu.z();
    const double image_u = 2.0 * side * w_;
    const double t = (side * w_ - image_u) / (su_pos - image_u);
    const double pu = image_u + t * (su_pos - image_u), pv = t * sv, pz = t * sz;
    if (pz > top_ || std::abs(pv) > kHalfLength) return NAN;
    // Reflected path from P towards the satellite crosses the other facade plane at u = -side w.
    const double k = (-side * w_ - pu) / (su_pos - pu);
    if (k > 0.0 && k < 1.0 && pz + k * (sz - pz) <= top_) return NAN;
    if (clearance_m != nullptr)
      *clearance_m = (k > 0.0 && k < 1.0) ? pz + k * (sz - pz) - top_ : INFINITY;
    if (leave_rate != nullptr) *leave_rate = -side * sat_enu.normalized().dot(across_);
    const Eigen::Vector3d p(pu, pv, pz);
    const Eigen::Vector3d sat(su_pos, sv, sz);
    return (sat - p).norm() + p.norm() - sat.norm();
  }

 private:
  static constexpr double kHalfLength = 300.0;
  double w_, top_, ground_, s_;
  Eigen::Vector3d along_, across_;
};

// The WLS of the comparison: no robust loss, FDE, motion or height prior, so every difference
// between the modes is the aiding's.
SppOptions plain_spp() {
  SppOptions o;
  o.robust_loss = RobustLoss::kNone;
  o.fde = false;
  o.motion_prior = false;
  o.height_aiding = false;
  return o;
}

struct SimSat {
  SatId sat;
  double el_rad = 0.0, az_rad = 0.0, cn0_dbhz = 0.0, sigma_m = 0.0;
  double delay_m = 0.0;
  bool blocked = false;
  bool reflected = false;
  // A reflection the map can resolve: the reflected path clears the near roof edge by more
  // than the search radius plus a step along its slope, and leaves the facade at
  // s . n >= ReflectorSearch::kMinLeaveRate (see reflect.h).
  bool resolvable = false;
};

class NlosWlsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    CANYON_REQUIRE_SHARED(kGpsNav);
    CANYON_REQUIRE_SHARED(kBdsNav);
    store_ = load_store();
    // UrbanNav TST ground-truth start (groundTruth_TST.csv, week 2051 TOW 46701).
    truth_ = geo::llh_to_ecef(Eigen::Vector3d(22.30115538 * kDeg, 114.17900033 * kDeg, 6.6));
    t_ = GnssTime::from_week_tow(2051, 46701.0);
  }

  // Pseudoranges with the full model (light time, Sagnac, clocks, TGD, Klobuchar,
  // Saastamoinen), Eq. 12 noise and the per-satellite NLOS delay.
  ObsEpoch epoch(const std::vector<SimSat>& sats, double clock_m, std::mt19937_64* rng) const {
    ObsEpoch e;
    e.t = t_.plus_s(clock_m / kSpeedOfLight_m_s);
    const Eigen::Vector3d llh = geo::ecef_to_llh(truth_);
    std::normal_distribution<double> unit(0.0, 1.0);
    for (const SimSat& s : sats) {
      double tau_s = 0.075;
      SatState st;
      for (int i = 0; i < 5; ++i) {
        st = *store_.compute(s.sat, t_.plus_s(-tau_s));
        tau_s = geo::geometric_range_m(st.pos_m, truth_) / kSpeedOfLight_m_s;
      }
      const GnssTime t_tx = t_.plus_s(-tau_s);
      const bool bds = s.sat.sys == Constellation::kBeidou;
      const int band = bds ? 2 : 1;
      double iono_m = 0.0;
      if (bds && store_.bds_iono().valid) {
        iono_m = kSpeedOfLight_m_s * klobuchar_bds_delay_s(store_.bds_iono(), e.t, llh.x(), llh.y(),
                                                           s.az_rad, s.el_rad);
      } else {
        iono_m =
            kSpeedOfLight_m_s *
            klobuchar_gps_delay_s(store_.gps_iono(), e.t, llh.x(), llh.y(), s.az_rad, s.el_rad) *
            (bds ? iono_frequency_scale(kFreqL1_hz, kFreqB1I_hz) : 1.0);
      }
      const double tropo_m = saastamoinen_delay_m(llh.x(), llh.z(), s.el_rad);
      const double tgd_s = store_.group_delay_s(s.sat, t_tx, band);
      SatObs so;
      so.sat = s.sat;
      so.n_signals = 1;
      SignalObs& sig = so.signals[0];
      sig.code = bds ? std::array<char, 3>{'2', 'I', 0} : std::array<char, 3>{'1', 'C', 0};
      sig.band = static_cast<std::uint8_t>(band);
      sig.pseudorange_m = tau_s * kSpeedOfLight_m_s + clock_m -
                          kSpeedOfLight_m_s * st.clock_bias_s +
                          kSpeedOfLight_m_s * (std::isfinite(tgd_s) ? tgd_s : 0.0) + iono_m +
                          tropo_m + s.sigma_m * unit(*rng) + s.delay_m;
      sig.carrier_cycles = NAN;
      sig.doppler_hz = NAN;
      sig.cn0_dbhz = s.cn0_dbhz;
      e.sats.push_back(so);
    }
    return e;
  }

  // The satellites above 15 deg at the truth position in `map`'s street: blocked ones carry
  // the exact one-bounce excess off the facade opposite (or that of a building 40 m behind the
  // antenna when the map has no specular point), C/N0 30 + 18 sin(el) dB-Hz, 6 dB less when
  // blocked.
  std::vector<SimSat> street_sats(const StreetMap& map, const SppOptions& plain, int* n_blocked,
                                  int* n_reflected, int* n_resolvable) const {
    const Eigen::Matrix3d r_enu =
        geo::ecef_to_enu_rotation(geo::ecef_to_llh(truth_).x(), geo::ecef_to_llh(truth_).y());
    std::vector<SimSat> sats;
    *n_blocked = *n_reflected = *n_resolvable = 0;
    for (Constellation sys : {Constellation::kGps, Constellation::kBeidou}) {
      for (int prn = 1; prn <= (sys == Constellation::kGps ? 32 : 37); ++prn) {
        const SatId sat{sys, static_cast<std::uint8_t>(prn)};
        const auto st = store_.compute(sat, t_.plus_s(-0.075));
        if (!st || !st->healthy) continue;
        const geo::AzEl ae = geo::azimuth_elevation(truth_, st->pos_m);
        if (ae.el_rad < 15.0 * kDeg) continue;
        SimSat s;
        s.sat = sat;
        s.el_rad = ae.el_rad;
        s.az_rad = ae.az_rad;
        const Eigen::Vector3d sat_enu = r_enu * (st->pos_m - truth_);
        s.blocked = map.blocked(sat_enu.normalized());
        s.cn0_dbhz = 30.0 + 18.0 * std::sin(ae.el_rad) - (s.blocked ? 6.0 : 0.0);
        s.sigma_m = std::sqrt(pseudorange_variance_m2(plain.weighting, ae.el_rad, s.cn0_dbhz));
        if (s.blocked) {
          ++*n_blocked;
          double clearance = 0.0, leave = 0.0;
          const double ex = map.reflection_excess_m(sat_enu, &clearance, &leave);
          if (std::isfinite(ex)) {
            s.delay_m = ex;
            s.reflected = true;
            const NlosOptions defaults;
            s.resolvable =
                leave >= ReflectorSearch::kMinLeaveRate &&
                clearance * std::cos(ae.el_rad) > defaults.search_radius_m + defaults.step_m;
            *n_resolvable += s.resolvable;
            ++*n_reflected;
          } else {
            // Received through a reflector outside the map (a building 40 m away behind the
            // antenna): 2 D cos(el).
            s.delay_m = 2.0 * 40.0 * std::cos(ae.el_rad);
          }
        }
        sats.push_back(s);
      }
    }
    return sats;
  }

  EphemerisStore store_;
  Eigen::Vector3d truth_;
  GnssTime t_;
};

TEST_F(NlosWlsTest, CrWlsBeatsWlsWithInjectedNlosDelays) {
  // A street 20 m wide between 40 m buildings, running 20 deg east of north, antenna 1.8 m up.
  const double half_width = 10.0, top = 38.2, ground = -1.8;
  StreetMap map(half_width, top, ground, 0.2, 20 * kDeg);
  const SppOptions plain = plain_spp();
  int n_blocked = 0, n_reflected = 0, n_resolvable = 0;
  const std::vector<SimSat> sats = street_sats(map, plain, &n_blocked, &n_reflected, &n_resolvable);
  ASSERT_GE(sats.size(), 14u);
  ASSERT_GE(n_blocked, 4);
  ASSERT_GE(n_reflected, 3);
  std::printf("%zu satellites above 15 deg: %d blocked, %d of them reflected by the map\n",
              sats.size(), n_blocked, n_reflected);

  constexpr int kTrials = 10;
  const NlosMode modes[] = {NlosMode::kWls, NlosMode::kWlsNe, NlosMode::kRWls, NlosMode::kCrWls};
  double sum_2d[4] = {0, 0, 0, 0};
  int ok[4] = {0, 0, 0, 0};
  int class_right = 0, class_total = 0, cnlos_right = 0;
  double max_delay_err = 0.0;
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < kTrials; ++trial) {
    const ObsEpoch e = epoch(sats, -50.0 + 3.0 * trial, &rng);
    for (int m = 0; m < 4; ++m) {
      NlosStageOptions o;
      o.mode = modes[m];
      o.spp = plain;
      NlosAidedWls stage(o);
      const LidarMapInput lidar_map{&map};
      EpochContext ctx;
      ctx.lidar_map = &lidar_map;
      ctx.rover = &e;
      ctx.ephemerides = &store_;
      PositionSolution sol;
      stage.process(ctx, &sol);
      if (sol.status != SolutionStatus::kOk) continue;
      ++ok[m];
      const Eigen::Vector3d enu = geo::ecef_to_enu(sol.ecef_m, truth_);
      sum_2d[m] += std::hypot(enu.x(), enu.y());
      if (modes[m] != NlosMode::kCrWls || trial > 0) continue;
      ASSERT_EQ(stage.sats().size(), sats.size());
      for (std::size_t i = 0; i < sats.size(); ++i) {
        const NlosSatResult& r = stage.sats()[i];
        ASSERT_EQ(r.sat, sats[i].sat);
        ++class_total;
        if (is_nlos(r.cls) == sats[i].blocked) ++class_right;
        if (sats[i].resolvable) {
          EXPECT_EQ(r.cls, NlosClass::kCnlos) << r.sat.to_string();
        }
        if (sats[i].reflected && r.cls == NlosClass::kCnlos) {
          ++cnlos_right;
          max_delay_err = std::max(max_delay_err, std::abs(r.delay_m - sats[i].delay_m));
          EXPECT_NEAR(r.delay_m, sats[i].delay_m, 0.5) << r.sat.to_string();
        }
        if (!sats[i].blocked) {
          EXPECT_EQ(r.cls, NlosClass::kLos) << r.sat.to_string();
        }
        std::printf("  %s az %6.1f el %5.1f truth %-9s %7.2f m  -> %-6s %7.2f m\n",
                    r.sat.to_string().c_str(), r.az_rad / kDeg, r.el_rad / kDeg,
                    sats[i].blocked ? (sats[i].reflected ? "reflected" : "far-NLOS") : "LOS",
                    sats[i].delay_m, std::string(to_string(r.cls)).c_str(),
                    std::isfinite(r.delay_m) ? r.delay_m : 0.0);
      }
    }
  }
  for (int m = 0; m < 4; ++m) {
    std::printf("%-7s mean 2D error %.2f m over %d/%d epochs\n",
                std::string(to_string(modes[m])).c_str(), sum_2d[m] / std::max(ok[m], 1), ok[m],
                kTrials);
  }
  std::printf(
      "classification right %d/%d, CNLOS on reflected %d/%d (%d resolvable), max delay error "
      "%.3f m\n",
      class_right, class_total, cnlos_right, n_reflected, n_resolvable, max_delay_err);
  EXPECT_EQ(class_right, class_total);
  EXPECT_GE(cnlos_right, n_resolvable);
  for (int m = 0; m < 4; ++m) {
    if (modes[m] != NlosMode::kWlsNe) {
      EXPECT_EQ(ok[m], kTrials);
    }
  }
  const double wls = sum_2d[0] / ok[0];
  const double crwls = sum_2d[3] / ok[3];
  const double rwls = sum_2d[2] / ok[2];
  // The acceptance ratio. R-WLS is not asserted against WLS: with 17 of 20 satellites
  // blocked, de-weighting them leaves too little geometry (the seed's WLS-NE finding, milder).
  EXPECT_LT(crwls, 0.75 * wls);
  EXPECT_LT(crwls, rwls);
}

// The single-reflection C/N0 test: over a stretch of epochs the stage learns the LOS level from
// the satellites its map sees as LOS; then a blocked signal 6 dB below it (one bounce) keeps
// its CNLOS correction, while one 16 dB below (two bounces' worth: the one-bounce delay is not
// its delay) is FNLOS without a search, whatever reflector the map offers.
TEST_F(NlosWlsTest, BlockedSignalsWeakerThanOneReflectionAreFnlos) {
  StreetMap map(10.0, 38.2, -1.8, 0.2, 20 * kDeg);
  const SppOptions plain = plain_spp();
  int n_blocked = 0, n_reflected = 0, n_resolvable = 0;
  std::vector<SimSat> sats = street_sats(map, plain, &n_blocked, &n_reflected, &n_resolvable);
  // Every other resolvable reflection arrives 16 dB down instead of 6.
  std::vector<bool> weak(sats.size(), false);
  int n_weak = 0;
  for (std::size_t i = 0; i < sats.size(); ++i) {
    if (!sats[i].resolvable || (n_weak++ % 2) != 0) continue;
    weak[i] = true;
    sats[i].cn0_dbhz -= 10.0;
    sats[i].sigma_m =
        std::sqrt(pseudorange_variance_m2(plain.weighting, sats[i].el_rad, sats[i].cn0_dbhz));
  }
  NlosStageOptions o;
  o.mode = NlosMode::kCrWls;
  o.spp = plain;
  o.nlos.max_reflection_loss_db = 10.0;
  NlosAidedWls stage(o);
  const LidarMapInput lidar_map{&map};
  // The default (0: off) keeps every correction the map offers.
  NlosStageOptions o_off = o;
  o_off.nlos.max_reflection_loss_db = NlosOptions{}.max_reflection_loss_db;
  ASSERT_EQ(o_off.nlos.max_reflection_loss_db, 0.0);
  NlosAidedWls off(o_off);
  PositionSolution sol_off;
  std::mt19937_64 rng(11);
  EpochContext ctx;
  ctx.lidar_map = &lidar_map;
  ctx.ephemerides = &store_;
  PositionSolution sol;
  int checked_weak = 0, checked_strong = 0;
  for (int k = 0; k < 2 * LosCn0Level::kMinSamples; ++k) {
    const ObsEpoch e = epoch(sats, 30.0, &rng);
    ctx.rover = &e;
    stage.process(ctx, &sol);
    off.process(ctx, &sol_off);
    ASSERT_EQ(stage.sats().size(), sats.size());
    for (std::size_t i = 0; i < sats.size(); ++i) {
      const NlosSatResult& r = stage.sats()[i];
      if (!sats[i].resolvable) continue;
      EXPECT_EQ(off.sats()[i].cls, NlosClass::kCnlos) << off.sats()[i].sat.to_string();
      if (k == 0) {
        // Nothing learned yet: no level, the seed's CR-WLS.
        EXPECT_TRUE(std::isnan(r.cn0_deficit_db));
        EXPECT_EQ(r.cls, NlosClass::kCnlos) << r.sat.to_string();
        continue;
      }
      if (k < LosCn0Level::kMinSamples || !std::isfinite(r.cn0_deficit_db)) continue;
      if (weak[i]) {
        ++checked_weak;
        EXPECT_GT(r.cn0_deficit_db, 10.0) << r.sat.to_string();
        EXPECT_EQ(r.cls, NlosClass::kFnlos) << r.sat.to_string();
      } else {
        ++checked_strong;
        EXPECT_LT(r.cn0_deficit_db, 10.0) << r.sat.to_string();
        EXPECT_EQ(r.cls, NlosClass::kCnlos) << r.sat.to_string();
      }
    }
  }
  std::printf("%d resolvable reflections (%d made weak): checked %d weak, %d strong epochs\n",
              n_resolvable, (n_weak + 1) / 2, checked_weak, checked_strong);
  EXPECT_GT(checked_weak, 0);
  EXPECT_GT(checked_strong, 0);
}

TEST_F(NlosWlsTest, WithoutMapItIsPlainWlsAndClassifiesNothing) {
  std::mt19937_64 rng(1);
  std::vector<SimSat> sats;
  for (int prn = 1; prn <= 32; ++prn) {
    const SatId sat{Constellation::kGps, static_cast<std::uint8_t>(prn)};
    const auto st = store_.compute(sat, t_.plus_s(-0.075));
    if (!st) continue;
    const geo::AzEl ae = geo::azimuth_elevation(truth_, st->pos_m);
    if (ae.el_rad < 10 * kDeg) continue;
    sats.push_back({sat, ae.el_rad, ae.az_rad, 45.0, 0.5, 0.0, false, false, false});
  }
  ASSERT_GE(sats.size(), 5u);
  const ObsEpoch e = epoch(sats, 10.0, &rng);
  EpochContext ctx;
  ctx.rover = &e;
  ctx.ephemerides = &store_;
  NlosAidedWls aided;
  WlsStage plain;
  PositionSolution a, b;
  aided.process(ctx, &a);
  plain.process(ctx, &b);
  ASSERT_EQ(a.status, SolutionStatus::kOk);
  EXPECT_EQ(a.ecef_m, b.ecef_m);
  EXPECT_TRUE(aided.sats().empty());
}

}  // namespace
}  // namespace canyon
