// The real static sky-camera check: see sky_check.h.
#include "tools/lib/sky_check.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "core/geo/geodesy.h"
#include "core/gnss/constants.h"
#include "core/gnss/ephemeris.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/rinex_files.h"
#include "tools/lib/obs_input.h"
#include "tools/sim/building_import.h"
#include "tools/sim/scene.h"

namespace canyon {
namespace {

constexpr double kDeg = M_PI / 180.0;

// The text between <tag> and </tag> after `from`; npos-safe.
std::optional<std::string_view> tag_text(std::string_view text, std::string_view tag,
                                         std::size_t from = 0) {
  std::string open(1, '<');
  open.append(tag).push_back('>');
  std::string close = open;
  close.insert(1, 1, '/');
  const std::size_t a = text.find(open, from);
  if (a == std::string_view::npos) return std::nullopt;
  const std::size_t b = text.find(close, a + open.size());
  if (b == std::string_view::npos) return std::nullopt;
  return text.substr(a + open.size(), b - a - open.size());
}

// Comma-separated numbers ("0, 300"); empty on a bad one.
std::vector<double> numbers(std::string_view s) {
  std::vector<double> out;
  std::string buf(s);
  const char* p = buf.c_str();
  for (;;) {
    char* end = nullptr;
    const double v = std::strtod(p, &end);
    if (end == p) break;
    out.push_back(v);
    p = end;
    while (*p == ' ' || *p == ',' || *p == '\t' || *p == '\n' || *p == '\r') ++p;
    if (*p == '\0') return out;
  }
  return {};
}

Result<double> one_number(std::string_view text, std::string_view tag, const std::string& name,
                          std::size_t from = 0) {
  const auto t = tag_text(text, tag, from);
  if (!t) return Error{name + ": no <" + std::string(tag) + ">"};
  const std::vector<double> v = numbers(*t);
  if (v.size() != 1) return Error{name + ": <" + std::string(tag) + "> is not one number"};
  return v.front();
}

// The satellite's L1-family signal with a C/N0 (L1 C/A, E1, B1I, G1: the bands above 1.5 GHz;
// RINEX 3.02 files read BeiDou's B1I as band 2): its index, or -1 when it has none this epoch
// (no fall-back to L2 / L5, whose C/N0 is another scale).
int l1_signal(const SatObs& s) {
  for (int i = 0; i < s.n_signals; ++i) {
    const SignalObs& g = s.signals[i];
    if (g.cn0_dbhz > 0.0 && carrier_frequency_hz(s.sat.sys, g.band) > 1.5e9) return i;
  }
  return -1;
}

struct GroupSum {
  int sats = 0, obs = 0;
  double sat_sum = 0.0, obs_sum = 0.0;
  void add(const SkyCheckSat& s, double obs_cn0_sum, int n_obs) {
    ++sats;
    sat_sum += s.mean_cn0_dbhz;
    obs += n_obs;
    obs_sum += obs_cn0_sum;
  }
  CnoGroup group() const {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return CnoGroup{sats, sats > 0 ? sat_sum / sats : nan, obs, obs > 0 ? obs_sum / obs : nan};
  }
};

// The model's say on one ray: -1 blocked, +1 clear, 0 the ray leaves the model's extent below
// its highest roof (what stands beyond is not in the model).
int model_ray(const sim::Scene& scene, const Eigen::Vector3d& p, const Eigen::Vector3d& d,
              const Eigen::Vector2d& lo, const Eigen::Vector2d& hi, double max_roof_m) {
  if (scene.blocked(p, d, 1e6, 0.0)) return -1;
  const double dh = std::hypot(d.x(), d.y());
  if (dh < 1e-9) return 1;
  double s_exit = std::numeric_limits<double>::infinity();  // along d
  for (int k = 0; k < 2; ++k) {
    if (std::abs(d[k]) < 1e-12) continue;
    const double bound = d[k] > 0 ? hi[k] : lo[k];
    s_exit = std::min(s_exit, (bound - p[k]) / d[k]);
  }
  const double z_exit = p.z() + std::max(0.0, s_exit) * d.z();
  return z_exit >= max_roof_m ? 1 : 0;
}

}  // namespace

Result<GeCameraView> parse_ge_camera_kml(std::string_view text, const std::string& name) {
  const std::size_t cam = text.find("<Camera>");
  if (cam == std::string_view::npos) return Error{name + ": no <Camera>"};
  GeCameraView v;
  const std::pair<const char*, double*> fields[] = {{"longitude", &v.lon_deg},
                                                    {"latitude", &v.lat_deg},
                                                    {"altitude", &v.alt_m},
                                                    {"heading", &v.heading_deg},
                                                    {"tilt", &v.tilt_deg}};
  for (const auto& [tag, out] : fields) {
    auto x = one_number(text, tag, name, cam);
    if (!x) return x.error();
    *out = *x;
  }
  if (tag_text(text, "roll", cam)) {
    auto r = one_number(text, "roll", name, cam);
    if (!r) return r.error();
    v.roll_deg = *r;
  }
  if (tag_text(text, "gx:horizFov", cam)) {
    auto f = one_number(text, "gx:horizFov", name, cam);
    if (!f) return f.error();
    v.horiz_fov_deg = *f;
  }
  if (!(v.horiz_fov_deg > 0.0 && v.horiz_fov_deg < 180.0)) {
    return Error{name + ": gx:horizFov " + std::to_string(v.horiz_fov_deg) +
                 " outside (0, 180) deg"};
  }
  return v;
}

Result<Eigen::Matrix3d> ge_camera_to_enu(const GeCameraView& view) {
  if (view.roll_deg != 0.0)
    return Error{"roll: " + std::to_string(view.roll_deg) + " outside [0, 0] deg (level only)"};
  const double h = view.heading_deg * kDeg, t = view.tilt_deg * kDeg;
  const Eigen::Vector3d x(std::cos(h), -std::sin(h), 0.0);
  const Eigen::Vector3d heading(std::sin(h), std::cos(h), 0.0);
  const Eigen::Vector3d z = std::cos(t) * Eigen::Vector3d(0, 0, -1) + std::sin(t) * heading;
  Eigen::Matrix3d r;
  r.col(0) = x;
  r.col(1) = z.cross(x);
  r.col(2) = z;
  return r;
}

Result<vision::FisheyeOptions> parse_fishcam_xml(std::string_view text, const std::string& name) {
  vision::FisheyeOptions o;
  o.model = vision::FisheyeModel::kEquidistant;
  auto w = one_number(text, "width", name);
  auto h = one_number(text, "hight", name);  // sic: the example's spelling
  if (!h) h = one_number(text, "height", name);
  auto xc = one_number(text, "xc", name);
  auto yc = one_number(text, "yc", name);
  auto deg = one_number(text, "degree", name);
  for (const Result<double>* r : {&w, &h, &xc, &yc, &deg}) {
    if (!*r) return r->error();
  }
  if (*deg != 1.0) {
    return Error{name + ": degree " + std::to_string(*deg) +
                 " outside [1, 1] (only the equidistant r(el) is a model here)"};
  }
  const auto rt = tag_text(text, "r"), et = tag_text(text, "el");
  if (!rt || !et) return Error{name + ": no <r> / <el>"};
  const std::vector<double> r = numbers(*rt), el = numbers(*et);
  if (r.size() < 2 || r.size() != el.size())
    return Error{name + ": <r> and <el> need the same count (>= 2) of numbers"};
  // Least-squares line r = a el + b.
  double se = 0, sr = 0, see = 0, ser = 0;
  const double n = static_cast<double>(r.size());
  for (std::size_t i = 0; i < r.size(); ++i) {
    se += el[i], sr += r[i], see += el[i] * el[i], ser += el[i] * r[i];
  }
  const double a = (n * ser - se * sr) / (n * see - se * se);
  const double b = (sr - a * se) / n;
  if (std::abs(a * 90.0 + b) > 0.5) {
    return Error{name + ": r(el 90) = " + std::to_string(a * 90.0 + b) +
                 " px, not the image centre (not an upward equidistant lens)"};
  }
  o.width_px = *w;
  o.height_px = *h;
  o.cx_px = *xc - 1.0;  // MATLAB's 1-based pixel grid
  o.cy_px = *yc - 1.0;
  o.f_px = -a / kDeg;  // px per rad of zenith angle
  // The lens down to the lowest elevation the pairs reach (el 0: 180 deg).
  o.fov_deg = std::clamp(2.0 * (90.0 - *std::min_element(el.begin(), el.end())), 180.0, 190.0);
  std::string err;
  if (!o.is_valid(&err)) return Error{name + ": " + err};
  return o;
}

cv::Mat pinhole_to_fisheye(const cv::Mat& pinhole_bgr, double horiz_fov_deg,
                           const vision::FisheyeCamera& fisheye, cv::Mat* covered) {
  const int w = fisheye.width(), h = fisheye.height();
  const double fp = 0.5 * pinhole_bgr.cols / std::tan(0.5 * horiz_fov_deg * kDeg);
  const double cxp = 0.5 * (pinhole_bgr.cols - 1), cyp = 0.5 * (pinhole_bgr.rows - 1);
  cv::Mat map_x(h, w, CV_32F, cv::Scalar(-1.0F)), map_y(h, w, CV_32F, cv::Scalar(-1.0F));
  cv::Mat cov(h, w, CV_8U, cv::Scalar(0));
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      Eigen::Vector3d ray;
      if (!fisheye.unproject(u, v, &ray) || ray.z() <= 1e-9) continue;
      const double up = cxp + fp * ray.x() / ray.z();
      const double vp = cyp + fp * ray.y() / ray.z();
      if (up < 0 || vp < 0 || up > pinhole_bgr.cols - 1 || vp > pinhole_bgr.rows - 1) continue;
      map_x.at<float>(v, u) = static_cast<float>(up);
      map_y.at<float>(v, u) = static_cast<float>(vp);
      cov.at<std::uint8_t>(v, u) = 255;
    }
  }
  cv::Mat out;
  cv::remap(pinhole_bgr, out, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
            cv::Scalar(0, 0, 0));
  if (covered != nullptr) *covered = cov;
  return out;
}

vision::SkyClass SkyCheckSat::camera_class() const {
  if (camera_sky > camera_nonsky && camera_sky > camera_unknown) return vision::SkyClass::kSky;
  if (camera_nonsky > camera_sky && camera_nonsky > camera_unknown)
    return vision::SkyClass::kNonSky;
  return vision::SkyClass::kUnknown;
}

int SkyCheckSat::model_class() const {
  if (model_clear > model_blocked && model_clear > model_unknown) return 1;
  if (model_blocked > model_clear && model_blocked > model_unknown) return -1;
  return 0;
}

Result<SkyCheckResult> run_sky_check(const SkyCheckOptions& o, const SkySegmenterFactory& factory) {
  auto kml = read_file(o.kml_path);
  if (!kml) return kml.error();
  auto view = parse_ge_camera_kml(*kml, o.kml_path);
  if (!view) return view.error();
  auto cam_to_enu = ge_camera_to_enu(*view);
  if (!cam_to_enu) return Error{o.kml_path + ": " + cam_to_enu.error().message};
  auto xml = read_file(o.fishcam_path);
  if (!xml) return xml.error();
  auto fo = parse_fishcam_xml(*xml, o.fishcam_path);
  if (!fo) return fo.error();
  if (o.fill_circle) {
    // The render's horizontal half field of view on the inscribed circle's radius.
    fo->f_px = 0.5 * std::min(fo->width_px, fo->height_px) / (0.5 * view->horiz_fov_deg * kDeg);
  }
  auto camera = vision::FisheyeCamera::create(*fo);
  if (!camera) return camera.error();
  const cv::Mat pinhole = cv::imread(o.image_path, cv::IMREAD_COLOR);
  if (pinhole.empty()) return Error{"cannot read image " + o.image_path};

  SkyCheckResult res;
  res.fisheye_bgr = pinhole_to_fisheye(pinhole, view->horiz_fov_deg, *camera, &res.covered);
  auto seg = factory(camera->width(), camera->height());
  if (!seg) return seg.error();
  res.segmenter = std::string((*seg)->name());
  res.mask = cv::Mat(res.fisheye_bgr.size(), CV_8U, cv::Scalar(0));
  const vision::ImageView iv{res.fisheye_bgr.cols, res.fisheye_bgr.rows, res.fisheye_bgr.channels(),
                             static_cast<std::ptrdiff_t>(res.fisheye_bgr.step[0]),
                             res.fisheye_bgr.data};
  const vision::MaskView mv{res.mask.cols, res.mask.rows,
                            static_cast<std::ptrdiff_t>(res.mask.step[0]), res.mask.data};
  if (const vision::SegmentStatus st = (*seg)->segment(iv, mv); st != vision::SegmentStatus::kOk)
    return Error{o.image_path + ": segmentation: " + std::string(vision::to_string(st))};
  cv::bitwise_and(res.mask, res.covered, res.mask);  // what the render does not show is no sky
  res.sky_fraction =
      cv::countNonZero(res.mask) / static_cast<double>(cv::countNonZero(res.covered));

  // The model, its ground at the point and its extent.
  std::optional<sim::Scene> scene;
  Eigen::Vector2d lo(0, 0), hi(0, 0);
  double max_roof_m = 0.0;
  const double lat = view->lat_deg * kDeg, lon = view->lon_deg * kDeg;
  Eigen::Vector3d antenna_m(0, 0, o.antenna_height_m);
  if (!o.scene_path.empty()) {
    const Eigen::Vector3d origin0(lat, lon, o.geoid_offset_m);
    auto rep = o.scene_path.find(".obj") != std::string::npos
                   ? sim::read_obj_buildings(o.scene_path, o.epsg, origin0, o.geoid_offset_m)
                   : sim::read_kml_buildings(o.scene_path, origin0);
    if (!rep) return rep.error();
    std::vector<double> bases;
    for (const sim::ImportedBuilding& b : rep->buildings) {
      if (!std::isfinite(b.base_h_m)) continue;
      double dmin = std::numeric_limits<double>::infinity();
      for (const Eigen::Vector2d& v : b.building.footprint_m) dmin = std::min(dmin, v.norm());
      if (dmin <= o.ground_radius_m) bases.push_back(b.base_h_m);
    }
    res.ground_h_m = origin0.z();
    if (!bases.empty()) {
      std::nth_element(bases.begin(), bases.begin() + bases.size() / 2, bases.end());
      res.ground_h_m = bases[bases.size() / 2];
    }
    sim::Scenario sc;
    lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
    hi = -lo;
    for (const sim::ImportedBuilding& b : rep->buildings) {
      sim::Building bb = b.building;
      bb.height_m -= res.ground_h_m - origin0.z();  // heights above the point's ground
      for (const Eigen::Vector2d& v : bb.footprint_m) lo = lo.cwiseMin(v), hi = hi.cwiseMax(v);
      if (bb.height_m <= 0.0) continue;
      max_roof_m = std::max(max_roof_m, bb.height_m);
      sc.buildings.push_back(std::move(bb));
    }
    res.buildings = static_cast<int>(sc.buildings.size());
    scene.emplace(sc);
  }

  auto obs = load_obs_input(o.obs_path);
  if (!obs) return obs.error();
  auto nav = load_nav_files(o.nav_paths);
  if (!nav) return nav.error();
  const EphemerisStore eph(std::move(*nav));
  const double rcv_h =
      scene ? res.ground_h_m + o.antenna_height_m
            : (obs->approx_pos_m.norm() > 1e6 ? geo::ecef_to_llh(obs->approx_pos_m).z() : 0.0);
  const Eigen::Vector3d rcv = geo::llh_to_ecef(Eigen::Vector3d(lat, lon, rcv_h));

  SkyMaskInput in;
  in.mask = vision::SkyMaskView{res.mask.data, res.mask.cols, res.mask.rows, res.mask.step[0]};
  in.camera = &*camera;
  in.camera_to_body = *cam_to_enu;  // body = ENU: the still camera's own frame
  in.body_to_enu = Eigen::Quaterniond::Identity();
  // The part of the fisheye the render covers: a satellite whose whole disc is not inside it is
  // unknown to the camera (not non-sky).
  SkyMaskInput cover = in;
  cover.mask = vision::SkyMaskView{res.covered.data, res.covered.cols, res.covered.rows,
                                   res.covered.step[0]};
  CameraNlosOptions all_covered = o.camera;
  all_covered.min_class_fraction = 1.0;

  struct Acc {
    SkyCheckSat s;
    std::vector<std::pair<double, int>> obs;  // (cn0, camera class) per epoch
    std::vector<std::pair<double, double>> azel;
    std::vector<int> model;
  };
  std::map<SatId, Acc> acc;
  res.epochs = static_cast<int>(obs->epochs.size());
  for (const ObsEpoch& ep : obs->epochs) {
    for (const SatObs& so : ep.sats) {
      const int k = l1_signal(so);
      if (k < 0) continue;
      const double cn0 = so.signals[k].cn0_dbhz;
      const double pr_m = so.signals[k].pseudorange_m;
      // Transmission time from the pseudorange (a typical 75 ms transit when it has none).
      const double transit_s = std::isfinite(pr_m) && pr_m > 1e6 ? pr_m / kSpeedOfLight_m_s : 0.075;
      const GnssTime t_tx = ep.t.plus_s(-transit_s);
      const auto st = eph.compute(so.sat, t_tx);
      if (!st) continue;
      const geo::AzEl ae = geo::azimuth_elevation(rcv, st->pos_m);
      if (ae.el_rad < o.min_el_deg * kDeg) continue;
      Acc& a = acc[so.sat];
      a.s.sat = so.sat;
      const vision::SatDirection dir{ae.az_rad, ae.el_rad};
      const vision::SkyClass c = classify_sky(cover, dir, all_covered) == vision::SkyClass::kSky
                                     ? classify_sky(in, dir, o.camera)
                                     : vision::SkyClass::kUnknown;
      (c == vision::SkyClass::kSky      ? a.s.camera_sky
       : c == vision::SkyClass::kNonSky ? a.s.camera_nonsky
                                        : a.s.camera_unknown)++;
      a.obs.emplace_back(cn0, static_cast<int>(c));
      a.azel.emplace_back(ae.az_rad, ae.el_rad);
      int m = 0;
      if (scene) {
        m = model_ray(*scene, antenna_m, vision::enu_from_az_el(ae.az_rad, ae.el_rad), lo, hi,
                      max_roof_m);
      }
      (m > 0 ? a.s.model_clear : m < 0 ? a.s.model_blocked : a.s.model_unknown)++;
      a.model.push_back(m);
    }
  }

  GroupSum los, nlos, unk, mlos, mnlos;
  for (auto& [id, a] : acc) {
    SkyCheckSat& s = a.s;
    s.epochs = static_cast<int>(a.obs.size());
    double sum = 0.0;
    for (const auto& [cn0, c] : a.obs) sum += cn0;
    s.mean_cn0_dbhz = sum / s.epochs;
    const auto& mid = a.azel[a.azel.size() / 2];
    s.az_deg = mid.first / kDeg;
    s.el_deg = mid.second / kDeg;
    const vision::Pixel px =
        vision::project_az_el(*camera, mid.first, mid.second, in.body_to_enu, in.camera_to_body);
    s.u_px = px.u_px;
    s.v_px = px.v_px;
    s.in_image = px.in_image;
    const vision::SkyClass cc = s.camera_class();
    (cc == vision::SkyClass::kSky      ? los
     : cc == vision::SkyClass::kNonSky ? nlos
                                       : unk)
        .add(s, sum, s.epochs);
    const int mc = s.model_class();
    if (mc > 0) mlos.add(s, sum, s.epochs);
    if (mc < 0) mnlos.add(s, sum, s.epochs);
    if (mc != 0 && cc != vision::SkyClass::kUnknown)
      ++(((mc > 0) == (cc == vision::SkyClass::kSky)) ? res.agree : res.disagree);
    res.sats.push_back(s);
  }
  res.camera_los = los.group();
  res.camera_nlos = nlos.group();
  res.camera_unknown = unk.group();
  res.model_los = mlos.group();
  res.model_nlos = mnlos.group();
  return res;
}

cv::Mat sky_check_overlay(const SkyCheckResult& r) {
  cv::Mat out = r.fisheye_bgr.clone();
  cv::Mat tint(out.size(), out.type(), cv::Scalar(255, 160, 0));
  cv::Mat blend;
  cv::addWeighted(out, 0.6, tint, 0.4, 0.0, blend);
  blend.copyTo(out, r.mask);
  for (const SkyCheckSat& s : r.sats) {
    if (!s.in_image) continue;
    const vision::SkyClass c = s.camera_class();
    const cv::Scalar col = c == vision::SkyClass::kSky      ? cv::Scalar(0, 220, 0)
                           : c == vision::SkyClass::kNonSky ? cv::Scalar(0, 0, 255)
                                                            : cv::Scalar(0, 230, 230);
    const cv::Point p(static_cast<int>(std::lround(s.u_px)), static_cast<int>(std::lround(s.v_px)));
    cv::circle(out, p, 7, col, 2, cv::LINE_AA);
    char label[48];
    std::snprintf(label, sizeof(label), "%s %.0f", s.sat.to_string().c_str(), s.mean_cn0_dbhz);
    cv::putText(out, label, p + cv::Point(9, 4), cv::FONT_HERSHEY_SIMPLEX, 0.4, col, 1,
                cv::LINE_AA);
  }
  return out;
}

}  // namespace canyon
