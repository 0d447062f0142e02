// Klobuchar (GPS, BDS) ionosphere and Saastamoinen troposphere models.
#include "core/gnss/atmosphere.h"

#include <cmath>
#include <numbers>

#include "core/gnss/spp_terms.h"

namespace canyon {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kSecondsPerDay = 86400.0;
constexpr double kNightDelay_s = 5e-9;
constexpr double kPeakLocalTime_s = 50400.0;  // 14:00 local time
constexpr double kBdsEarthRadius_m = 6378e3;
constexpr double kBdsShellHeight_m = 375e3;

double wrap_day_s(double t_s) { return t_s - std::floor(t_s / kSecondsPerDay) * kSecondsPerDay; }

// sum_n c[n] x^n, Horner.
double cubic(const std::array<double, 4>& c, double x) {
  return c[0] + x * (c[1] + x * (c[2] + x * c[3]));
}

}  // namespace

double klobuchar_gps_delay_s(const KlobucharParams& params, GnssTime t, double lat_rad,
                             double lon_rad, double az_rad, double el_rad) {
  if (!params.valid || el_rad <= 0.0) return 0.0;
  // The ICD works in semicircles; trigonometric arguments go back to radians.
  const double el_sc = el_rad / kPi;
  const double psi_sc = 0.0137 / (el_sc + 0.11) - 0.022;  // Earth-centred angle to the IPP
  double phi_i_sc = lat_rad / kPi + psi_sc * std::cos(az_rad);
  if (phi_i_sc > 0.416) phi_i_sc = 0.416;
  if (phi_i_sc < -0.416) phi_i_sc = -0.416;
  const double lambda_i_sc = lon_rad / kPi + psi_sc * std::sin(az_rad) / std::cos(phi_i_sc * kPi);
  const double phi_m_sc = phi_i_sc + 0.064 * std::cos((lambda_i_sc - 1.617) * kPi);
  // Seconds of week and of day coincide modulo a day, so the TOW serves as "GPS time".
  const double local_s = wrap_day_s(4.32e4 * lambda_i_sc + t.tow_s());
  const double slant_factor = 1.0 + 16.0 * std::pow(0.53 - el_sc, 3.0);
  double amp_s = cubic(params.alpha, phi_m_sc);
  if (amp_s < 0.0) amp_s = 0.0;
  double per_s = cubic(params.beta, phi_m_sc);
  if (per_s < 72000.0) per_s = 72000.0;
  const double x_rad = 2.0 * kPi * (local_s - kPeakLocalTime_s) / per_s;
  if (std::abs(x_rad) >= 1.57) return slant_factor * kNightDelay_s;
  const double x2 = x_rad * x_rad;
  return slant_factor * (kNightDelay_s + amp_s * (1.0 - x2 / 2.0 + x2 * x2 / 24.0));
}

double klobuchar_bds_delay_s(const KlobucharParams& params, GnssTime t, double lat_rad,
                             double lon_rad, double az_rad, double el_rad) {
  if (!params.valid || el_rad <= 0.0) return 0.0;
  const double ratio_cos_el =
      kBdsEarthRadius_m / (kBdsEarthRadius_m + kBdsShellHeight_m) * std::cos(el_rad);
  const double psi_rad = kPi / 2.0 - el_rad - std::asin(ratio_cos_el);
  const double phi_m_rad = std::asin(std::sin(lat_rad) * std::cos(psi_rad) +
                                     std::cos(lat_rad) * std::sin(psi_rad) * std::cos(az_rad));
  const double lambda_m_rad =
      lon_rad + std::asin(std::sin(psi_rad) * std::sin(az_rad) / std::cos(phi_m_rad));
  int bdt_week = 0;
  double sow_s = 0.0;
  to_bdt_week_sow(t, &bdt_week, &sow_s);
  const double local_s = wrap_day_s(sow_s + lambda_m_rad * 43200.0 / kPi);
  // BDS evaluates the polynomials in |geographic latitude| of the IPP, in semicircles.
  const double abs_phi_sc = std::abs(phi_m_rad) / kPi;
  double a2_s = cubic(params.alpha, abs_phi_sc);
  if (a2_s < 0.0) a2_s = 0.0;
  double a4_s = cubic(params.beta, abs_phi_sc);
  if (a4_s >= 172800.0) a4_s = 172800.0;
  if (a4_s < 72000.0) a4_s = 72000.0;
  const double dt_s = local_s - kPeakLocalTime_s;
  const double vertical_s = std::abs(dt_s) < a4_s / 4.0
                                ? kNightDelay_s + a2_s * std::cos(2.0 * kPi * dt_s / a4_s)
                                : kNightDelay_s;
  return vertical_s / std::sqrt(1.0 - ratio_cos_el * ratio_cos_el);
}

double saastamoinen_delay_m(double lat_rad, double h_m, double el_rad, double humidity) {
  if (el_rad <= 0.0) return 0.0;
  return saastamoinen_slant_m(saastamoinen_zenith(std::cos(2.0 * lat_rad), h_m, humidity),
                              std::cos(kPi / 2.0 - el_rad));
}

double tropo_variance_m2(double el_rad) {
  // Below the horizon the budget stays at its horizon value instead of blowing up at -5.7 deg.
  const double sin_el = el_rad > 0.0 ? std::sin(el_rad) : 0.0;
  const double sigma_m = kTropoZenithSigma_m / (sin_el + 0.1);
  return sigma_m * sigma_m;
}

double iono_variance_m2(double delay_m) {
  const double sigma_m = kIonoBroadcastRelativeSigma * delay_m;
  return sigma_m * sigma_m;
}

BroadcastIono choose_broadcast_iono(const NavData& nav) {
  BroadcastIono b;
  if (nav.gps_iono.valid) {
    b.gps_model = &nav.gps_iono;
    b.source = IonoSource::kGps;
  } else if (nav.qzss_iono.valid) {
    b.gps_model = &nav.qzss_iono;
    b.source = IonoSource::kQzss;
  } else {
    b.gps_model = &kDefaultKlobuchar;
    b.source = IonoSource::kDefault;
  }
  if (nav.bds_iono.valid) b.bds = &nav.bds_iono;
  return b;
}

}  // namespace canyon
