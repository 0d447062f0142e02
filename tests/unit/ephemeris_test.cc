// Ephemeris tests: ICD examples, physical invariants and records from the shared/data nav files.
#include "core/gnss/ephemeris.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <string_view>
#include <vector>

#include "core/gnss/constants.h"
#include "core/gnss/rinex.h"
#include "drivers/io/file_reader.h"
#include "tests/unit/test_data.h"

namespace canyon {
namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

// ---- Test-side decoding of records pasted from the nav files (independent of core/gnss/rinex). --

// Days from 1970-01-01 of a proleptic Gregorian date (H. Hinnant's civil algorithm).
std::int64_t days_from_civil(int y, int m, int d) {
  y -= m <= 2;
  const int era = (y >= 0 ? y : y - 399) / 400;
  const int yoe = y - era * 400;
  const int doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const int doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return static_cast<std::int64_t>(era) * 146097 + doe - 719468;
}

// Calendar read on a scale that is GPST + offset_s (BDT: -14 s, UTC 2016: -17 s).
GnssTime calendar(int y, int mo, int d, int h, int mi, double s, double scale_minus_gpst_s = 0.0) {
  const std::int64_t days = days_from_civil(y, mo, d) - days_from_civil(1980, 1, 6);
  const double sod = h * 3600.0 + mi * 60.0 + s - scale_minus_gpst_s;
  return GnssTime::from_ns(days * 86'400 * kNsPerSecond + static_cast<std::int64_t>(sod * 1e9));
}

GnssTime gps_week_tow(int week, double tow_s) {
  return GnssTime::from_ns(week * kNsPerWeek + static_cast<std::int64_t>(tow_s * 1e9));
}

double fortran(std::string_view field) {
  std::string s(field);
  for (char& c : s) {
    if (c == 'D' || c == 'd') c = 'E';
  }
  if (s.find_first_not_of(' ') == std::string::npos) return 0.0;
  return std::stod(s);
}

// The 19-character numeric fields of a nav record: line 0 from first_col, the others from cont_col.
std::vector<double> record_fields(std::string_view text, std::size_t first_col,
                                  std::size_t cont_col) {
  std::vector<double> out;
  std::size_t line_no = 0;
  while (!text.empty()) {
    const std::size_t nl = text.find('\n');
    std::string_view line = text.substr(0, nl);
    text = nl == std::string_view::npos ? std::string_view() : text.substr(nl + 1);
    if (line.find_first_not_of(' ') == std::string_view::npos) continue;
    // Fixed field count per line: blank (or trimmed) fields are zero, as RINEX specifies.
    const std::size_t n_fields = line_no == 0 ? 3 : 4;
    const std::size_t col0 = line_no == 0 ? first_col : cont_col;
    for (std::size_t k = 0; k < n_fields; ++k) {
      const std::size_t col = col0 + 19 * k;
      out.push_back(col < line.size() ? fortran(line.substr(col, 19)) : 0.0);
    }
    ++line_no;
  }
  return out;
}

// RINEX 3 G/E/C/J record -> KeplerEphemeris (field order of RINEX 3.02 Table A4/A8/A14).
KeplerEphemeris kepler_from_rinex3(std::string_view text) {
  KeplerEphemeris e;
  e.sat = *SatId::parse(text.substr(0, 3));
  const int y = std::stoi(std::string(text.substr(4, 4)));
  const int mo = std::stoi(std::string(text.substr(9, 2)));
  const int d = std::stoi(std::string(text.substr(12, 2)));
  const int h = std::stoi(std::string(text.substr(15, 2)));
  const int mi = std::stoi(std::string(text.substr(18, 2)));
  const int s = std::stoi(std::string(text.substr(21, 2)));
  const bool bds = e.sat.sys == Constellation::kBeidou;
  const double scale_s = bds ? -14.0 : 0.0;
  const std::vector<double> f = record_fields(text, 23, 4);
  e.toc = calendar(y, mo, d, h, mi, s, scale_s);
  e.af0_s = f[0], e.af1 = f[1], e.af2_per_s = f[2];
  e.iode = f[3], e.crs_m = f[4], e.delta_n_rad_s = f[5], e.m0_rad = f[6];
  e.cuc_rad = f[7], e.e = f[8], e.cus_rad = f[9], e.sqrt_a = f[10];
  e.toe_s = f[11], e.cic_rad = f[12], e.omega0_rad = f[13], e.cis_rad = f[14];
  e.i0_rad = f[15], e.crc_m = f[16], e.omega_rad = f[17], e.omega_dot_rad_s = f[18];
  e.idot_rad_s = f[19], e.codes_on_l2 = f[20];
  const int week = static_cast<int>(f[21]);
  e.sv_accuracy_m = f[23], e.health = f[24], e.tgd_s = {f[25], f[26]};
  if (bds) {
    e.week = week + 1356;
    e.toe =
        GnssTime::from_ns(e.week * kNsPerWeek + static_cast<std::int64_t>((e.toe_s + 14.0) * 1e9));
    e.tgd_s = {f[25], f[26]};
  } else {
    e.week = week;
    e.toe = gps_week_tow(week, e.toe_s);
    if (e.sat.sys != Constellation::kGalileo) e.iodc = f[26], e.tgd_s = {f[25], 0.0};
  }
  if (!bds) e.fit_interval_h = f[28];
  return e;
}

// RINEX 2 GLONASS record (epoch in UTC, km units) -> GlonassEphemeris.
GlonassEphemeris glonass_from_rinex2(std::string_view text, int leap_s) {
  GlonassEphemeris g;
  g.sat = SatId{Constellation::kGlonass,
                static_cast<std::uint8_t>(std::stoi(std::string(text.substr(0, 2))))};
  const int y = 2000 + std::stoi(std::string(text.substr(3, 2)));
  const int mo = std::stoi(std::string(text.substr(6, 2)));
  const int d = std::stoi(std::string(text.substr(9, 2)));
  const int h = std::stoi(std::string(text.substr(12, 2)));
  const int mi = std::stoi(std::string(text.substr(15, 2)));
  const double s = std::stod(std::string(text.substr(17, 5)));
  g.toe = calendar(y, mo, d, h, mi, s, -static_cast<double>(leap_s));
  const std::vector<double> f = record_fields(text, 22, 3);
  g.tau_n_s = f[0], g.gamma_n = f[1], g.tof_s = f[2];
  for (int i = 0; i < 3; ++i) {
    g.pos_m[i] = f[3 + 4 * i] * 1e3;
    g.vel_m_s[i] = f[4 + 4 * i] * 1e3;
    g.acc_m_s2[i] = f[5 + 4 * i] * 1e3;
  }
  g.health = static_cast<int>(f[6]);
  g.freq_channel = static_cast<int>(f[10]);
  g.age_days = static_cast<int>(f[14]);
  return g;
}

// ---- Records (copied verbatim from shared/data nav files). ----

// urbannav_hk_20190428_tst/hksc1180.19n: G31 across the GPS week 2050 -> 2051 boundary.
constexpr std::string_view kG31Week2050 =
    R"(G31 2019 04 27 23 59 44 4.204781726003D-05-2.614797267597D-12 0.000000000000D+00
     3.100000000000D+01 2.409375000000D+01 4.575547940533D-09 1.239982359088D+00
     1.391395926476D-06 9.209876647219D-03 6.252899765968D-06 5.153596782684D+03
     6.047840000000D+05-2.048909664154D-08 8.085693243179D-01 1.844018697739D-07
     9.604224518959D-01 2.575937500000D+02 2.185014443193D-03-8.055335953827D-09
    -1.742929689463D-10 1.000000000000D+00 2.050000000000D+03 0.000000000000D+00
     2.000000000000D+00 0.000000000000D+00-1.350417733192D-08 3.100000000000D+01
     5.975100000000D+05
)";
constexpr std::string_view kG31Week2051 =
    R"(G31 2019 04 28 02 00 00 4.202872514725D-05-2.614797267597D-12 0.000000000000D+00
     3.300000000000D+01 2.478125000000D+01 4.627335403740D-09 2.292545594389D+00
     1.303851604462D-06 9.209921117872D-03 6.485730409622D-06 5.153596755981D+03
     7.200000000000D+03-8.381903171539D-08 6.880961377147D-01 9.126961231232D-08
     9.604209480161D-01 2.574687500000D+02 2.184015270145D-03-8.033548937192D-09
    -2.100087465040D-10 1.000000000000D+00 2.051000000000D+03 0.000000000000D+00
     2.000000000000D+00 0.000000000000D+00-1.350417733192D-08 3.300000000000D+01
    -6.000000000000D+01
)";
constexpr std::string_view kG22At00 =
    R"(G22 2019 04 28 00 00 00-6.913919933140D-04-6.707523425575D-12 0.000000000000D+00
     5.900000000000D+01-7.378125000000D+01 5.165215366532D-09-2.661688251302D+00
    -3.781169652939D-06 7.258169469424D-03 7.947906851768D-06 5.153824234009D+03
     0.000000000000D+00 5.960464477539D-08-1.505952381990D+00 7.823109626770D-08
     9.268780768094D-01 2.050000000000D+02-1.362974754992D+00-8.222127867441D-09
    -8.786080196721D-11 1.000000000000D+00 2.051000000000D+03 0.000000000000D+00
     2.000000000000D+00 0.000000000000D+00-1.816079020500D-08 5.900000000000D+01
    -7.260000000000D+03
)";
constexpr std::string_view kG22At02 =
    R"(G22 2019 04 28 02 00 00-6.914399564266D-04-6.707523425575D-12 0.000000000000D+00
     6.200000000000D+01-6.896875000000D+01 5.302363881299D-09-1.611798002862D+00
    -3.514811396599D-06 7.258806261234D-03 8.562579751015D-06 5.153821256638D+03
     7.200000000000D+03-9.872019290924D-08-1.506011754520D+00 1.918524503708D-07
     9.268766387610D-01 1.937500000000D+02-1.362770654514D+00-8.390706796035D-09
    -1.171477359563D-10 1.000000000000D+00 2.051000000000D+03 0.000000000000D+00
     2.000000000000D+00 0.000000000000D+00-1.816079020500D-08 6.200000000000D+01
    -6.000000000000D+01
)";

// urbannav_hk_20190428_tst/hksc1180.19b: BDS GEO C01-C05 at 23:00 BDT (BDT week 694) and C01 at
// 00:00 BDT of week 695.
constexpr std::string_view kC01At23 =
    R"(C01 2019 04 27 23 00 00 5.142397712916D-04 4.822720001130D-11 0.000000000000D+00
     1.000000000000D+00 3.683125000000D+02-2.525105236018D-09-2.795258832287D+00
     1.201452687383D-05 2.179638249800D-04-4.153698682785D-07 6.493313154221D+03
     6.012000000000D+05-9.546056389809D-08 2.896024146824D+00 1.001171767712D-07
     1.099186642221D-01 1.714062500000D+01 2.199281951138D+00 3.538718873486D-09
    -9.214669305369D-11                    6.940000000000D+02
     2.000000000000D+00 0.000000000000D+00 1.420000028673D-08-1.039999997232D-08
)";
constexpr std::string_view kC01At00 =
    R"(C01 2019 04 28 00 00 00 5.144136957824D-04 4.828226707332D-11 0.000000000000D+00
     1.000000000000D+00 3.135000000000D+02-2.816545885409D-09-2.527127109468D+00
     1.034280285239D-05 2.165330806747D-04-5.640555173159D-06 6.493317678452D+03
     0.000000000000D+00-1.769512891769D-08 2.984806352662D+00 1.192092895508D-07
     1.069419214403D-01 1.782500000000D+02 1.984250374416D+00 3.794443870220D-09
    -6.071681352138D-12                    6.950000000000D+02
     2.000000000000D+00 0.000000000000D+00 1.420000028673D-08-1.039999997232D-08
)";
constexpr std::string_view kC02At23 =
    R"(C02 2019 04 27 23 00 00 1.939379144460D-04-2.346656202690D-11 0.000000000000D+00
     1.000000000000D+00 3.769218750000D+02-2.030084544913D-09-5.657327322162D-01
     1.214304938912D-05 4.467654507607D-04-6.693881005049D-06 6.493382833481D+03
     6.012000000000D+05 1.466833055019D-07-3.021655077868D+00 4.377216100693D-08
     1.048028499394D-01 2.058593750000D+02-1.370450162510D+00 3.046912722127D-09
     1.078616362893D-10                    6.940000000000D+02
     2.000000000000D+00 0.000000000000D+00 2.999999970665D-10-1.380000025364D-08
)";
constexpr std::string_view kC03At23 =
    R"(C03 2019 04 27 23 00 00 2.129769418389D-04 7.437517268727D-11 0.000000000000D+00
     1.000000000000D+00 4.396406250000D+02-2.555820666217D-09-1.670103025695D+00
     1.414632424712D-05 9.293481707573D-04-2.498738467693D-06 6.493398262024D+03
     6.012000000000D+05 1.164153218269D-08 3.032893201387D+00 1.946464180946D-07
     1.011549715449D-01 8.129687500000D+01 4.248437236007D-01 3.675867388253D-09
    -8.214627762737D-12                    6.940000000000D+02
     2.000000000000D+00 0.000000000000D+00 1.600000021362D-09-8.199999790293D-09
)";
constexpr std::string_view kC04At23 =
    R"(C04 2019 04 27 23 00 00-1.292822416872D-04 1.581135222750D-11 0.000000000000D+00
     1.000000000000D+00 3.357031250000D+02-3.420856709013D-09 2.405930217291D+00
     1.103198155761D-05 6.166403181851D-05-4.360452294350D-06 6.493462974548D+03
     6.012000000000D+05-3.259629011154D-08 3.041858759204D+00 1.378357410431D-07
     9.934899625019D-02 1.390312500000D+02-2.796969640372D+00 4.413041043705D-09
     1.071473205300D-12                    6.940000000000D+02
     2.000000000000D+00 0.000000000000D+00 5.099999977887D-09-8.599999823389D-09
)";
constexpr std::string_view kC05At23 =
    R"(C05 2019 04 27 23 00 00-2.905735746026D-04-4.640021700197D-11 0.000000000000D+00
     1.000000000000D+00 4.229843750000D+02-1.749715705657D-09-2.217619513691D+00
     1.356890425086D-05 5.098179681227D-04-4.283152520657D-06 6.493322629929D+03
     6.012000000000D+05 8.800998330116D-08-3.049187437502D+00 2.514570951462D-08
     1.135581425410D-01 1.295156250000D+02-1.305233138485D-01 2.677968735654D-09
     7.143154817646D-11                    6.940000000000D+02
     2.000000000000D+00 0.000000000000D+00-9.999999717181D-10-9.299999881307D-09
)";

// smartloc_berlin_potsdamer_platz/brdc1580.16g (RINEX 2.01, UTC epochs, 17 leap seconds): R01.
constexpr int kLeap2016_s = 17;
constexpr std::string_view kR01At0015 =
    R"( 1 16  6  6  0 15  0.0-0.142809003591D-03 0.000000000000D+00 0.300000000000D+02
   -0.655342626953D+04-0.518354415894D+00-0.931322574616D-09 0.000000000000D+00
    0.226091289062D+05 0.124916648865D+01-0.279396772385D-08 0.100000000000D+01
    0.985101660156D+04-0.321309471130D+01 0.000000000000D+00 0.000000000000D+00
)";
constexpr std::string_view kR01At0045 =
    R"( 1 16  6  6  0 45  0.0-0.142809003591D-03 0.000000000000D+00 0.183000000000D+04
   -0.703917919922D+04-0.502405166626D-01-0.186264514923D-08 0.000000000000D+00
    0.242362656250D+05 0.529045104980D+00-0.279396772385D-08 0.100000000000D+01
    0.376163720703D+04-0.350899982452D+01 0.000000000000D+00 0.000000000000D+00
)";
constexpr std::string_view kR01At0115 =
    R"( 1 16  6  6  1 15  0.0-0.142808072269D-03 0.000000000000D+00 0.363000000000D+04
   -0.685750537109D+04 0.213826179504D+00-0.186264514923D-08 0.000000000000D+00
    0.244358730469D+05-0.320013999939D+00-0.279396772385D-08 0.100000000000D+01
   -0.261832617188D+04-0.353385066986D+01 0.186264514923D-08 0.000000000000D+00
)";

// ---- Helpers. ----

GnssTime midpoint(GnssTime a, GnssTime b) { return GnssTime::from_ns(a.ns + (b.ns - a.ns) / 2); }

// Specific orbital energy from an ECEF state: inertial velocity = v_ecef + omega x r.
double specific_energy(const SatState& s, double gm, double omega_e) {
  const Eigen::Vector3d w(0.0, 0.0, omega_e);
  const Eigen::Vector3d v_inertial = s.vel_m_s + w.cross(s.pos_m);
  return 0.5 * v_inertial.squaredNorm() - gm / s.pos_m.norm();
}

Eigen::Vector3d central_difference_velocity(const auto& fn, GnssTime t, double h_s) {
  return (fn(t.plus_s(h_s)).pos_m - fn(t.plus_s(-h_s)).pos_m) / (2.0 * h_s);
}

// ---- Kepler orbits. ----

TEST(KeplerState, ConsecutiveGpsEphemeridesAgreeAcrossWeekRollover) {
  const KeplerEphemeris a = kepler_from_rinex3(kG31Week2050);
  const KeplerEphemeris b = kepler_from_rinex3(kG31Week2051);
  ASSERT_EQ(a.week, 2050);
  ASSERT_EQ(b.week, 2051);
  const GnssTime t = midpoint(a.toe, b.toe);  // one hour after toe a, in the next week
  ASSERT_EQ(t.ns / kNsPerWeek, 2051);
  const SatState sa = kepler_state(a, t);
  const SatState sb = kepler_state(b, t);
  // Broadcast orbits are good to ~1 m; two fits of the same arc agree within a few metres.
  EXPECT_LT((sa.pos_m - sb.pos_m).norm(), 5.0);
  EXPECT_LT((sa.vel_m_s - sb.vel_m_s).norm(), 0.01);
  EXPECT_LT(std::fabs(sa.clock_bias_s - sb.clock_bias_s), 3e-9);
  const double r_m = sa.pos_m.norm();
  EXPECT_NEAR(r_m, a.sqrt_a * a.sqrt_a, a.e * a.sqrt_a * a.sqrt_a + 2000.0);
}

TEST(KeplerState, ConsecutiveGpsEphemeridesAgreeMidArc) {
  const KeplerEphemeris a = kepler_from_rinex3(kG22At00);
  const KeplerEphemeris b = kepler_from_rinex3(kG22At02);
  const GnssTime t = midpoint(a.toe, b.toe);
  const SatState sa = kepler_state(a, t);
  const SatState sb = kepler_state(b, t);
  EXPECT_LT((sa.pos_m - sb.pos_m).norm(), 5.0);
  EXPECT_LT(std::fabs(sa.clock_bias_s - sb.clock_bias_s), 3e-9);
  EXPECT_EQ(sa.iode, 59.0);
  EXPECT_TRUE(sa.healthy);
}

TEST(KeplerState, AnalyticVelocityAndDriftMatchFiniteDifference) {
  for (std::string_view rec : {kG22At00, kC01At23, kC03At23}) {
    const KeplerEphemeris eph = kepler_from_rinex3(rec);
    const auto fn = [&](GnssTime t) { return kepler_state(eph, t); };
    for (double dt_s : {-3000.0, 0.0, 1234.5, 3500.0}) {
      const GnssTime t = eph.toe.plus_s(dt_s);
      const SatState s = fn(t);
      const Eigen::Vector3d v_fd = central_difference_velocity(fn, t, 0.5);
      EXPECT_LT((s.vel_m_s - v_fd).norm(), 2e-4) << eph.sat.to_string() << " dt=" << dt_s;
      const double drift_fd =
          (fn(t.plus_s(0.5)).clock_bias_s - fn(t.plus_s(-0.5)).clock_bias_s) / 1.0;
      EXPECT_NEAR(s.clock_drift_s_s, drift_fd, 1e-15) << eph.sat.to_string();
    }
  }
}

TEST(KeplerState, EnergyMatchesSemiMajorAxisAndRelativityMatchesRadialVelocity) {
  const KeplerEphemeris eph = kepler_from_rinex3(kG22At00);
  const double a_m = eph.sqrt_a * eph.sqrt_a;
  for (double dt_s : {-7000.0, -1800.0, 0.0, 2400.0, 7000.0}) {
    const GnssTime t = eph.toe.plus_s(dt_s);
    const SatState s = kepler_state(eph, t);
    // Vis-viva: the ECEF->inertial conversion must give -GM/2a (J2 short-period terms ~1e-4).
    const double energy = specific_energy(s, kGmGps_m3_s2, kOmegaEarth_rad_s);
    EXPECT_NEAR(energy / (-kGmGps_m3_s2 / (2.0 * a_m)), 1.0, 5e-4) << dt_s;
    // F e sqrt(A) sin E == -2 r.v / c^2 (IS-GPS-200 20.3.3.3.3.1), r.v frame-invariant.
    const double dt_clock = t - eph.toc;
    const double poly = eph.af0_s + eph.af1 * dt_clock + eph.af2_per_s * dt_clock * dt_clock;
    const double rel_from_rv =
        -2.0 * s.pos_m.dot(s.vel_m_s) / (kSpeedOfLight_m_s * kSpeedOfLight_m_s);
    EXPECT_NEAR(s.clock_bias_s - poly, rel_from_rv, 1e-10) << dt_s;
  }
}

TEST(KeplerState, ClockPolynomialAboutToc) {
  KeplerEphemeris eph = kepler_from_rinex3(kG22At00);
  eph.e = 0.0;  // removes the relativistic term so only the polynomial remains
  eph.af2_per_s = 1e-18;
  const GnssTime t = eph.toc.plus_s(-5000.0);
  const SatState s = kepler_state(eph, t);
  EXPECT_NEAR(s.clock_bias_s, eph.af0_s + eph.af1 * -5000.0 + 1e-18 * 25e6, 1e-16);
  EXPECT_NEAR(s.clock_drift_s_s, eph.af1 + 2e-18 * -5000.0, 1e-20);
}

TEST(KeplerState, VarianceFromUraBins) {
  KeplerEphemeris eph = kepler_from_rinex3(kG22At00);  // URA 2.0 m -> index 0, 2.4 m
  EXPECT_DOUBLE_EQ(kepler_state(eph, eph.toe).variance_m2, 2.4 * 2.4);
  eph.sv_accuracy_m = 5.0;  // between 4.85 and 6.85 m: index 3
  EXPECT_DOUBLE_EQ(kepler_state(eph, eph.toe).variance_m2, 6.85 * 6.85);
  eph.sv_accuracy_m = 1e5;
  EXPECT_DOUBLE_EQ(kepler_state(eph, eph.toe).variance_m2, 6144.0 * 6144.0);
  eph.sat.sys = Constellation::kGalileo;
  eph.sv_accuracy_m = 3.12;  // SISA is metres already
  EXPECT_DOUBLE_EQ(kepler_state(eph, eph.toe).variance_m2, 3.12 * 3.12);
  eph.sv_accuracy_m = -1.0;  // NAPA
  EXPECT_DOUBLE_EQ(kepler_state(eph, eph.toe).variance_m2, 500.0 * 500.0);
}

// ---- BeiDou GEO. ----

struct GeoSlot {
  std::string_view record;
  double longitude_deg;  // published orbital slot; NaN when not checked
};

TEST(KeplerState, BeidouGeoSitsOnItsSlot) {
  const GeoSlot slots[] = {{kC01At23, 140.0},
                           // C02's nominal slot is 80E, but these elements put it near 84E (a
                           // drift/relocation we cannot confirm independently): slot unchecked.
                           {kC02At23, std::numeric_limits<double>::quiet_NaN()},
                           {kC03At23, 110.5},
                           {kC04At23, 160.0},
                           {kC05At23, 58.75}};
  for (const GeoSlot& slot : slots) {
    const KeplerEphemeris eph = kepler_from_rinex3(slot.record);
    for (double dt_s : {-3600.0, 0.0, 1800.0}) {
      const SatState s = kepler_state(eph, eph.toe.plus_s(dt_s));
      const double r_m = s.pos_m.norm();
      // Geostationary radius (GM/omega^2)^(1/3) = 42164 km; these orbits are near-circular.
      EXPECT_NEAR(r_m, 42'164e3, 60e3) << eph.sat.to_string();
      const double lon_deg = std::atan2(s.pos_m.y(), s.pos_m.x()) * kDegPerRad;
      const double lat_deg = std::asin(s.pos_m.z() / r_m) * kDegPerRad;
      if (!std::isnan(slot.longitude_deg)) {
        EXPECT_NEAR(lon_deg, slot.longitude_deg, 1.5) << eph.sat.to_string();
      }
      // Treating a GEO like a MEO misplaces it by the 5 deg frame tilt; GEO inclination is ~1-2
      // deg.
      EXPECT_LT(std::fabs(lat_deg), 3.0) << eph.sat.to_string();
      // A GEO barely moves in ECEF: its figure-eight speed is ~3.07 km/s * inclination (1-2 deg
      // here, < 110 m/s), while an orbit left in an inertial-like frame moves at 3 km/s.
      EXPECT_LT(s.vel_m_s.norm(), 150.0) << eph.sat.to_string();
    }
  }
}

TEST(KeplerState, BeidouGeoConsecutiveEphemeridesAgreeAcrossBdtWeek) {
  const KeplerEphemeris a = kepler_from_rinex3(kC01At23);
  const KeplerEphemeris b = kepler_from_rinex3(kC01At00);
  ASSERT_EQ(b.toe - a.toe, 3600.0);  // BDT week 694 SOW 601200 -> week 695 SOW 0
  const GnssTime t = midpoint(a.toe, b.toe);
  const SatState sa = kepler_state(a, t);
  const SatState sb = kepler_state(b, t);
  EXPECT_LT((sa.pos_m - sb.pos_m).norm(), 10.0);
  EXPECT_LT((sa.vel_m_s - sb.vel_m_s).norm(), 0.01);
  EXPECT_LT(std::fabs(sa.clock_bias_s - sb.clock_bias_s), 5e-9);
}

// ---- GLONASS. ----

// GLONASS ICD Edition 5.1 (2008) A.3.1.2 example: tb = 06:15, ti = 06:30, no lunisolar terms.
TEST(GlonassState, IcdEdition51Example) {
  GlonassEphemeris g;
  g.sat = {Constellation::kGlonass, 1};
  g.toe = GnssTime::from_ns(1'000'000 * kNsPerSecond);
  g.pos_m = {-14081.752701e3, 18358.958252e3, 10861.302124e3};
  g.vel_m_s = {-1.02576358e3, 1.08672147e3, -3.15732343e3};
  const SatState s = glonass_state(g, g.toe.plus_s(900.0));
  const Eigen::Vector3d expected(-14836.563872e3, 19249.935476e3, 7924.017196e3);
  // The ICD quotes the result to the metre level of its simplified method.
  EXPECT_LT((s.pos_m - expected).norm(), 2.0);
}

// GLONASS CDMA ICD (2016) Appendix J example: tb = 11700 s, ti = 12300 s, with broadcast
// lunisolar accelerations; results of the algorithm that uses them (J.2).
TEST(GlonassState, IcdCdmaAppendixJExample) {
  GlonassEphemeris g;
  g.sat = {Constellation::kGlonass, 1};
  g.toe = GnssTime::from_ns(1'000'000 * kNsPerSecond);
  g.pos_m = {7003.008789e3, -12206.626953e3, 21280.765625e3};
  g.vel_m_s = {0.7835417e3, 2.8042530e3, 1.3525150e3};
  g.acc_m_s2 = {0.0, 1.7e-6, -5.41e-6};
  const SatState s = glonass_state(g, g.toe.plus_s(600.0));
  const Eigen::Vector3d expected_pos(7523.174853e3, -10506.962176e3, 21999.239866e3);
  const Eigen::Vector3d expected_vel(0.95012609e3, 2.85568710e3, 1.04068137e3);
  EXPECT_LT((s.pos_m - expected_pos).norm(), 2.0);
  EXPECT_LT((s.vel_m_s - expected_vel).norm(), 5e-3);
}

TEST(GlonassState, ConsecutiveEphemeridesAgreeAtMidpoint) {
  const GlonassEphemeris a = glonass_from_rinex2(kR01At0015, kLeap2016_s);
  const GlonassEphemeris b = glonass_from_rinex2(kR01At0045, kLeap2016_s);
  const GlonassEphemeris c = glonass_from_rinex2(kR01At0115, kLeap2016_s);
  for (const auto& [first, second] : {std::pair{&a, &b}, std::pair{&b, &c}}) {
    const GnssTime t = midpoint(first->toe, second->toe);
    // Forward integration from one, backward from the other.
    const SatState s1 = glonass_state(*first, t);
    const SatState s2 = glonass_state(*second, t);
    EXPECT_LT((s1.pos_m - s2.pos_m).norm(), 5.0);
    EXPECT_LT((s1.vel_m_s - s2.vel_m_s).norm(), 0.01);
    EXPECT_LT(std::fabs(s1.clock_bias_s - s2.clock_bias_s), 5e-9);
  }
}

TEST(GlonassState, StartsAtToeAndVelocityIsPositionDerivative) {
  const GlonassEphemeris g = glonass_from_rinex2(kR01At0045, kLeap2016_s);
  const SatState at_toe = glonass_state(g, g.toe);
  EXPECT_EQ(at_toe.pos_m, Eigen::Vector3d(g.pos_m[0], g.pos_m[1], g.pos_m[2]));
  const auto fn = [&](GnssTime t) { return glonass_state(g, t); };
  for (double dt_s : {-1500.0, -17.0, 333.3, 1800.0}) {
    const GnssTime t = g.toe.plus_s(dt_s);
    const SatState s = fn(t);
    EXPECT_LT((s.vel_m_s - central_difference_velocity(fn, t, 0.5)).norm(), 2e-4) << dt_s;
    const double energy = specific_energy(s, kGmGlo_m3_s2, kOmegaEarthGlo_rad_s);
    const double energy0 = specific_energy(at_toe, kGmGlo_m3_s2, kOmegaEarthGlo_rad_s);
    // Central-force energy changes only through J2 and lunisolar terms over 30 min (<1e-4).
    EXPECT_NEAR(energy / energy0, 1.0, 1e-4) << dt_s;
  }
  // -TauN as stored plus GammaN dt; the RINEX field is already the clock bias.
  const SatState later = fn(g.toe.plus_s(600.0));
  EXPECT_DOUBLE_EQ(later.clock_bias_s, -0.142809003591e-03 + 0.0 * 600.0);
  EXPECT_EQ(later.variance_m2, 25.0);
  EXPECT_EQ(later.iode, 15.0);  // 00:45 UTC = 03:45 MSK: the 15th quarter hour of the day
}

// ---- Store and selection. ----

NavData store_nav() {
  NavData nav;
  nav.kepler = {kepler_from_rinex3(kG22At00),     kepler_from_rinex3(kG22At02),
                kepler_from_rinex3(kG31Week2050), kepler_from_rinex3(kG31Week2051),
                kepler_from_rinex3(kC01At23),     kepler_from_rinex3(kC01At00)};
  nav.glonass = {glonass_from_rinex2(kR01At0015, kLeap2016_s),
                 glonass_from_rinex2(kR01At0045, kLeap2016_s)};
  return nav;
}

TEST(EphemerisStore, SelectsNearestToeWithinWindow) {
  const EphemerisStore store(store_nav());
  const SatId g22{Constellation::kGps, 22};
  const GnssTime toe0 = gps_week_tow(2051, 0.0);
  const KeplerEphemeris* e = store.select_kepler(g22, toe0.plus_s(3000.0));
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->iode, 59.0);
  e = store.select_kepler(g22, toe0.plus_s(4000.0));
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->iode, 62.0);
  // The 02:00 ephemeris is valid until 04:00; the 00:00 one from 22:00 of the previous day.
  EXPECT_NE(store.select_kepler(g22, toe0.plus_s(-7200.0)), nullptr);
  EXPECT_EQ(store.select_kepler(g22, toe0.plus_s(-7300.0)), nullptr);
  EXPECT_EQ(store.select_kepler(g22, toe0.plus_s(7200.0 + 7300.0)), nullptr);
  // IODE filter picks the requested issue even when another is nearer.
  e = store.select_kepler(g22, toe0.plus_s(4000.0), 59.0);
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->iode, 59.0);
  EXPECT_EQ(store.select_kepler(g22, toe0.plus_s(4000.0), 60.0), nullptr);
  // Unknown satellites and GLONASS in the Kepler list have nothing.
  EXPECT_EQ(store.select_kepler({Constellation::kGps, 5}, toe0), nullptr);
  EXPECT_EQ(store.select_kepler({Constellation::kGlonass, 1}, toe0), nullptr);
}

TEST(EphemerisStore, BeidouWindowIsOneHour) {
  const EphemerisStore store(store_nav());
  const SatId c01{Constellation::kBeidou, 1};
  const KeplerEphemeris a = kepler_from_rinex3(kC01At23);
  EXPECT_NE(store.select_kepler(c01, a.toe.plus_s(-3600.0)), nullptr);
  EXPECT_EQ(store.select_kepler(c01, a.toe.plus_s(-3601.0)), nullptr);
  const KeplerEphemeris* e = store.select_kepler(c01, a.toe.plus_s(1801.0));
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->toe, kepler_from_rinex3(kC01At00).toe);
}

TEST(EphemerisStore, HealthyPreferredOverNearerUnhealthy) {
  NavData nav = store_nav();
  nav.kepler[1].health = 1.0;  // G22 02:00
  EphemerisStore store(nav);
  const SatId g22{Constellation::kGps, 22};
  const GnssTime t = gps_week_tow(2051, 6000.0);
  const KeplerEphemeris* e = store.select_kepler(g22, t);
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->iode, 59.0);
  // With only the unhealthy one in its window, it is used and flagged.
  const GnssTime late = gps_week_tow(2051, 7200.0 + 5000.0);
  e = store.select_kepler(g22, late);
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->iode, 62.0);
  const auto s = store.compute(g22, late);
  ASSERT_TRUE(s.has_value());
  EXPECT_FALSE(s->healthy);
}

TEST(EphemerisStore, ComputeDispatchesAndMatchesPureFunctions) {
  const NavData nav = store_nav();
  const EphemerisStore store(nav);
  const GnssTime t = gps_week_tow(2051, 600.0);
  const auto g = store.compute({Constellation::kGps, 31}, t);
  ASSERT_TRUE(g.has_value());
  EXPECT_EQ(g->pos_m, kepler_state(nav.kepler[2], t).pos_m);  // toe 604784 of week 2050 nearer
  const GnssTime tr = nav.glonass[0].toe.plus_s(100.0);
  const auto r = store.compute({Constellation::kGlonass, 1}, tr);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->pos_m, glonass_state(nav.glonass[0], tr).pos_m);
  EXPECT_FALSE(store.compute({Constellation::kGlonass, 1}, tr.plus_s(4000.0)).has_value());
  EXPECT_FALSE(store.compute({Constellation::kSbas, 20}, t).has_value());
  // GLONASS issue of data = tb index; asking for the other one selects it.
  const auto r_other = store.compute({Constellation::kGlonass, 1}, tr, 15.0);
  ASSERT_TRUE(r_other.has_value());
  EXPECT_EQ(r_other->pos_m, glonass_state(nav.glonass[1], tr).pos_m);
}

TEST(EphemerisStore, AddIgnoresDuplicatesAndSortsByToe) {
  NavData first;
  first.kepler = {kepler_from_rinex3(kG22At02)};
  EphemerisStore store(first);
  NavData more = store_nav();
  more.gps_iono.valid = true;
  more.gps_iono.alpha[0] = 1e-8;
  more.leap_seconds = 18;
  store.add(more);
  store.add(more);
  EXPECT_EQ(store.nav().kepler.size(), 6u);
  EXPECT_EQ(store.nav().glonass.size(), 2u);
  EXPECT_TRUE(store.gps_iono().valid);
  EXPECT_EQ(store.leap_seconds(), 18);
  const KeplerEphemeris* e =
      store.select_kepler({Constellation::kGps, 22}, gps_week_tow(2051, 100.0));
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->iode, 59.0);
}

TEST(EphemerisStore, GalileoPrefersInavClockAndScalesBgd) {
  KeplerEphemeris inav = kepler_from_rinex3(kG22At00);
  inav.sat = {Constellation::kGalileo, 1};
  inav.codes_on_l2 = 517.0;  // I/NAV E1-B + E5b, clock E5b/E1 (bits 0, 2, 9)
  inav.tgd_s = {-1.8e-9, -2.1e-9};
  KeplerEphemeris fnav = inav;
  fnav.codes_on_l2 = 258.0;  // F/NAV E5a, clock E5a/E1 (bits 1, 8)
  fnav.af0_s += 1e-9;
  NavData nav;
  nav.kepler = {fnav, inav};
  const EphemerisStore store(nav);
  const GnssTime t = inav.toe.plus_s(60.0);
  const KeplerEphemeris* e = store.select_kepler(inav.sat, t);
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->codes_on_l2, 517.0);
  // E1 with the I/NAV clock: BGD(E1,E5b); E5b: (f1/f7)^2 BGD(E1,E5b) (Galileo OS SIS ICD 5.1.5).
  const double g7 = std::pow(1575.42 / 1207.14, 2);
  EXPECT_DOUBLE_EQ(store.group_delay_s(inav.sat, t, 1), -2.1e-9);
  EXPECT_NEAR(store.group_delay_s(inav.sat, t, 7), g7 * -2.1e-9, 1e-20);
  EXPECT_TRUE(std::isnan(store.group_delay_s(inav.sat, t, 6)));
}

TEST(EphemerisStore, GroupDelaysPerSystemAndBand) {
  const EphemerisStore store(store_nav());
  const SatId g22{Constellation::kGps, 22};
  const GnssTime t = gps_week_tow(2051, 100.0);
  const double tgd = -1.816079020500e-08;
  EXPECT_DOUBLE_EQ(store.group_delay_s(g22, t, 1), tgd);
  // IS-GPS-200: gamma = (77/60)^2 for L2, (154/115)^2 for L5.
  EXPECT_NEAR(store.group_delay_s(g22, t, 2), tgd * (77.0 / 60.0) * (77.0 / 60.0), 1e-22);
  EXPECT_NEAR(store.group_delay_s(g22, t, 5), tgd * (154.0 / 115.0) * (154.0 / 115.0), 1e-22);
  const SatId c01{Constellation::kBeidou, 1};
  const GnssTime tc = kepler_from_rinex3(kC01At23).toe;
  EXPECT_DOUBLE_EQ(store.group_delay_s(c01, tc, 2), 1.420000028673e-08);   // B1I: TGD1
  EXPECT_DOUBLE_EQ(store.group_delay_s(c01, tc, 7), -1.039999997232e-08);  // B2I: TGD2
  EXPECT_EQ(store.group_delay_s(c01, tc, 6), 0.0);                         // B3I reference
  EXPECT_TRUE(std::isnan(store.group_delay_s(c01, tc, 1)));
  EXPECT_TRUE(std::isnan(store.group_delay_s({Constellation::kGps, 5}, t, 1)));
}

// ---- Whole recorded nav files through the RINEX parser. ----

NavData load_nav(const std::string& rel) {
  const Result<std::string> text = read_file(testing::shared_data(rel));
  EXPECT_TRUE(text.ok()) << rel << ": " << (text.ok() ? "" : text.error().message);
  if (!text.ok()) return {};
  Result<NavData> nav = parse_rinex_nav(*text, rel);
  EXPECT_TRUE(nav.ok()) << rel << ": " << (nav.ok() ? "" : nav.error().message);
  return nav.ok() ? std::move(*nav) : NavData{};
}

struct PairStats {
  int pairs = 0;
  double max_pos_m = 0.0;
  double max_clock_s = 0.0;
  std::string worst;
};

// Every pair of successive ephemerides of one satellite (same Galileo data source) whose toes are
// at most max_gap_s apart, compared at the middle of the gap.
PairStats consecutive_kepler_pairs(const NavData& nav, double max_gap_s) {
  PairStats st;
  std::vector<KeplerEphemeris> all = nav.kepler;
  std::sort(all.begin(), all.end(), [](const KeplerEphemeris& a, const KeplerEphemeris& b) {
    return a.sat != b.sat ? a.sat < b.sat : a.toe < b.toe;
  });
  for (std::size_t i = 0; i < all.size(); ++i) {
    for (std::size_t j = i + 1; j < all.size() && all[j].sat == all[i].sat; ++j) {
      const KeplerEphemeris& a = all[i];
      const KeplerEphemeris& b = all[j];
      if (a.health != 0.0 || b.health != 0.0) continue;
      if (a.sat.sys == Constellation::kGalileo && a.codes_on_l2 != b.codes_on_l2) continue;
      const double gap_s = b.toe - a.toe;
      if (gap_s <= 0.0 || gap_s > max_gap_s) continue;
      const GnssTime t = midpoint(a.toe, b.toe);
      const SatState sa = kepler_state(a, t);
      const SatState sb = kepler_state(b, t);
      const double d_m = (sa.pos_m - sb.pos_m).norm();
      ++st.pairs;
      st.max_clock_s = std::max(st.max_clock_s, std::fabs(sa.clock_bias_s - sb.clock_bias_s));
      if (d_m > st.max_pos_m) {
        st.max_pos_m = d_m;
        st.worst = a.sat.to_string() + " toe gap " + std::to_string(gap_s);
      }
      break;  // only the next one in the same data source
    }
  }
  return st;
}

TEST(RealNavFiles, ParsedRecordsGiveTheSameOrbitAsHandDecodedOnes) {
  CANYON_REQUIRE_SHARED("urbannav_hk_20190428_tst/hksc1180.19b");
  NavData nav = load_nav("urbannav_hk_20190428_tst/hksc1180.19n");
  const NavData bds = load_nav("urbannav_hk_20190428_tst/hksc1180.19b");
  merge_nav(&nav, bds);
  const EphemerisStore store(nav);
  for (std::string_view rec : {kG31Week2050, kG22At02, kC01At23, kC01At00, kC03At23}) {
    const KeplerEphemeris hand = kepler_from_rinex3(rec);
    const KeplerEphemeris* parsed = store.select_kepler(hand.sat, hand.toe, hand.iode);
    ASSERT_NE(parsed, nullptr) << hand.sat.to_string();
    EXPECT_EQ(parsed->toe, hand.toe) << hand.sat.to_string();
    EXPECT_EQ(parsed->toc, hand.toc) << hand.sat.to_string();
    const GnssTime t = hand.toe.plus_s(1000.0);
    const SatState a = kepler_state(hand, t);
    const SatState b = kepler_state(*parsed, t);
    EXPECT_LT((a.pos_m - b.pos_m).norm(), 1e-3) << hand.sat.to_string();
    EXPECT_NEAR(a.clock_bias_s, b.clock_bias_s, 1e-15) << hand.sat.to_string();
  }
}

TEST(RealNavFiles, ConsecutiveKeplerEphemeridesAgree) {
  CANYON_REQUIRE_SHARED("hk_20200603_tst_static_f9p/hksc155c.20l");
  struct Case {
    const char* file;
    double max_gap_s;
    int min_pairs;
    double max_pos_m;
    double max_clock_s;
  };
  // Successive uploads of one arc agree to the broadcast accuracy: GPS/GAL ~1 m and ~1 ns per fit;
  // BDS-2 orbits (GEO along-track especially) and clocks are several times worse.
  const Case cases[] = {{"urbannav_hk_20190428_tst/hksc1180.19n", 7200.0, 100, 5.0, 3e-9},
                        {"urbannav_hk_20190428_tst/hksc1180.19b", 3600.0, 250, 15.0, 20e-9},
                        {"hk_20200603_tst_static_f9p/hksc155c.20n", 7200.0, 5, 5.0, 3e-9},
                        {"hk_20200603_tst_static_f9p/hksc155c.20b", 3600.0, 10, 15.0, 20e-9},
                        {"hk_20200603_tst_static_f9p/hksc155c.20l", 3600.0, 40, 2.0, 1e-9}};
  for (const Case& c : cases) {
    const PairStats st = consecutive_kepler_pairs(load_nav(c.file), c.max_gap_s);
    EXPECT_GE(st.pairs, c.min_pairs) << c.file;
    EXPECT_LT(st.max_pos_m, c.max_pos_m) << c.file << " worst " << st.worst;
    EXPECT_LT(st.max_clock_s, c.max_clock_s) << c.file;
  }
}

TEST(RealNavFiles, ConsecutiveGlonassEphemeridesAgree) {
  CANYON_REQUIRE_SHARED("smartloc_berlin_potsdamer_platz/brdc1580.16g");
  struct Case {
    const char* file;
    int min_pairs;
  };
  for (const Case& c : {Case{"smartloc_berlin_potsdamer_platz/brdc1580.16g", 500},
                        Case{"hk_20200603_tst_static_f9p/hksc155c.20g", 10}}) {
    // Pairs are formed through the store's index, so the off-grid re-tagged copies it rejects
    // (brdc1580.16g has six at 12:15:17) take no part.
    const EphemerisStore store(load_nav(c.file));
    int pairs = 0;
    int bad = 0;
    std::string bad_list;
    for (int prn = 1; prn <= 27; ++prn) {
      const SatId sat{Constellation::kGlonass, static_cast<std::uint8_t>(prn)};
      std::vector<const GlonassEphemeris*> list;
      for (const GlonassEphemeris& g : store.nav().glonass) {
        if (g.sat == sat && g.health == 0 && store.select_glonass(sat, g.toe) == &g) {
          list.push_back(&g);
        }
      }
      for (std::size_t i = 0; i + 1 < list.size(); ++i) {
        const GlonassEphemeris& a = *list[i];
        const GlonassEphemeris& b = *list[i + 1];
        const double gap_s = b.toe - a.toe;
        if (gap_s <= 0.0 || gap_s > 1800.0) continue;
        const GnssTime t = midpoint(a.toe, b.toe);
        const double d_m = (glonass_state(a, t).pos_m - glonass_state(b, t).pos_m).norm();
        ++pairs;
        if (d_m > 5.0) {
          ++bad;
          bad_list += " " + sat.to_string() + "@" + std::to_string(a.toe.ns / kNsPerSecond % 86400);
        }
      }
    }
    EXPECT_GE(pairs, c.min_pairs) << c.file;
    // brdc1580.16g carries two on-grid records whose content belongs 15 min away (R06 15:00 and
    // R24 16:30 UTC, ~3000 km off both neighbours): each spoils two pairs, nothing else may fail.
    EXPECT_LE(bad, 4) << c.file << ":" << bad_list;
  }
}

TEST(EphemerisStore, RejectsGlonassRecordsOffTheTbGrid) {
  NavData nav;
  nav.glonass = {glonass_from_rinex2(kR01At0015, kLeap2016_s)};
  GlonassEphemeris retagged = nav.glonass[0];
  retagged.toe = retagged.toe.plus_s(17.0);  // the 00:15:17 kind of copy
  retagged.pos_m[0] += 1e5;
  nav.glonass.push_back(retagged);
  const EphemerisStore store(nav);
  const GlonassEphemeris* g = store.select_glonass(nav.glonass[0].sat, retagged.toe.plus_s(60.0));
  ASSERT_NE(g, nullptr);
  EXPECT_EQ(g->toe, nav.glonass[0].toe);
}
}  // namespace
}  // namespace canyon
