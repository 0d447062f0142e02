// Parameter tables and validation of the NLOS options.
#include "core/nlos/nlos_options.h"

#include <array>

namespace canyon {
namespace {

using N = NlosOptions;
constexpr std::array<ParamSpec<NlosOptions>, 12> kNlosParams{{
    {"step_m", "m", 0.05, 10.0, &N::step_m, false,
     "Delta d_pix: spacing of the search points along a ray (<= 2 x search_radius_m)"},
    {"search_radius_m", "m", 0.05, 10.0, &N::search_radius_m, false,
     "neighbourhood radius of a search point (HDL-32E ring spacing is 1.16 m at 50 m)"},
    {"neighbour_threshold", "1", 0.0, 1000.0, &N::neighbour_threshold, true,
     "N_thres: blocked when more than this many map points are within the radius"},
    {"max_distance_m", "m", 1.0, 500.0, &N::max_distance_m, false,
     "D_thres: a ray clear this far is LOS (HDL-32E usable range ~100 m)"},
    {"azimuth_resolution_deg", "deg", 0.1, 10.0, &N::azimuth_resolution_deg, false,
     "alpha_res: azimuth step of the reflector search"},
    {"specular_tolerance_deg", "deg", 0.1, 30.0, &N::specular_tolerance_deg, false,
     "largest angle between a candidate's arrival direction and the specular direction"},
    {"fnlos_weight_scale", "1", 0.0, 1.0, &N::fnlos_weight_scale, false,
     "K_w: weight factor of NLOS signals without a reflector (FNLOS)"},
    {"cnlos_weight_scale", "1", 0.0, 1.0, &N::cnlos_weight_scale, false,
     "weight factor of corrected NLOS signals (CNLOS) in cr-wls"},
    {"max_reflection_loss_db", "dB", 0.0, 40.0, &N::max_reflection_loss_db, false,
     "most one reflection takes from C/N0; weaker blocked signals are FNLOS (0 = off)"},
    {"antenna_x_m", "m", -10.0, 10.0, &N::antenna_x_m, false,
     "antenna phase centre minus LiDAR centre, LiDAR body x"},
    {"antenna_y_m", "m", -10.0, 10.0, &N::antenna_y_m, false,
     "antenna phase centre minus LiDAR centre, LiDAR body y"},
    {"antenna_z_m", "m", -10.0, 10.0, &N::antenna_z_m, false,
     "antenna phase centre minus LiDAR centre, LiDAR body z"},
}};

using W = WeightingOptions;
constexpr std::array<ParamSpec<WeightingOptions>, 5> kWeightingParams{{
    {"cn0_threshold_dbhz", "dB-Hz", 20.0, 70.0, &W::cn0_threshold_dbhz, false,
     "T (Eq. 12): above it C/N0 no longer improves the measurement"},
    {"cn0_slope_db", "dB", 1.0, 100.0, &W::cn0_slope_db, false,
     "a (Eq. 12): C/N0 change that scales the variance tenfold"},
    {"cn0_low_factor", "1", 1.0, 1000.0, &W::cn0_low_factor, false,
     "A (Eq. 12): variance factor at C/N0 = F (zenith)"},
    {"cn0_low_dbhz", "dB-Hz", 0.0, 69.0, &W::cn0_low_dbhz, false,
     "F (Eq. 12): C/N0 at which the factor equals A (must be below T)"},
    {"cn0_zenith_sigma_m", "m", 0.01, 100.0, &W::cn0_zenith_sigma_m, false,
     "code sigma of a zenith satellite at C/N0 >= T"},
}};

}  // namespace

std::span<const ParamSpec<NlosOptions>> nlos_params() { return kNlosParams; }
std::span<const ParamSpec<WeightingOptions>> cn0_weighting_params() { return kWeightingParams; }

bool NlosOptions::is_valid(std::string* error) const {
  if (!check_params(*this, nlos_params(), error)) return false;
  if (step_m > 2.0 * search_radius_m) {
    if (error != nullptr) {
      char buf[160];
      std::snprintf(buf, sizeof(buf),
                    "step_m: %g outside [0.05, %g] m (at most 2 x search_radius_m, or a surface "
                    "can fall between two search points)",
                    step_m, 2.0 * search_radius_m);
      *error = buf;
    }
    return false;
  }
  return true;
}

}  // namespace canyon
