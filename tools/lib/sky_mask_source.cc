// Sky-mask sources (the simulator's true masks) and the mask-to-epoch association.
#include "tools/lib/sky_mask_source.h"

#include <algorithm>
#include <cstring>
#include <opencv2/core.hpp>
#include <utility>

#include "drivers/camera/frame_pool.h"
#include "drivers/camera/replay_camera.h"
#include "drivers/velodyne/velodyne_time.h"

namespace canyon {

namespace {

// Sidecar times are Unix UTC ns, as lidar.pcap's records: onto GPST as the pcap's are.
std::int64_t sidecar_to_gpst_ns(std::int64_t unix_ns) {
  return utc_ns_to_gpst(unix_ns - kUnixToGpsEpochS * kNsPerSecond).ns;
}

// The frames a sidecar lists ("file,t_ns" in Unix UTC ns), one at a time through a one-slot pool;
// what a frame becomes (a copied mask, a segmenter's output) is the subclass's convert().
class SidecarMaskSource : public SkyMaskSource {
 public:
  SidecarMaskSource(const std::string& dir, const char* sidecar, ImageColor color, int cv_type)
      : dir_(dir),
        sidecar_(sidecar),
        cv_type_(cv_type),
        images_(ImageSequenceOptions{dir, dir + "/" + sidecar, 0, 0, color, false}) {}

  Result<bool> open() {
    if (auto r = images_.open(); !r) return r.error();
    if (images_.type() != cv_type_) {
      return Error{dir_ + "/" + sidecar_ + ": the frames are not " + type_text()};
    }
    if (auto r = start(images_.width(), images_.height()); !r) return r.error();
    pool_ = std::make_unique<FramePool>(1, images_.width(), images_.height(), images_.type());
    return true;
  }

  Result<bool> next(SkyMaskFrame* out) override {
    int slot = FramePool::kNoSlot;
    const FrameStatus st = images_.next(pool_.get(), &slot);
    if (st == FrameStatus::kEnd) return false;
    if (st != FrameStatus::kFrame) return Error{describe() + ": " + images_.last_error()};
    const Frame& f = pool_->frame(slot);
    Result<bool> r = true;
    if (f.image.type() != cv_type_) {
      r = Error{describe() + ": frame " + std::to_string(f.info.index) + " is not " + type_text()};
    } else {
      out->width = f.image.cols;
      out->height = f.image.rows;
      out->pixels.resize(static_cast<std::size_t>(out->width) * out->height);
      out->t_ns = sidecar_to_gpst_ns(f.info.rx_mono_ns);
      r = convert(f, out);
    }
    pool_->release(slot);
    return r;
  }

 protected:
  // Once, with the frames' size, before the first frame.
  virtual Result<bool> start(int /*width*/, int /*height*/) { return true; }
  // out's size, buffer and time are set: its pixels from the frame.
  virtual Result<bool> convert(const Frame& frame, SkyMaskFrame* out) = 0;
  const std::string& dir() const { return dir_; }

 private:
  const char* type_text() const {
    return cv_type_ == CV_8UC1 ? "8-bit single-channel images" : "8-bit colour images";
  }
  std::string dir_;
  const char* sidecar_;
  int cv_type_;
  ImageSequenceSource images_;
  std::unique_ptr<FramePool> pool_;
};

// The simulator's true masks (masks.csv), copied.
class MaskSequenceSource final : public SidecarMaskSource {
 public:
  explicit MaskSequenceSource(const std::string& dir)
      : SidecarMaskSource(dir, "masks.csv", ImageColor::kUnchanged, CV_8UC1) {}
  std::string describe() const override { return "masks:" + dir(); }

 private:
  Result<bool> convert(const Frame& f, SkyMaskFrame* out) override {
    for (int v = 0; v < out->height; ++v) {
      std::memcpy(out->pixels.data() + static_cast<std::size_t>(v) * out->width, f.image.ptr(v),
                  static_cast<std::size_t>(out->width));
    }
    return true;
  }
};

// The camera's images (images.csv), each segmented.
class SegmentedSequenceSource final : public SidecarMaskSource {
 public:
  SegmentedSequenceSource(const std::string& dir, SkySegmenterFactory factory)
      : SidecarMaskSource(dir, "images.csv", ImageColor::kBgr, CV_8UC3),
        factory_(std::move(factory)) {}
  std::string describe() const override {
    return std::string(segmenter_ ? segmenter_->name() : "segmenter") + ":" + dir();
  }

 private:
  Result<bool> start(int width, int height) override {
    auto seg = factory_(width, height);
    if (!seg) return Error{describe() + ": " + seg.error().message};
    segmenter_ = std::move(*seg);
    return true;
  }
  Result<bool> convert(const Frame& f, SkyMaskFrame* out) override {
    const vision::ImageView iv{f.image.cols, f.image.rows, f.image.channels(),
                               static_cast<std::ptrdiff_t>(f.image.step[0]), f.image.data};
    const vision::MaskView mv{out->width, out->height, out->width, out->pixels.data()};
    const vision::SegmentStatus s = segmenter_->segment(iv, mv);
    if (s == vision::SegmentStatus::kOk) return true;
    return Error{describe() + ": image " + std::to_string(f.info.index) + ": " +
                 std::string(vision::to_string(s))};
  }
  SkySegmenterFactory factory_;
  std::unique_ptr<vision::SkySegmenter> segmenter_;
};

}  // namespace

Result<std::unique_ptr<SkyMaskSource>> open_mask_sequence(const std::string& dir) {
  auto s = std::make_unique<MaskSequenceSource>(dir);
  if (auto r = s->open(); !r) return r.error();
  return std::unique_ptr<SkyMaskSource>(std::move(s));
}

Result<std::unique_ptr<SkyMaskSource>> open_segmented_sequence(const std::string& dir,
                                                               SkySegmenterFactory factory) {
  auto s = std::make_unique<SegmentedSequenceSource>(dir, std::move(factory));
  if (auto r = s->open(); !r) return r.error();
  return std::unique_ptr<SkyMaskSource>(std::move(s));
}

Result<std::unique_ptr<CameraAiding>> CameraAiding::create(std::unique_ptr<SkyMaskSource> source,
                                                           const SkyCameraModel& camera,
                                                           std::int64_t max_mask_age_ns) {
  auto cam = vision::FisheyeCamera::create(camera.camera);
  if (!cam) return Error{"sky camera: " + cam.error().message};
  if (max_mask_age_ns < 0) return Error{"sky camera: negative mask age limit"};
  return std::unique_ptr<CameraAiding>(
      new CameraAiding(std::move(source), *cam, camera.camera_to_body.linear(), max_mask_age_ns));
}

CameraAiding::CameraAiding(std::unique_ptr<SkyMaskSource> source,
                           const vision::FisheyeCamera& camera,
                           const Eigen::Matrix3d& camera_to_body, std::int64_t max_age_ns)
    : source_(std::move(source)),
      camera_(camera),
      camera_to_body_(camera_to_body),
      max_age_ns_(max_age_ns) {}

Result<bool> CameraAiding::advance_to(GnssTime t, std::span<const AttitudeSample> attitude,
                                      SkyMaskInput* out) {
  out->mask = vision::SkyMaskView{};
  out->camera = nullptr;
  for (;;) {
    if (!have_pending_ && !at_end_) {
      auto more = source_->next(&pending_);
      if (!more) return more.error();
      if (*more) {
        if (pending_.width != camera_.width() || pending_.height != camera_.height()) {
          return Error{source_->describe() + ": mask " + std::to_string(pending_.width) + " x " +
                       std::to_string(pending_.height) + " px, the camera model's " +
                       std::to_string(camera_.width()) + " x " + std::to_string(camera_.height())};
        }
        have_pending_ = true;
        ++stats_.masks_read;
      } else {
        at_end_ = true;
      }
    }
    if (!have_pending_ || pending_.t_ns > t.ns) break;
    if (have_current_ && !current_used_) ++stats_.masks_unused;
    std::swap(current_, pending_);
    have_current_ = true;
    current_used_ = false;
    have_pending_ = false;
  }
  if (!have_current_) {
    ++stats_.epochs_no_mask;
    return false;
  }
  SkyMaskForEpoch in;
  in.mask = vision::SkyMaskView{current_.pixels.data(), current_.width, current_.height,
                                static_cast<std::size_t>(current_.width)};
  in.mask_t_ns = current_.t_ns;
  in.epoch_ns = t.ns;
  in.max_age_ns = max_age_ns_;
  in.camera = &camera_;
  in.camera_to_body = camera_to_body_;
  switch (sky_mask_for_epoch(in, attitude, out)) {
    case SkyMaskUse::kUsed:
      break;
    case SkyMaskUse::kNoMask:  // not reached: current_ is set
      ++stats_.epochs_no_mask;
      return false;
    case SkyMaskUse::kTooOld:
      ++stats_.epochs_mask_too_old;
      return false;
    case SkyMaskUse::kNoAttitude:
      ++stats_.epochs_no_attitude;
      return false;
  }
  current_used_ = true;
  ++stats_.epochs_with_mask;
  stats_.max_age_used_s = std::max(stats_.max_age_used_s, out->age_s);
  return true;
}

}  // namespace canyon
