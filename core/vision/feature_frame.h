// Feature tracks of one camera frame, as a KLT front end gives them: every tracked feature's
// persistent id and its (distorted) pixel. vision::PinholeCamera::normalized turns the pixel into
// the undistorted normalized coordinates the visual factors use.
#pragma once

#include <cstdint>
#include <vector>

namespace canyon::vision {

struct FeatureObservation {
  std::uint64_t track_id = 0;  // persistent while the feature is tracked; a re-detection is new
  double u_px = 0.0, v_px = 0.0;
};

struct FeatureFrame {
  std::int64_t t_ns = 0;  // exposure time (the clock of the source: Unix UTC ns for the sim)
  std::vector<FeatureObservation> features;
};

}  // namespace canyon::vision
