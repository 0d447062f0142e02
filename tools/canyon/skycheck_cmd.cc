// `canyon skycheck`: a still sky image (Google Earth's zenith render, resampled into the fisheye
// model), the satellites of a real receiver at that point, the camera's LOS / NLOS class of each
// and their mean C/N0, and a building model's ray cast beside it.
#include "tools/canyon/skycheck_cmd.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "core/vision/cv/sky_segmenter_factory.h"
#include "tools/lib/sky_check.h"

namespace canyon {
namespace {

struct SkycheckArgs {
  SkyCheckOptions o;
  std::string segmenter = "unet";
  std::string model_path = "config/models/skyseg_unet.onnx";
  std::string out_dir;
};

const char* class_name(vision::SkyClass c) {
  return c == vision::SkyClass::kSky ? "LOS" : c == vision::SkyClass::kNonSky ? "NLOS" : "unknown";
}

void print_group(const char* what, const CnoGroup& g) {
  std::printf("%-14s %3d sats  mean C/N0 %6.2f dB-Hz   (%5d obs, %6.2f dB-Hz)\n", what, g.sats,
              g.mean_cn0_dbhz, g.obs, g.obs_mean_cn0_dbhz);
}

int run_skycheck(const SkycheckArgs& a) {
  const SkySegmenterFactory factory = [&a](int w, int h) {
    return vision::make_sky_segmenter(a.segmenter, a.model_path, w, h);
  };
  auto r = run_sky_check(a.o, factory);
  if (!r) {
    std::fprintf(stderr, "canyon skycheck: %s\n", r.error().message.c_str());
    return 1;
  }
  std::printf(
      "sat   epochs  C/N0   az     el    camera (sky/non/unk)   model (clear/blocked/unk)\n");
  for (const SkyCheckSat& s : r->sats) {
    const int m = s.model_class();
    std::printf("%s  %5d  %5.1f  %5.1f  %5.1f  %-7s (%d/%d/%d)   %-7s (%d/%d/%d)\n",
                s.sat.to_string().c_str(), s.epochs, s.mean_cn0_dbhz, s.az_deg, s.el_deg,
                class_name(s.camera_class()), s.camera_sky, s.camera_nonsky, s.camera_unknown,
                m > 0   ? "LOS"
                : m < 0 ? "NLOS"
                        : "unknown",
                s.model_clear, s.model_blocked, s.model_unknown);
  }
  std::printf("segmenter %s, %d epochs, sky fraction of the covered image %.3f\n",
              r->segmenter.c_str(), r->epochs, r->sky_fraction);
  print_group("camera LOS", r->camera_los);
  print_group("camera NLOS", r->camera_nlos);
  print_group("camera unknown", r->camera_unknown);
  std::printf("camera LOS - NLOS: %.2f dB (satellite means), %.2f dB (observations)\n",
              r->camera_los.mean_cn0_dbhz - r->camera_nlos.mean_cn0_dbhz,
              r->camera_los.obs_mean_cn0_dbhz - r->camera_nlos.obs_mean_cn0_dbhz);
  if (!a.o.scene_path.empty()) {
    std::printf("model: %d buildings, ground %.2f m ellipsoidal, antenna %.2f m above it\n",
                r->buildings, r->ground_h_m, a.o.antenna_height_m);
    print_group("model LOS", r->model_los);
    print_group("model NLOS", r->model_nlos);
    std::printf("model LOS - NLOS: %.2f dB; camera vs model: %d agree, %d disagree (%.1f %%)\n",
                r->model_los.mean_cn0_dbhz - r->model_nlos.mean_cn0_dbhz, r->agree, r->disagree,
                100.0 * r->agree / std::max(1, r->agree + r->disagree));
  }
  if (!a.out_dir.empty()) {
    std::filesystem::create_directories(a.out_dir);
    const std::filesystem::path d(a.out_dir);
    const bool ok =
        cv::imwrite((d / "fisheye.png").string(), r->fisheye_bgr) &&
        cv::imwrite((d / ("mask_" + r->segmenter + ".png")).string(), r->mask) &&
        cv::imwrite((d / ("overlay_" + r->segmenter + ".png")).string(), sky_check_overlay(*r));
    if (!ok) {
      std::fprintf(stderr, "canyon skycheck: cannot write into %s\n", a.out_dir.c_str());
      return 1;
    }
  }
  return 0;
}

}  // namespace

void add_skycheck_command(CLI::App& app) {
  auto args = std::make_shared<SkycheckArgs>();
  SkyCheckOptions& o = args->o;
  CLI::App* cmd = app.add_subcommand(
      "skycheck",
      "real static sky-camera check: satellites of a real receiver projected into a still sky "
      "image (Google Earth zenith render -> fisheye), camera LOS/NLOS vs C/N0, and a building "
      "model beside it");
  cmd->add_option("--obs", o.obs_path, "Receiver observations (RINEX / UBX / RTCM3, .gz ok)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--nav", o.nav_paths, "Broadcast navigation file(s)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--image", o.image_path, "Pinhole zenith render (Google Earth)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--kml", o.kml_path,
                  "Its Google Earth tour KML (<Camera>: position, angles, FOV)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--fishcam", o.fishcam_path, "Fisheye model to resample into (fishcam.xml)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_flag("!--fishcam-scale", o.fill_circle,
                "Keep fishcam.xml's own r(el) instead of scaling the lens so the render fills the "
                "image circle");
  cmd->add_option("--scene", o.scene_path, "Building model (.obj LOD1 mesh or .kml; .gz ok)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--epsg", o.epsg, "OBJ projected CRS (PLATEAU Tokyo: 6677)")
      ->capture_default_str();
  cmd->add_option("--geoid-offset", o.geoid_offset_m, "OBJ: geoid undulation N (m)")
      ->check(CLI::Range(-120.0, 120.0))
      ->capture_default_str();
  cmd->add_option("--antenna-height", o.antenna_height_m, "Antenna above the model's ground (m)")
      ->check(CLI::Range(0.0, 300.0))
      ->capture_default_str();
  cmd->add_option("--min-el", o.min_el_deg, "Ignore satellites below (deg)")
      ->check(CLI::Range(-10.0, 90.0))
      ->capture_default_str();
  cmd->add_option("--mask-margin", o.camera.mask_margin_px, "Mask-edge margin (px)")
      ->check(CLI::Range(0.0, 50.0))
      ->capture_default_str();
  cmd->add_option("--heading-sigma", o.camera.heading_sigma_deg,
                  "1-sigma heading error grown into the margin (deg)")
      ->check(CLI::Range(0.0, 30.0))
      ->capture_default_str();
  cmd->add_option("--segmenter", args->segmenter, "unet or otsu (Otsu-blue)")
      ->check(CLI::IsMember({"unet", "otsu"}))
      ->capture_default_str();
  cmd->add_option("--skyseg-model", args->model_path, "--segmenter unet: the ONNX model")
      ->capture_default_str();
  cmd->add_option("--out-dir", args->out_dir,
                  "Write fisheye.png, mask_SEG.png and overlay_SEG.png (the satellites drawn)");
  cmd->callback([args] {
    const int rc = run_skycheck(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
