// Physical and system constants from the signal-in-space ICDs.
#pragma once

namespace canyon {

inline constexpr double kSpeedOfLight_m_s = 299'792'458.0;
inline constexpr double kOmegaEarth_rad_s = 7.2921151467e-5;    // WGS84 / IS-GPS-200
inline constexpr double kOmegaEarthBds_rad_s = 7.292115e-5;     // CGCS2000 (BDS ICD)
inline constexpr double kOmegaEarthGlo_rad_s = 7.292115e-5;     // PZ-90 (GLONASS ICD)
inline constexpr double kGmGps_m3_s2 = 3.986005e14;             // IS-GPS-200
inline constexpr double kGmGal_m3_s2 = 3.986004418e14;          // Galileo OS SIS ICD
inline constexpr double kGmBds_m3_s2 = 3.986004418e14;          // BDS ICD (CGCS2000)
inline constexpr double kGmGlo_m3_s2 = 3.9860044e14;            // PZ-90
inline constexpr double kGloJ2 = 1.0826257e-3;
inline constexpr double kGloAe_m = 6378136.0;
inline constexpr double kRelativityF_s_sqrtm = -4.442807633e-10;  // -2 sqrt(GM) / c^2 (GPS)

inline constexpr double kFreqL1_hz = 1575.42e6;   // GPS/QZS L1, GAL E1, BDS B1C
inline constexpr double kFreqL2_hz = 1227.60e6;
inline constexpr double kFreqL5_hz = 1176.45e6;   // L5, E5a, B2a
inline constexpr double kFreqE5b_hz = 1207.14e6;  // E5b, BDS B2I/B2b
inline constexpr double kFreqE6_hz = 1278.75e6;
inline constexpr double kFreqB1I_hz = 1561.098e6;
inline constexpr double kFreqB3I_hz = 1268.52e6;
inline constexpr double kFreqGloG1_hz = 1602.0e6;
inline constexpr double kFreqGloG1Step_hz = 0.5625e6;
inline constexpr double kFreqGloG2_hz = 1246.0e6;
inline constexpr double kFreqGloG2Step_hz = 0.4375e6;

}  // namespace canyon
