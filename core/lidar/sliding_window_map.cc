// Sliding-window map: per-scan point slots linked into a voxel-cell hash; insert/evict in O(scan).
#include "core/lidar/sliding_window_map.h"

#include <array>
#include <cmath>
#include <limits>

#include "core/lidar/param_check.h"

namespace canyon {

namespace {
using S = SlidingWindowMapOptions;
constexpr std::array<ParamSpec<S>, 5> kSwmParams{{
    {"window_scans", "1", 1, 1000, &S::window_scans, true,
     "N_sw: scans kept in the sliding-window map"},
    {"cell_m", "m", 0.05, 20.0, &S::cell_m, false, "occupancy hash cell edge"},
    {"sliding_radius_m", "m", 1.0, 5000.0, &S::sliding_radius_m, false,
     "points farther (horizontally) from the newest LiDAR centre are dropped"},
    {"max_points_per_scan", "1", 16, 16777216, &S::max_points_per_scan, true,
     "per-scan point capacity; excess points are dropped and counted"},
    {"icp_voxel_m", "m", 0.05, 10.0, &S::icp_voxel_m, false,
     "voxel whose centroid is one ICP target point"},
}};

std::uint32_t ceil_log2(std::uint64_t v) {
  std::uint32_t s = 0;
  while ((std::uint64_t{1} << s) < v) ++s;
  return s;
}

double horizontal_distance(const Eigen::Vector3d& a, float x, float y) {
  return std::hypot(x - a.x(), y - a.y());
}
}  // namespace

std::span<const ParamSpec<SlidingWindowMapOptions>> sliding_window_map_params() {
  return kSwmParams;
}

bool SlidingWindowMapOptions::is_valid(std::string* error) const {
  if (!check_params(sliding_window_map_params(), *this, error)) return false;
  const std::uint64_t cap = std::uint64_t{1}
                            << ceil_log2(static_cast<std::uint64_t>(max_points_per_scan));
  if (cap * static_cast<std::uint64_t>(window_scans) >
      static_cast<std::uint64_t>(std::numeric_limits<std::int32_t>::max())) {
    if (error != nullptr) *error = "window_scans: window_scans x max_points_per_scan exceeds 2^31";
    return false;
  }
  return true;
}

SlidingWindowMap::SlidingWindowMap(const SlidingWindowMapOptions& options)
    : options_(options),
      slots_(static_cast<std::size_t>(options.window_scans)),
      slot_shift_(ceil_log2(static_cast<std::uint64_t>(options.max_points_per_scan))),
      slot_mask_(static_cast<std::int32_t>((std::uint64_t{1} << slot_shift_) - 1)),
      inv_cell_(1.0 / options.cell_m),
      inv_icp_(1.0 / options.icp_voxel_m),
      cells_(1 << 16),
      icp_voxels_(1 << 16) {
  newest_ = slots_.size() - 1;
}

std::uint64_t SlidingWindowMap::cell_key(float x, float y, float z) const {
  return pack_voxel(voxel_index(x, inv_cell_), voxel_index(y, inv_cell_),
                    voxel_index(z, inv_cell_));
}
std::uint64_t SlidingWindowMap::icp_key(float x, float y, float z) const {
  return pack_voxel(voxel_index(x, inv_icp_), voxel_index(y, inv_icp_), voxel_index(z, inv_icp_));
}

void SlidingWindowMap::icp_add(const Eigen::Vector3f& p, int sign) {
  const std::uint64_t key = icp_key(p.x(), p.y(), p.z());
  if (sign > 0) {
    IcpVoxel& v = icp_voxels_.get_or_insert(key);
    v.sx += p.x();
    v.sy += p.y();
    v.sz += p.z();
    ++v.n;
    return;
  }
  IcpVoxel* v = icp_voxels_.find(key);
  if (v == nullptr) return;
  if (--v->n <= 0) {
    icp_voxels_.erase(key);
    return;
  }
  v->sx -= p.x();
  v->sy -= p.y();
  v->sz -= p.z();
}

void SlidingWindowMap::unlink(std::int32_t g) {
  MapPoint& p = point_at(g);
  if (p.prev == kUnlinked) return;
  const std::uint64_t key = cell_key(p.x, p.y, p.z);
  Cell* c = cells_.find(key);
  if (p.prev >= 0) {
    point_at(p.prev).next = p.next;
  } else if (c != nullptr) {
    c->head = p.next;
  }
  if (p.next >= 0) point_at(p.next).prev = p.prev;
  if (c != nullptr && --c->count <= 0) cells_.erase(key);
  icp_add(Eigen::Vector3f(p.x, p.y, p.z), -1);
  p.prev = kUnlinked;
  p.next = -1;
  --points_;
}

void SlidingWindowMap::evict(std::size_t slot, SwmInsertStats* stats) {
  Slot& s = slots_[slot];
  if (!s.used) return;
  const std::int32_t base = static_cast<std::int32_t>(slot << slot_shift_);
  for (std::size_t i = 0; i < s.points.size(); ++i) {
    if (s.points[i].prev == kUnlinked) continue;
    unlink(base + static_cast<std::int32_t>(i));
    ++stats->evicted;
  }
  for (const Eigen::Vector3f& g : s.ground) {
    if (g.allFinite()) icp_add(g, -1);
  }
  s.points.clear();
  s.ground.clear();
  s.used = false;
  --scans_;
}

void SlidingWindowMap::prune(std::size_t slot, SwmInsertStats* stats) {
  Slot& s = slots_[slot];
  const double radius = options_.sliding_radius_m;
  if (!s.used || horizontal_distance(origin_world_, static_cast<float>(s.centre.x()),
                                     static_cast<float>(s.centre.y())) +
                         s.reach_m <=
                     radius) {
    return;
  }
  // Re-centre on the newest LiDAR so the check above stays cheap for this slot later.
  double reach = 0.0;
  const std::int32_t base = static_cast<std::int32_t>(slot << slot_shift_);
  for (std::size_t i = 0; i < s.points.size(); ++i) {
    MapPoint& p = s.points[i];
    if (p.prev == kUnlinked) continue;
    const double d = horizontal_distance(origin_world_, p.x, p.y);
    if (d > radius) {
      unlink(base + static_cast<std::int32_t>(i));
      ++stats->pruned;
    } else {
      reach = std::max(reach, d);
    }
  }
  for (Eigen::Vector3f& g : s.ground) {
    if (!g.allFinite()) continue;
    const double d = horizontal_distance(origin_world_, g.x(), g.y());
    if (d > radius) {
      icp_add(g, -1);
      g.setConstant(std::numeric_limits<float>::quiet_NaN());
    } else {
      reach = std::max(reach, d);
    }
  }
  s.centre = origin_world_;
  s.reach_m = reach;
}

SwmInsertStats SlidingWindowMap::insert(std::span<const Eigen::Vector3f> obstacles_lidar,
                                        std::span<const Eigen::Vector3f> ground_lidar,
                                        const Eigen::Isometry3d& world_T_lidar,
                                        bool replace_newest) {
  SwmInsertStats stats;
  const bool replace = replace_newest && slots_[newest_].used;
  const std::size_t slot = replace ? newest_ : (newest_ + 1) % slots_.size();
  evict(slot, &stats);  // the replaced newest, or the oldest of a full window (no-op filling)
  newest_ = slot;
  Slot& s = slots_[slot];
  s.used = true;
  s.centre = world_T_lidar.translation();
  origin_world_ = s.centre;
  ++scans_;

  const Eigen::Matrix3f r = world_T_lidar.linear().cast<float>();
  const Eigen::Vector3f t = world_T_lidar.translation().cast<float>();
  const double radius = options_.sliding_radius_m;
  const std::size_t cap = std::size_t{1} << slot_shift_;
  const std::int32_t base = static_cast<std::int32_t>(slot << slot_shift_);
  double reach = 0.0;
  for (const Eigen::Vector3f& pl : obstacles_lidar) {
    const Eigen::Vector3f pw = r * pl + t;
    if (!pw.allFinite()) continue;
    const double d = horizontal_distance(s.centre, pw.x(), pw.y());
    if (d > radius) {
      ++stats.beyond_radius;
      continue;
    }
    if (s.points.size() >= cap) {
      ++stats.over_capacity;
      continue;
    }
    reach = std::max(reach, d);
    const auto g = base + static_cast<std::int32_t>(s.points.size());
    MapPoint mp;
    mp.x = pw.x();
    mp.y = pw.y();
    mp.z = pw.z();
    Cell& c = cells_.get_or_insert(cell_key(mp.x, mp.y, mp.z));
    mp.prev = -1;
    mp.next = c.head;
    s.points.push_back(mp);
    if (c.head >= 0) point_at(c.head).prev = g;
    c.head = g;
    ++c.count;
    icp_add(pw, +1);
    ++points_;
    ++stats.inserted;
  }
  for (const Eigen::Vector3f& pl : ground_lidar) {
    const Eigen::Vector3f pw = r * pl + t;
    if (!pw.allFinite()) continue;
    const double d = horizontal_distance(s.centre, pw.x(), pw.y());
    if (d > radius) {
      ++stats.beyond_radius;
      continue;
    }
    reach = std::max(reach, d);
    s.ground.push_back(pw);
    icp_add(pw, +1);
    ++stats.ground_inserted;
  }
  s.reach_m = reach;
  for (std::size_t i = 0; i < slots_.size(); ++i) {
    if (i != slot) prune(i, &stats);
  }
  return stats;
}

int SlidingWindowMap::count_within(const Eigen::Vector3d& p_m, double radius_m,
                                   int stop_after) const {
  if (points_ == 0 || radius_m < 0.0) return 0;
  const Eigen::Vector3d c = p_m + origin_world_;
  const double r2 = radius_m * radius_m;
  const std::int64_t x0 = voxel_index(c.x() - radius_m, inv_cell_);
  const std::int64_t x1 = voxel_index(c.x() + radius_m, inv_cell_);
  const std::int64_t y0 = voxel_index(c.y() - radius_m, inv_cell_);
  const std::int64_t y1 = voxel_index(c.y() + radius_m, inv_cell_);
  const std::int64_t z0 = voxel_index(c.z() - radius_m, inv_cell_);
  const std::int64_t z1 = voxel_index(c.z() + radius_m, inv_cell_);
  int count = 0;
  for (std::int64_t ix = x0; ix <= x1; ++ix) {
    for (std::int64_t iy = y0; iy <= y1; ++iy) {
      for (std::int64_t iz = z0; iz <= z1; ++iz) {
        const Cell* cell = cells_.find(pack_voxel(ix, iy, iz));
        if (cell == nullptr) continue;
        for (std::int32_t g = cell->head; g >= 0;) {
          const MapPoint& p = point_at(g);
          const double dx = p.x - c.x();
          const double dy = p.y - c.y();
          const double dz = p.z - c.z();
          if (dx * dx + dy * dy + dz * dz <= r2 && ++count >= stop_after) return count;
          g = p.next;
        }
      }
    }
  }
  return count;
}

void SlidingWindowMap::icp_targets(std::vector<Eigen::Vector3f>* out) const {
  out->clear();
  icp_voxels_.for_each([out](std::uint64_t, const IcpVoxel& v) {
    const double k = 1.0 / v.n;
    out->emplace_back(static_cast<float>(v.sx * k), static_cast<float>(v.sy * k),
                      static_cast<float>(v.sz * k));
  });
}

void SlidingWindowMap::copy_points(std::vector<Eigen::Vector3f>* out) const {
  out->clear();
  for (const Slot& s : slots_) {
    if (!s.used) continue;
    for (const MapPoint& p : s.points) {
      if (p.prev != kUnlinked) out->emplace_back(p.x, p.y, p.z);
    }
  }
}

void SlidingWindowMap::clear() {
  for (Slot& s : slots_) {
    s.points.clear();
    s.ground.clear();
    s.used = false;
  }
  cells_.clear();
  icp_voxels_.clear();
  scans_ = 0;
  points_ = 0;
  newest_ = slots_.size() - 1;
  origin_world_.setZero();
}

}  // namespace canyon
