// Parameters of LiDAR-map NLOS detection, reflector search and remodeling (seed Eq. 3-6, 11).
#pragma once

#include <cstdio>
#include <span>
#include <string>

#include "core/common/param_spec.h"
#include "core/gnss/weighting.h"

namespace canyon {

// All lengths in metres in the map frame (ENU axes, origin at the newest LiDAR centre).
struct NlosOptions {
  // Delta d_pix (Eq. 3-5): distance between search points along a ray. A surface cannot be
  // stepped over as long as step_m <= 2 * search_radius_m (some sample then lies within
  // search_radius_m of any plane the ray crosses); a finer step only costs queries, since the
  // classification cannot resolve detail smaller than the radius anyway.
  double step_m = 1.0;
  // Neighbourhood radius of a search point. HDL-32E rings are 1.33 deg apart: 1.16 m at 50 m,
  // so a 1 m sphere straddling a facade at that range holds points of at least one ring even
  // in a single scan; the sliding-window map is denser still.
  double search_radius_m = 1.0;
  // N_thres: a search point is blocked when MORE than this many map points lie within the
  // radius. 3 ignores isolated returns (rain, dust, a cable, a mis-registered point) while a
  // facade at 50 m gives tens of points per sphere after 0.2-0.5 m voxel filtering.
  double neighbour_threshold = 3.0;
  // D_thres: a ray that has travelled this far without a block is LOS. The HDL-32E's usable
  // range is ~100 m and the map holds few points beyond it; a 35 m building 100 m away only
  // blocks below 19 deg.
  double max_distance_m = 100.0;
  // alpha_res: azimuth step of the reflector search at the satellite's elevation. 2 deg is
  // 0.35 m across a facade 10 m away and 1 m at 30 m, within the 2 m diameter of the search
  // sphere, so no facade patch wider than that is skipped. The step does not bias the delay:
  // the candidate found is replaced by the exact mirror ray off the fitted facade (reflect.h).
  // 1 deg doubles the cost for pillars and narrow reflectors only.
  double azimuth_resolution_deg = 2.0;
  // Largest angle between the arrival direction of a candidate reflection and the exact
  // specular direction off the facade found at the candidate (estimated normal). Covers half
  // an azimuth step, the normal's estimation error and facade roughness (window recesses,
  // balconies tilt the local surface by a few degrees); beyond it the candidate cannot send
  // the satellite's signal to the antenna and is rejected.
  double specular_tolerance_deg = 3.0;
  // K_w (Eq. 11): weight factor of an NLOS signal whose reflector was not found (FNLOS). Its
  // excess delay is unknown and typically 2 D cos(el) for a facade D = 10-30 m away, i.e.
  // tens of metres, against the few metres the LOS model expects: a weight of 0.1 widens its
  // sigma by sqrt(10) = 3.2 so it still helps geometry without pulling the fix.
  double fnlos_weight_scale = 0.1;
  // Weight factor of a corrected NLOS signal (CNLOS) in cr-wls. The seed weighs it as LOS (1).
  double cnlos_weight_scale = 1.0;
  // Most a single specular reflection takes from a signal's C/N0 (the facade's Fresnel loss
  // plus the RHCP antenna's rejection of the reversed polarisation). A blocked signal weaker
  // than the learned LOS level at its elevation (LosCn0Level) by more than this came by a longer
  // route (two facades, a roof edge, foliage) than the one bounce the reflector search models,
  // so it is FNLOS without a search. 0 = off, the default: the loss is the antenna's and the
  // facades', so set it from a characterisation. Measured: with the simulator's 7 dB per
  // bounce, 10 dB takes canyon 1's CR-WLS from 6.53 to 6.13 m (0.74 -> 0.70 x WLS); on the real
  // UrbanNav TST drive (u-blox patch antenna) the LiDAR-detected NLOS sit 6-15 dB (quartiles)
  // below the learned level, so 10 dB also drops good corrections (7.09 -> 7.25 m) and 15 dB
  // changes nothing (7.11 m).
  double max_reflection_loss_db = 0.0;
  // GNSS antenna phase centre relative to the LiDAR centre in the LiDAR body frame (rotated to
  // ENU with the map pose). The seed starts the search at the LiDAR centre (all zero); a
  // roof-mounted antenna 0.3 m beside the LiDAR is a typical offset.
  double antenna_x_m = 0.0;
  double antenna_y_m = 0.0;
  double antenna_z_m = 0.0;

  // "key: value outside [min, max] unit" for the first bad field (Ceres-style), plus the
  // step/radius coupling above.
  bool is_valid(std::string* error) const;
};

// Config tables (key with unit suffix, unit, range, doc): section "nlos".
std::span<const ParamSpec<NlosOptions>> nlos_params();
// Eq. 12's T, a, A, F and the zenith sigma (WeightingOptions has no table of its own yet).
std::span<const ParamSpec<WeightingOptions>> cn0_weighting_params();

}  // namespace canyon
