// The sky segmenter by name, as canyond (estimator.camera_segmenter) and `canyon solve
// --segmenter` pick it: "unet" (OpenCV dnn, the ONNX model at model_path) or "otsu" (Otsu on blue).
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include "core/common/result.h"
#include "core/vision/sky_segmenter.h"

namespace canyon::vision {

// For images of width x height px; an error for another name or a model that does not load.
Result<std::unique_ptr<SkySegmenter>> make_sky_segmenter(std::string_view method,
                                                         const std::string& model_path, int width,
                                                         int height);

}  // namespace canyon::vision
