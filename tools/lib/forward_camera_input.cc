// The forward camera's folder (see forward_camera_input.h).
#include "tools/lib/forward_camera_input.h"

#include <cstdlib>

#include "core/time/gnss_time.h"
#include "drivers/camera/feature_csv.h"
#include "drivers/io/file_reader.h"

namespace canyon {

std::int64_t unix_utc_to_gpst_ns(std::int64_t unix_ns) {
  constexpr std::int64_t kUnixToGpsEpochNs = 315'964'800LL * kNsPerSecond;
  return utc_ns_to_gpst(unix_ns - kUnixToGpsEpochNs).ns;
}

Result<ForwardCameraInput> load_forward_camera_dir(const std::string& dir) {
  ForwardCameraInput in;
  Result<CameraCalibration> cal = load_camera_yaml(dir + "/camera.yaml");
  if (!cal) return cal.error();
  in.calibration = *cal;
  const std::string path = dir + "/features.csv";
  Result<std::string> text = read_file(path);
  if (!text) return text.error();
  FeatureCsvParser parser;
  parser.feed(*text, &in.frames);
  parser.finish(&in.frames);
  in.bad_lines = parser.bad_lines();
  in.first_bad = parser.first_bad();
  if (in.frames.empty()) return Error{path + ": no feature frames"};
  for (vision::FeatureFrame& f : in.frames) f.t_ns = unix_utc_to_gpst_ns(f.t_ns);
  return in;
}

std::size_t nearest_frame(const std::vector<vision::FeatureFrame>& frames, std::size_t from,
                          std::int64_t t_ns) {
  if (from >= frames.size()) return frames.size();
  std::size_t i = from;
  while (i + 1 < frames.size() &&
         std::llabs(frames[i + 1].t_ns - t_ns) <= std::llabs(frames[i].t_ns - t_ns)) {
    ++i;
  }
  return i;
}

}  // namespace canyon
