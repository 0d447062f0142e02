// The sky segmenter by name.
#include "core/vision/cv/sky_segmenter_factory.h"

#include "core/vision/cv/unet_sky_segmenter.h"
#include "core/vision/otsu_sky_segmenter.h"

namespace canyon::vision {

Result<std::unique_ptr<SkySegmenter>> make_sky_segmenter(std::string_view method,
                                                         const std::string& model_path, int width,
                                                         int height) {
  if (method == "otsu") {
    return std::unique_ptr<SkySegmenter>(
        std::make_unique<OtsuSkySegmenter>(OtsuOptions{width, height, {}}));
  }
  if (method != "unet") {
    return Error{"segmenter '" + std::string(method) + "' is not one of unet, otsu"};
  }
  UnetOptions u;
  u.model_path = model_path;
  u.width = width;
  u.height = height;
  auto seg = UnetSkySegmenter::create(u);
  if (!seg) return seg.error();
  return std::unique_ptr<SkySegmenter>(std::move(*seg));
}

}  // namespace canyon::vision
