// Sky-camera renders: per-pixel ray casting, procedural sky / facades / foliage, true sky mask.
#include "tools/sim/fisheye_sim.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "drivers/velodyne/velodyne_time.h"
#include "tools/sim/rng.h"

namespace canyon::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDegToRad = kPi / 180.0;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kMaxRange_m = 5000.0;
constexpr double kTreeRadius_m = 200.0;  // crowns farther than this are below a pixel anyway
constexpr int kFoliageSamples = 8;       // along a ray's chord through a crown
constexpr double kLeafDensity_per_m = 1.4;

using Rgb = Eigen::Array3d;  // linear RGB, 1 = a white surface in full sun at exposure 1

// ---- hashing and noise (pure functions: no state, so rows render in any order) ---------------

std::uint64_t mix64(std::uint64_t z) {
  z += 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

std::uint64_t hash(std::uint64_t seed, std::int64_t a, std::int64_t b = 0, std::int64_t c = 0) {
  std::uint64_t h = mix64(seed ^ mix64(static_cast<std::uint64_t>(a)));
  h = mix64(h ^ static_cast<std::uint64_t>(b) * 0xD6E8FEB86659FD93ULL);
  return mix64(h ^ static_cast<std::uint64_t>(c) * 0xA0761D6478BD642FULL);
}

double unit(std::uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }

double smooth(double t) { return t * t * (3.0 - 2.0 * t); }

double smoothstep(double a, double b, double x) {
  return smooth(std::clamp((x - a) / (b - a), 0.0, 1.0));
}

// Trilinear value noise in [0, 1).
double value_noise(std::uint64_t seed, double x, double y, double z) {
  const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
  const auto ix = static_cast<std::int64_t>(fx), iy = static_cast<std::int64_t>(fy),
             iz = static_cast<std::int64_t>(fz);
  const double tx = smooth(x - fx), ty = smooth(y - fy), tz = smooth(z - fz);
  double c[2][2][2];
  for (int a = 0; a < 2; ++a) {
    for (int b = 0; b < 2; ++b) {
      for (int d = 0; d < 2; ++d) c[a][b][d] = unit(hash(seed, ix + a, iy + b, iz + d));
    }
  }
  auto lerp = [](double p, double q, double t) { return p + (q - p) * t; };
  const double x00 = lerp(c[0][0][0], c[1][0][0], tx), x10 = lerp(c[0][1][0], c[1][1][0], tx);
  const double x01 = lerp(c[0][0][1], c[1][0][1], tx), x11 = lerp(c[0][1][1], c[1][1][1], tx);
  return lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz);
}

// Fractal sum of `octaves` value-noise layers, normalised to [0, 1).
double fbm(std::uint64_t seed, double x, double y, double z, int octaves) {
  double sum = 0.0, amp = 1.0, norm = 0.0, f = 1.0;
  for (int i = 0; i < octaves; ++i) {
    sum += amp * value_noise(seed + static_cast<std::uint64_t>(i), x * f, y * f, z * f);
    norm += amp;
    amp *= 0.5;
    f *= 2.03;
  }
  return sum / norm;
}

// Standard normal from a hash (Box-Muller on two of its derived uniforms).
double normal_from(std::uint64_t h) {
  const double u1 = std::max(unit(h), 1e-300);
  const double u2 = unit(mix64(h));
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

Rgb lerp(const Rgb& a, const Rgb& b, double t) { return a + (b - a) * t; }

// ---- the look of one frame -------------------------------------------------------------------

struct Look {
  Eigen::Vector3d sun = Eigen::Vector3d::UnitZ();  // unit ENU direction to the sun
  double sun_radius_rad = 0.0;
  Rgb zenith, horizon, cloud, overcast_grey;
  double overcast = 0.0;     // 0 clear .. 1 a uniform grey veil
  double cloud_cover = 0.0;  // fraction of the sky the clouds cover, roughly
  double cloud_scale = 1.0;  // noise frequency on the cloud plane (1 / plane units)
  double cloud_dx = 0.0, cloud_dy = 0.0;
  double glare = 0.0, glare_width_rad = 0.1;
  double sun_light = 1.0, ambient = 0.3;
  double exposure = 1.0;
  double vignette = 0.3;     // relative fall-off at the edge of the field of view
  double noise_sigma = 2.0;  // 8-bit counts
  std::uint64_t noise_seed = 0;
};

Look draw_look(std::uint64_t seed, std::int64_t index) {
  Rng rng(hash(seed, index, 0x5C1E5));
  Look k;
  const double sun_az = 2.0 * kPi * rng.uniform();
  const double sun_el = (8.0 + 80.0 * rng.uniform()) * kDegToRad;
  k.sun = vision::enu_from_az_el(sun_az, sun_el);
  k.sun_radius_rad = (0.8 + 1.2 * rng.uniform()) * kDegToRad;  // drawn larger than 0.27 deg: bloom
  const double blue = 0.5 + 0.5 * rng.uniform();
  k.zenith = Rgb(0.10 + 0.15 * rng.uniform(), 0.25 + 0.2 * rng.uniform(), 0.55 + 0.4 * blue);
  k.horizon =
      Rgb(0.65 + 0.3 * rng.uniform(), 0.70 + 0.25 * rng.uniform(), 0.80 + 0.2 * rng.uniform());
  if (rng.uniform() < 0.15) {  // low sun: warm horizon
    k.horizon *= Rgb(1.15, 0.9, 0.7);
  }
  const double g = 0.85 + 0.25 * rng.uniform();
  k.cloud = Rgb(g, g, g * (0.97 + 0.06 * rng.uniform()));
  const double og = 0.55 + 0.35 * rng.uniform();
  k.overcast_grey = Rgb(og, og, og * 1.03);
  k.overcast = rng.uniform() < 0.2 ? 0.5 + 0.5 * rng.uniform() : 0.2 * rng.uniform();
  k.cloud_cover = 0.85 * rng.uniform();
  k.cloud_scale = 0.4 + 1.2 * rng.uniform();
  k.cloud_dx = 1000.0 * rng.uniform();
  k.cloud_dy = 1000.0 * rng.uniform();
  k.glare = (1.0 - k.overcast) * (0.2 + 1.3 * rng.uniform());
  k.glare_width_rad = (3.0 + 12.0 * rng.uniform()) * kDegToRad;
  k.sun_light = (1.0 - 0.8 * k.overcast) * (0.6 + 0.6 * rng.uniform());
  k.ambient = 0.25 + 0.25 * rng.uniform();
  k.exposure = 0.55 + 0.9 * rng.uniform();
  k.vignette = 0.6 * rng.uniform();
  k.noise_sigma = 1.0 + 7.0 * rng.uniform();
  k.noise_seed = hash(seed, index, 0x0153);
  return k;
}

// The sky (clouds and, with_sun, the sun disc) in direction d.
Rgb sky_color(const Look& k, const Eigen::Vector3d& d, bool with_sun) {
  const double up = std::max(d.z(), 0.0);
  const double t = std::pow(1.0 - up, 3.0);
  Rgb c = lerp(k.zenith, k.horizon, t);
  const double cos_sun = d.dot(k.sun);
  c += k.horizon * 0.35 * std::pow(std::max(cos_sun, 0.0), 12.0);
  double cloud = 0.0;
  if (d.z() > 0.005 && k.cloud_cover > 0.0) {
    // Clouds on a plane at unit height: d / d_z, so they crowd towards the horizon as real ones.
    const double px = d.x() / d.z() * k.cloud_scale + k.cloud_dx;
    const double py = d.y() / d.z() * k.cloud_scale + k.cloud_dy;
    const double n = fbm(k.noise_seed ^ 0xC10D, px, py, 0.5, 5);
    const double edge = 1.0 - k.cloud_cover;
    cloud = smoothstep(0.35 + 0.4 * edge, 0.45 + 0.4 * edge, n) * std::min(1.0, d.z() * 20.0);
    const double shade = 0.7 + 0.3 * fbm(k.noise_seed ^ 0xC10E, px * 3.0, py * 3.0, 0.0, 3);
    c = lerp(c, k.cloud * shade, cloud);
  }
  c = lerp(c, k.overcast_grey * (0.8 + 0.2 * up), k.overcast);
  if (with_sun && cos_sun > std::cos(k.sun_radius_rad)) {
    const double through = (1.0 - 0.85 * cloud) * (1.0 - 0.9 * k.overcast);
    c = lerp(c, Rgb(30.0, 28.0, 24.0), through);
  }
  return c;
}

// ---- surfaces --------------------------------------------------------------------------------

struct WallStyle {
  Rgb base, glass;
  double floor_m = 3.5, bay_m = 3.0, win_x = 0.6, win_z = 0.55, reflect = 0.6;
  bool curtain = false;
};

WallStyle wall_style(std::uint64_t seed, const Eigen::Vector3d& n, const Eigen::Vector3d& p) {
  // Per facade plane: its normal and its offset (0.5 m bins) name it.
  const double offset = p.x() * n.x() + p.y() * n.y();
  Rng rng(hash(seed, std::llround(n.x() * 100.0), std::llround(n.y() * 100.0),
               std::llround(offset * 2.0)));
  static const std::array<Rgb, 8> kPalette = {
      Rgb(0.62, 0.58, 0.50), Rgb(0.45, 0.45, 0.47), Rgb(0.55, 0.30, 0.22), Rgb(0.80, 0.78, 0.74),
      Rgb(0.25, 0.25, 0.28), Rgb(0.70, 0.62, 0.45), Rgb(0.35, 0.42, 0.48), Rgb(0.60, 0.52, 0.50)};
  WallStyle s;
  s.base = kPalette[static_cast<std::size_t>(rng.integer(0, kPalette.size() - 1))] *
           (0.8 + 0.4 * rng.uniform());
  s.glass =
      Rgb(0.05 + 0.08 * rng.uniform(), 0.08 + 0.1 * rng.uniform(), 0.1 + 0.12 * rng.uniform());
  s.floor_m = 2.9 + 1.4 * rng.uniform();
  s.bay_m = 1.6 + 2.6 * rng.uniform();
  s.win_x = 0.35 + 0.5 * rng.uniform();
  s.win_z = 0.35 + 0.4 * rng.uniform();
  s.reflect = 0.3 + 0.6 * rng.uniform();
  s.curtain = rng.uniform() < 0.3;
  return s;
}

struct BusStyle {
  Rgb body, band;
};

BusStyle bus_style(std::uint64_t seed, std::int64_t bus) {
  Rng rng(hash(seed, bus, 0xB05));
  static const std::array<Rgb, 6> kLivery = {Rgb(0.70, 0.08, 0.06), Rgb(0.85, 0.85, 0.82),
                                             Rgb(0.10, 0.45, 0.20), Rgb(0.90, 0.70, 0.10),
                                             Rgb(0.10, 0.25, 0.60), Rgb(0.55, 0.55, 0.55)};
  BusStyle s;
  s.body = kLivery[static_cast<std::size_t>(rng.integer(0, kLivery.size() - 1))];
  s.band = kLivery[static_cast<std::size_t>(rng.integer(0, kLivery.size() - 1))] * 0.8;
  return s;
}

double lambert(const Look& k, const Eigen::Vector3d& n) {
  return k.ambient + k.sun_light * std::max(0.0, n.dot(k.sun));
}

// Vertical cylinder of radius r around xy from z0 to z1: entry parameter, or +inf.
double cylinder_entry(const Eigen::Vector2d& xy, double r, double z0, double z1,
                      const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  const double ox = o.x() - xy.x(), oy = o.y() - xy.y();
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a < 1e-18) return kInf;
  const double b = ox * d.x() + oy * d.y();
  const double disc = b * b - a * (ox * ox + oy * oy - r * r);
  if (disc <= 0.0) return kInf;
  const double s = (-b - std::sqrt(disc)) / a;
  if (s <= 1e-6) return kInf;
  const double z = o.z() + s * d.z();
  return z >= z0 && z <= z1 ? s : kInf;
}

}  // namespace

std::int64_t scenario_unix_ns(GnssTime t0, std::int64_t t_ns) {
  return gpst_to_utc_ns(GnssTime{t0.ns + t_ns}) + kUnixToGpsEpochS * kNsPerSecond;
}

Result<FisheyeRenderer> FisheyeRenderer::create(const RayCaster& solid, const Scene* bus_scene,
                                                std::vector<Tree> trees,
                                                const FisheyeSimOptions& options) {
  Result<vision::FisheyeCamera> cam = vision::FisheyeCamera::create(options.camera);
  if (!cam) return Error{"fisheye." + cam.error().message};
  if (!(options.rate_hz >= 0.1 && options.rate_hz <= 30.0)) {
    return Error{"fisheye.rate_hz: " + std::to_string(options.rate_hz) + " outside [0.1, 30] Hz"};
  }
  if (options.threads < 1 || options.threads > 256) {
    return Error{"fisheye threads: " + std::to_string(options.threads) + " outside [1, 256]"};
  }
  FisheyeRenderer r(*cam);
  r.options_ = options;
  r.solid_ = &solid;
  r.bus_scene_ = bus_scene;
  r.trees_ = std::move(trees);
  const int w = r.camera_.width(), h = r.camera_.height();
  r.rays_.assign(static_cast<std::size_t>(w) * h, Eigen::Vector3f::Zero());
  r.theta_rad_.assign(r.rays_.size(), 0.0F);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      Eigen::Vector3d ray;
      if (!r.camera_.unproject(u, v, &ray)) continue;
      const auto i = static_cast<std::size_t>(v) * w + u;
      r.rays_[i] = ray.cast<float>();
      r.theta_rad_[i] = static_cast<float>(std::acos(std::clamp(ray.z(), -1.0, 1.0)));
    }
  }
  return r;
}

void FisheyeRenderer::render(std::int64_t index, double t_s, const VehicleState& state,
                             FisheyeFrame* out) const {
  const int w = camera_.width(), h = camera_.height();
  Look look = draw_look(options_.seed, index);
  const Eigen::Matrix3d cam_to_enu =
      state.body_to_enu.toRotationMatrix() * options_.camera_to_body.linear();
  const Eigen::Vector3d origin =
      state.pos_m + state.body_to_enu * options_.camera_to_body.translation();
  {
    // A random sun is behind the buildings most of the time in a deep street; a segmenter must
    // see it in the sky (and its glare over the roof edges) often: in half the frames it is moved
    // to a random direction that is open from the camera (one ray per try).
    Rng rng(hash(options_.seed, index, 0x5A11));
    if (rng.uniform() < 0.5) {
      for (int i = 0; i < 64; ++i) {
        const Eigen::Vector3d d = vision::enu_from_az_el(2.0 * kPi * rng.uniform(),
                                                         (10.0 + 75.0 * rng.uniform()) * kDegToRad);
        RayHit h;
        if (!solid_->cast(origin, d, kMaxRange_m, t_s, &h)) {
          look.sun = d;
          break;
        }
      }
    }
  }
  const std::uint64_t tex_seed = hash(options_.seed, 0x7E47);
  std::vector<const Tree*> near;
  for (const Tree& t : trees_) {
    if ((t.xy_m - origin.head<2>()).norm() < kTreeRadius_m) near.push_back(&t);
  }
  std::vector<Scene::BusPose> buses;
  if (bus_scene_ != nullptr) buses = bus_scene_->buses_at(t_s);
  const double half_fov = camera_.half_fov_rad();

  out->bgr.assign(static_cast<std::size_t>(w) * h * 3, 0);
  out->mask.assign(static_cast<std::size_t>(w) * h, 0);

  // Shades the first solid surface along origin + s d (hit h); `bounce` allows one mirror ray.
  auto shade_solid = [&](const Eigen::Vector3d& o, const Eigen::Vector3d& d, const RayHit& hit,
                         bool bounce, auto&& self) -> Rgb {
    const Eigen::Vector3d p = o + hit.range_m * d;
    const Eigen::Vector3d& n = hit.normal;
    switch (hit.surface) {
      case Surface::kFacade: {
        const WallStyle s = wall_style(tex_seed, n, p);
        const double along = -p.x() * n.y() + p.y() * n.x();
        const double cx = along / s.bay_m, cz = p.z() / s.floor_m;
        const double fx = cx - std::floor(cx), fz = cz - std::floor(cz);
        const bool window =
            p.z() > 2.5 &&
            (s.curtain ? (fx > 0.05 && fz > 0.08)
                       : (std::fabs(fx - 0.5) < 0.5 * s.win_x && fz > 0.3 && fz < 0.3 + s.win_z));
        const double grime = 0.8 + 0.35 * fbm(tex_seed, p.x() * 0.7, p.y() * 0.7, p.z() * 0.7, 3);
        if (!window) return s.base * lambert(look, n) * grime;
        const std::uint64_t cell = hash(tex_seed, std::llround(std::floor(cx)),
                                        std::llround(std::floor(cz)), std::llround(along * 0.01));
        const double blinds = unit(cell) < 0.15 ? 0.5 + 0.5 * unit(mix64(cell)) : 0.0;
        const Eigen::Vector3d r = d - 2.0 * d.dot(n) * n;
        Rgb mirrored;
        RayHit h2;
        if (bounce && solid_->cast(p + 1e-3 * n, r, kMaxRange_m, t_s, &h2)) {
          mirrored = self(p + 1e-3 * n, r, h2, false, self);
        } else if (bounce) {
          mirrored = sky_color(look, r, true);
        } else {
          mirrored = lerp(look.zenith, look.horizon, 0.5) * 0.6;
        }
        // Fresnel-like: grazing views reflect more.
        const double f = s.reflect * (0.5 + 0.5 * std::pow(1.0 - std::fabs(d.dot(n)), 2.0));
        const Rgb glass = lerp(s.glass, mirrored, f);
        return lerp(glass, s.base * 0.6 * lambert(look, n), blinds);
      }
      case Surface::kRoof:
        return Rgb(0.42, 0.41, 0.40) * lambert(look, n) *
               (0.8 + 0.3 * fbm(tex_seed ^ 0x400F, p.x(), p.y(), 0.0, 3));
      case Surface::kBus: {
        std::int64_t which = 0;
        double best = kInf;
        for (std::size_t b = 0; b < buses.size(); ++b) {
          const double dist = (buses[b].center_m - p.head<2>()).squaredNorm();
          if (dist < best) {
            best = dist;
            which = static_cast<std::int64_t>(b);
          }
        }
        const BusStyle s = bus_style(tex_seed, which);
        const double height = buses.empty() ? 4.4 : buses[static_cast<std::size_t>(which)].height_m;
        const double zr = p.z() / height;
        const bool glass = (zr > 0.32 && zr < 0.47) || (zr > 0.62 && zr < 0.88);
        if (glass && std::fabs(n.z()) < 0.5) {
          return lerp(Rgb(0.04, 0.05, 0.06), sky_color(look, d - 2.0 * d.dot(n) * n, false), 0.35);
        }
        return (zr > 0.9 || zr < 0.1 ? s.band : s.body) * lambert(look, n);
      }
      case Surface::kGround:
        return Rgb(0.10, 0.10, 0.11) * lambert(look, n) *
               (0.7 + 0.6 * fbm(tex_seed ^ 0x6A0D, p.x() * 2.0, p.y() * 2.0, 0.0, 3));
      case Surface::kTree:
        return Rgb(0.20, 0.13, 0.08) * lambert(look, n);
      case Surface::kNone:
        break;
    }
    return Rgb(0.3, 0.3, 0.3);
  };

  auto render_rows = [&](int v0, int v1, std::int64_t* sky, std::int64_t* in_fov) {
    for (int v = v0; v < v1; ++v) {
      for (int u = 0; u < w; ++u) {
        const auto i = static_cast<std::size_t>(v) * w + u;
        const Eigen::Vector3f& ray = rays_[i];
        if (ray.isZero()) continue;
        ++*in_fov;
        const Eigen::Vector3d d = (cam_to_enu * ray.cast<double>()).normalized();
        RayHit hit;
        const bool solid = solid_->cast(origin, d, kMaxRange_m, t_s, &hit);
        double range = solid ? hit.range_m : kInf;
        // Tree trunks are solid; crowns are composited front to back below.
        bool trunk = false;
        for (const Tree* t : near) {
          if (t->trunk_radius_m <= 0.0) continue;
          const double s =
              cylinder_entry(t->xy_m, t->trunk_radius_m, 0.0, t->crown_low_m(), origin, d);
          if (s < range) {
            range = s;
            trunk = true;
          }
        }
        Rgb behind;
        if (trunk) {
          behind = Rgb(0.20, 0.13, 0.08) * look.ambient;
        } else if (solid) {
          behind = shade_solid(origin, d, hit, true, shade_solid);
        } else {
          behind = sky_color(look, d, true);
        }
        double transmit = 1.0;
        Rgb leaves = Rgb::Zero();
        for (const Tree* t : near) {
          double c0 = 0, c1 = 0;
          if (!tree_crown_interval(*t, origin, d, &c0, &c1)) continue;
          c0 = std::max(c0, 0.0);
          c1 = std::min(c1, range);
          if (!(c1 > c0)) continue;
          const std::uint64_t tseed =
              hash(tex_seed, std::llround(t->xy_m.x() * 10.0), std::llround(t->xy_m.y() * 10.0));
          const double step = (c1 - c0) / kFoliageSamples;
          // Leaf clumps ~0.6 m across fill about half the crown; inside a clump the optical
          // depth is kLeafDensity per metre, so a full-diameter chord is nearly opaque and a
          // chord near the rim lets most of the light through.
          const double a = 1.0 - std::exp(-kLeafDensity_per_m * step);
          for (int k = 0; k < kFoliageSamples && transmit > 0.02; ++k) {
            const Eigen::Vector3d q = origin + (c0 + (k + 0.5) * step) * d;
            const double dens = fbm(tseed, q.x() * 1.6, q.y() * 1.6, q.z() * 1.6, 3);
            if (dens < 0.5) continue;
            const double tone =
                0.6 + 0.8 * value_noise(tseed ^ 0x1EAF, q.x() * 6, q.y() * 6, q.z() * 6);
            const Rgb leaf =
                Rgb(0.06, 0.16 + 0.06 * tone, 0.04) * tone *
                (look.ambient + 0.5 * look.sun_light * std::max(0.0, -d.dot(look.sun)) +
                 0.3 * look.sun_light);
            leaves += transmit * a * leaf;
            transmit *= 1.0 - a;
          }
        }
        const bool is_sky = !solid && !trunk && transmit >= 0.5;
        Rgb c = leaves + transmit * behind;
        // Lens: vignetting, glare around the sun (over everything: it bleeds across edges).
        const double rel = theta_rad_[i] / half_fov;
        c *= 1.0 - look.vignette * std::pow(rel, 3.0);
        const double ang = std::acos(std::clamp(d.dot(look.sun), -1.0, 1.0));
        c += look.glare * std::exp(-ang / look.glare_width_rad) * Rgb(1.0, 0.95, 0.85);
        c *= look.exposure;
        const std::uint64_t nh = hash(look.noise_seed, static_cast<std::int64_t>(i));
        const double common = normal_from(nh) * look.noise_sigma;
        for (int ch = 0; ch < 3; ++ch) {
          // Soft shoulder (1 - e^-x) then display gamma: bright sky saturates smoothly.
          const double x = std::max(0.0, c[ch]);
          const double tone = std::pow(1.0 - std::exp(-1.6 * x), 1.0 / 2.2);
          const double own =
              0.5 * normal_from(mix64(nh + static_cast<std::uint64_t>(ch) + 1)) * look.noise_sigma;
          const double val = tone * 255.0 + common + own;
          // BGR: channel ch of RGB goes to byte 2 - ch.
          out->bgr[i * 3 + static_cast<std::size_t>(2 - ch)] =
              static_cast<std::uint8_t>(std::clamp(std::lround(val), 0L, 255L));
        }
        if (is_sky) {
          out->mask[i] = 255;
          ++*sky;
        }
      }
    }
  };

  const int n_threads = std::min(options_.threads, h);
  std::vector<std::int64_t> sky(static_cast<std::size_t>(n_threads), 0),
      fov(static_cast<std::size_t>(n_threads), 0);
  std::vector<std::thread> workers;
  const int rows = (h + n_threads - 1) / n_threads;
  for (int t = 1; t < n_threads; ++t) {
    const int v0 = t * rows, v1 = std::min(h, v0 + rows);
    if (v0 >= v1) break;
    workers.emplace_back(render_rows, v0, v1, &sky[static_cast<std::size_t>(t)],
                         &fov[static_cast<std::size_t>(t)]);
  }
  render_rows(0, std::min(h, rows), &sky[0], &fov[0]);
  for (std::thread& th : workers) th.join();
  std::int64_t n_sky = 0, n_fov = 0;
  for (std::size_t t = 0; t < sky.size(); ++t) {
    n_sky += sky[t];
    n_fov += fov[t];
  }
  out->sky_fraction = n_fov > 0 ? static_cast<double>(n_sky) / static_cast<double>(n_fov) : 0.0;
}

Result<FisheyeReport> write_fisheye_frames(const FisheyeRenderer& renderer,
                                           const Trajectory& trajectory,
                                           const std::vector<FrameSpan>& spans,
                                           const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return Error{dir + ": " + ec.message()};
  const FisheyeSimOptions& o = renderer.options();
  const vision::FisheyeCamera& cam = renderer.camera();
  std::string images =
      "# t_ns: exposure time, Unix UTC ns (the clock of lidar.pcap's records)\n"
      "file,t_ns\n";
  std::string masks =
      "# true sky mask: 255 sky, 0 not sky (or outside the field of view)\n"
      "file,t_ns\n";
  std::string poses = "file,t_ns,week,tow,e_m,n_m,u_m,qw,qx,qy,qz  (camera -> ENU)\n";
  FisheyeReport rep;
  double render_s = 0.0, sky_sum = 0.0;
  FisheyeFrame frame;
  const double period_ns = 1e9 / o.rate_hz;
  std::int64_t last_k = -1;
  char buf[256];
  for (const FrameSpan& span : spans) {
    const auto k0 = std::max<std::int64_t>(
        last_k + 1, static_cast<std::int64_t>(std::ceil(span.first_s * 1e9 / period_ns - 1e-9)));
    for (std::int64_t k = k0;; ++k) {
      const std::int64_t t_ns = std::llround(static_cast<double>(k) * period_ns);
      const double t_s = static_cast<double>(t_ns) * 1e-9;
      if (t_s > span.last_s + 1e-9 || t_s > trajectory.duration_s() + 1e-9) break;
      const VehicleState state = trajectory.at(t_s);
      const auto c0 = std::chrono::steady_clock::now();
      renderer.render(k, t_s, state, &frame);
      render_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count();
      std::snprintf(buf, sizeof(buf), "%06lld", static_cast<long long>(k));
      const std::string img_name = std::string("img_") + buf + ".png";
      const std::string mask_name = std::string("mask_") + buf + ".png";
      const cv::Mat img(cam.height(), cam.width(), CV_8UC3, frame.bgr.data());
      const cv::Mat mask(cam.height(), cam.width(), CV_8UC1, frame.mask.data());
      const std::vector<int> png = {cv::IMWRITE_PNG_COMPRESSION, 3};
      if (!cv::imwrite((fs::path(dir) / img_name).string(), img, png)) {
        return Error{(fs::path(dir) / img_name).string() + ": cannot write"};
      }
      if (!cv::imwrite((fs::path(dir) / mask_name).string(), mask, png)) {
        return Error{(fs::path(dir) / mask_name).string() + ": cannot write"};
      }
      const std::int64_t unix_ns = scenario_unix_ns(o.t0, t_ns);
      images += img_name + "," + std::to_string(unix_ns) + "\n";
      masks += mask_name + "," + std::to_string(unix_ns) + "\n";
      const Eigen::Vector3d pos = state.pos_m + state.body_to_enu * o.camera_to_body.translation();
      const Eigen::Quaterniond q(state.body_to_enu.toRotationMatrix() * o.camera_to_body.linear());
      const GnssTime gt{o.t0.ns + t_ns};
      std::snprintf(buf, sizeof(buf), ",%lld,%d,%.6f,%.4f,%.4f,%.4f,%.9f,%.9f,%.9f,%.9f\n",
                    static_cast<long long>(unix_ns), gt.week(), gt.tow_s(), pos.x(), pos.y(),
                    pos.z(), q.w(), q.x(), q.y(), q.z());
      poses += img_name + buf;
      ++rep.frames;
      sky_sum += frame.sky_fraction;
      last_k = k;
    }
  }
  auto write_text = [&](const std::string& name, const std::string& text) -> Result<bool> {
    const std::string path = (fs::path(dir) / name).string();
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (f == nullptr) return Error{path + ": cannot create"};
    const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
    if (std::fclose(f) != 0 || !ok) return Error{path + ": write failed"};
    return true;
  };
  if (rep.frames == 0) return Error{"fisheye: no frame time inside the run"};
  if (auto r = write_text("images.csv", images); !r) return r.error();
  if (auto r = write_text("masks.csv", masks); !r) return r.error();
  if (auto r = write_text("poses.csv", poses); !r) return r.error();
  rep.render_ms_per_frame = 1e3 * render_s / rep.frames;
  rep.mean_sky_fraction = sky_sum / rep.frames;
  return rep;
}

}  // namespace canyon::sim
