// Broadcast ionosphere (GPS and BDS Klobuchar) and Saastamoinen troposphere models, with the
// error variances single-point positioning assigns to them.
#pragma once

#include "core/gnss/types.h"
#include "core/time/gnss_time.h"

namespace canyon {

// GPS Klobuchar model (IS-GPS-200 20.3.3.5.2.5): L1 vertical-to-slant ionospheric group delay in
// seconds for a receiver at geodetic (lat_rad, lon_rad) looking at (az_rad, el_rad) at GPST t.
// Another frequency f sees delay * (kFreqL1_hz / f)^2 (see iono_frequency_scale). Returns 0 when
// params.valid is false or el_rad <= 0: callers must check params.valid and, with no model,
// budget the whole delay with kIonoUnmodelledSigma_m instead of iono_variance_m2.
double klobuchar_gps_delay_s(const KlobucharParams& params, GnssTime t, double lat_rad,
                             double lon_rad, double az_rad, double el_rad);

// BDS Klobuchar model (BDS-SIS-ICD-B1I 3.0 5.2.4.7): B1I slant ionospheric delay in seconds.
// Pierce point on a 375 km shell over a 6378 km sphere, local time from BDT, night-time
// 5 ns; alpha/beta as broadcast in D1/D2 (RINEX "BDSA"/"BDSB"). Another frequency f sees
// delay * (kFreqB1I_hz / f)^2. Returns 0 when params.valid is false or el_rad <= 0.
double klobuchar_bds_delay_s(const KlobucharParams& params, GnssTime t, double lat_rad,
                             double lon_rad, double az_rad, double el_rad);

// Where a solver's broadcast ionosphere comes from. The GPS Klobuchar model takes the GPS
// coefficients, else QZSS's (LNAV page 18 of a QZS, same model and units), else RTKLIB's default
// set (ion_default in rtkcmn.c, the GPS broadcast of 2004-01-01): RTKLIB's fallback too, so a
// navigation file without coefficients (RTKLIB's convbin often writes none, a short UBX log
// rarely holds page 18) is not silently solved without an ionosphere. BeiDou satellites use the
// BDS coefficients when broadcast, else this GPS-model set.
// (IonoSource in types.h.)
inline constexpr KlobucharParams kDefaultKlobuchar{
    {0.1118e-07, -0.7451e-08, -0.5961e-07, 0.1192e-06},
    {0.1167e+06, -0.2294e+06, -0.1311e+06, 0.1049e+07},
    true};

struct BroadcastIono {
  const KlobucharParams* gps_model = nullptr;  // for every satellite without its own below
  const KlobucharParams* bds = nullptr;        // null when no BDS coefficients
  IonoSource source = IonoSource::kOff;        // of gps_model
};
// The choice above for the coefficients a navigation store holds (pointers into `nav` or to
// kDefaultKlobuchar).
BroadcastIono choose_broadcast_iono(const NavData& nav);

// Ratio by which a dispersive (ionospheric) delay known at from_hz scales to to_hz.
constexpr double iono_frequency_scale(double from_hz, double to_hz) {
  return (from_hz / to_hz) * (from_hz / to_hz);
}

// Saastamoinen slant tropospheric delay in metres with the standard atmosphere (1013.25 hPa,
// 15 C at sea level, -6.5 K/km, relative humidity `humidity`), as RTKLIB's tropmodel so results
// compare with it. Returns 0 for el_rad <= 0 and for heights outside [-100, 10000] m, where the
// standard atmosphere does not hold (e.g. a solver's first iterate at the Earth's centre).
double saastamoinen_delay_m(double lat_rad, double h_m, double el_rad, double humidity = 0.7);

// Error budget for the models above (RTKLIB's ERR_SAAS = 0.3 m zenith, ERR_BRDCI = 50 %).
inline constexpr double kTropoZenithSigma_m = 0.3;
inline constexpr double kIonoBroadcastRelativeSigma = 0.5;
// Sigma of the ionospheric delay when no model is applied (RTKLIB's ERR_ION).
inline constexpr double kIonoUnmodelledSigma_m = 5.0;

// Variance of the Saastamoinen residual: (0.3 / (sin(el) + 0.1))^2 m^2, growing at low elevation.
double tropo_variance_m2(double el_rad);
// Variance of a broadcast-model ionospheric correction of delay_m metres: (0.5 * delay_m)^2.
double iono_variance_m2(double delay_m);

}  // namespace canyon
