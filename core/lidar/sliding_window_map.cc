// Sliding-window map: per-scan point slots linked into blocked voxel cells; insert/evict in
// O(scan).
#include "core/lidar/sliding_window_map.h"

#include <algorithm>
#include <array>
#include <bit>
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
      block_index_(1 << 12),
      icp_voxels_(1 << 16) {
  newest_ = slots_.size() - 1;
}

SlidingWindowMap::CellRef SlidingWindowMap::find_cell(float x, float y, float z) {
  const std::int64_t ix = voxel_index(x, inv_cell_);
  const std::int64_t iy = voxel_index(y, inv_cell_);
  const std::int64_t iz = voxel_index(z, inv_cell_);
  CellRef ref;
  ref.block_key = pack_voxel(ix >> kBlockShift, iy >> kBlockShift, iz >> kBlockShift);
  ref.bit = static_cast<int>((ix & kBlockMask) + 4 * (iy & kBlockMask) + 16 * (iz & kBlockMask));
  const std::int32_t* index = block_index_.find(ref.block_key);
  if (index != nullptr) ref.block = &blocks_[static_cast<std::size_t>(*index)];
  return ref;
}

SlidingWindowMap::CellRef SlidingWindowMap::insert_cell(float x, float y, float z) {
  CellRef ref = find_cell(x, y, z);
  if (ref.block != nullptr) return ref;
  std::int32_t index;
  if (!free_blocks_.empty()) {
    index = free_blocks_.back();
    free_blocks_.pop_back();
  } else {
    index = static_cast<std::int32_t>(blocks_.size());
    blocks_.emplace_back();
  }
  block_index_.get_or_insert(ref.block_key) = index;
  ref.block = &blocks_[static_cast<std::size_t>(index)];
  ref.block->occupied = 0;
  const float xyz[3] = {x, y, z};
  for (int a = 0; a < 3; ++a) ref.block->lo[a] = ref.block->hi[a] = xyz[a];
  return ref;
}

void SlidingWindowMap::release_block(std::uint64_t key, Block* block) {
  free_blocks_.push_back(static_cast<std::int32_t>(block - blocks_.data()));
  block_index_.erase(key);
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

std::int32_t SlidingWindowMap::allocate_chunk() {
  if (!free_chunks_.empty()) {
    const std::int32_t k = free_chunks_.back();
    free_chunks_.pop_back();
    return k;
  }
  chunks_.emplace_back();
  return static_cast<std::int32_t>(chunks_.size() - 1);
}

void SlidingWindowMap::unlink(std::int32_t g) {
  MapPoint& p = point_at(g);
  if (p.chunk == kUnlinked) return;
  const CellRef ref = find_cell(p.x, p.y, p.z);
  if (ref.block != nullptr) {
    Cell& c = ref.block->cells[ref.bit];
    Chunk& head = chunks_[static_cast<std::size_t>(c.head)];
    const int last = head.n - 1;
    if (p.chunk != c.head || p.index != last) {
      Chunk& hole = chunks_[static_cast<std::size_t>(p.chunk)];
      hole.x[p.index] = head.x[last];
      hole.y[p.index] = head.y[last];
      hole.z[p.index] = head.z[last];
      hole.owner[p.index] = head.owner[last];
      MapPoint& moved = point_at(head.owner[last]);
      moved.chunk = p.chunk;
      moved.index = p.index;
    }
    if (--head.n == 0) {
      free_chunks_.push_back(c.head);
      c.head = head.next;
    }
    if (--c.count <= 0) {
      ref.block->occupied &= ~(std::uint64_t{1} << ref.bit);
      --occupied_cells_;
      if (ref.block->occupied == 0) release_block(ref.block_key, ref.block);
    }
  }
  icp_add(Eigen::Vector3f(p.x, p.y, p.z), -1);
  p.chunk = kUnlinked;
  --points_;
}

void SlidingWindowMap::evict(std::size_t slot, SwmInsertStats* stats) {
  Slot& s = slots_[slot];
  if (!s.used) return;
  const std::int32_t base = static_cast<std::int32_t>(slot << slot_shift_);
  for (std::size_t i = 0; i < s.points.size(); ++i) {
    if (s.points[i].chunk == kUnlinked) continue;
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
    if (p.chunk == kUnlinked) continue;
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
  s.lo.setConstant(INFINITY);
  s.hi.setConstant(-INFINITY);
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
    s.lo = s.lo.cwiseMin(pw);
    s.hi = s.hi.cwiseMax(pw);
    const auto g = base + static_cast<std::int32_t>(s.points.size());
    MapPoint mp;
    mp.x = pw.x();
    mp.y = pw.y();
    mp.z = pw.z();
    const CellRef ref = insert_cell(mp.x, mp.y, mp.z);
    Cell& c = ref.block->cells[ref.bit];
    const std::uint64_t bit = std::uint64_t{1} << ref.bit;
    const float xyz[3] = {mp.x, mp.y, mp.z};
    if ((ref.block->occupied & bit) == 0) {
      ref.block->occupied |= bit;
      ++occupied_cells_;
      c.head = -1;
      c.count = 0;
      for (int a = 0; a < 3; ++a) c.lo[a] = c.hi[a] = xyz[a];
    } else {
      for (int a = 0; a < 3; ++a) {
        c.lo[a] = std::min(c.lo[a], xyz[a]);
        c.hi[a] = std::max(c.hi[a], xyz[a]);
      }
    }
    for (int a = 0; a < 3; ++a) {
      ref.block->lo[a] = std::min(ref.block->lo[a], xyz[a]);
      ref.block->hi[a] = std::max(ref.block->hi[a], xyz[a]);
    }
    if (c.head < 0 || chunks_[static_cast<std::size_t>(c.head)].n == kChunkPoints) {
      const std::int32_t k = allocate_chunk();
      chunks_[static_cast<std::size_t>(k)].next = c.head;
      chunks_[static_cast<std::size_t>(k)].n = 0;
      c.head = k;
    }
    Chunk& chunk = chunks_[static_cast<std::size_t>(c.head)];
    const int i = chunk.n++;
    chunk.x[i] = mp.x;
    chunk.y[i] = mp.y;
    chunk.z[i] = mp.z;
    chunk.owner[i] = g;
    mp.chunk = c.head;
    mp.index = i;
    s.points.push_back(mp);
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
  box_lo_.setConstant(INFINITY);
  box_hi_.setConstant(-INFINITY);
  for (std::size_t i = 0; i < slots_.size(); ++i) {
    if (i != slot) prune(i, &stats);
    if (slots_[i].used && slots_[i].lo.x() <= slots_[i].hi.x()) {
      box_lo_ = box_lo_.cwiseMin(slots_[i].lo.cast<double>());
      box_hi_ = box_hi_.cwiseMax(slots_[i].hi.cast<double>());
    }
  }
  return stats;
}

template <typename F>
bool SlidingWindowMap::for_cells_near(const Eigen::Vector3d& c, double radius_m, F&& f) const {
  const double r2 = radius_m * radius_m;
  std::int64_t lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = voxel_index(c[a] - radius_m, inv_cell_);
    hi[a] = voxel_index(c[a] + radius_m, inv_cell_);
  }
  for (std::int64_t bz = lo[2] >> kBlockShift; bz <= hi[2] >> kBlockShift; ++bz) {
    for (std::int64_t by = lo[1] >> kBlockShift; by <= hi[1] >> kBlockShift; ++by) {
      for (std::int64_t bx = lo[0] >> kBlockShift; bx <= hi[0] >> kBlockShift; ++bx) {
        const std::int32_t* index = block_index_.find(pack_voxel(bx, by, bz));
        if (index == nullptr) continue;
        const Block& b = blocks_[static_cast<std::size_t>(*index)];
        double block_near2 = 0.0;
        for (int a = 0; a < 3; ++a) {
          const double below = b.lo[a] - c[a];
          const double above = c[a] - b.hi[a];
          const double v = below > 0.0 ? below : (above > 0.0 ? above : 0.0);
          block_near2 += v * v;
        }
        if (block_near2 > r2) continue;
        // The block's cells inside the sphere's bounding box.
        const std::int64_t base[3] = {bx << kBlockShift, by << kBlockShift, bz << kBlockShift};
        int c0[3], c1[3];
        for (int a = 0; a < 3; ++a) {
          c0[a] = static_cast<int>(std::max<std::int64_t>(lo[a] - base[a], 0));
          c1[a] = static_cast<int>(std::min<std::int64_t>(hi[a] - base[a], kBlockMask));
        }
        const std::uint64_t xbits =
            ((std::uint64_t{1} << (c1[0] + 1)) - 1) & ~((std::uint64_t{1} << c0[0]) - 1);
        std::uint64_t box = 0;
        for (int z = c0[2]; z <= c1[2]; ++z) {
          for (int y = c0[1]; y <= c1[1]; ++y) box |= xbits << (4 * y + 16 * z);
        }
        for (std::uint64_t cells = b.occupied & box; cells != 0; cells &= cells - 1) {
          const Cell& cell = b.cells[std::countr_zero(cells)];
          // Distance to the box of the cell's points: a facade fills a thin slab of its cell,
          // so most cells the sphere's bounding box overlaps are rejected without a walk.
          double near2 = 0.0;
          double far2 = 0.0;
          for (int a = 0; a < 3; ++a) {
            const double below = cell.lo[a] - c[a];
            const double above = c[a] - cell.hi[a];
            const double v = below > 0.0 ? below : (above > 0.0 ? above : 0.0);
            near2 += v * v;
            const double w = std::max(c[a] - cell.lo[a], cell.hi[a] - c[a]);
            far2 += w * w;
          }
          if (near2 <= r2 && f(cell, far2)) return true;
        }
      }
    }
  }
  return false;
}

int SlidingWindowMap::count_within(const Eigen::Vector3d& p_m, double radius_m,
                                   int stop_after) const {
  if (points_ == 0 || radius_m < 0.0) return 0;
  const Eigen::Vector3d c = p_m + origin_world_;
  const double r2 = radius_m * radius_m;
  int count = 0;
  const bool stopped = for_cells_near(c, radius_m, [&](const Cell& cell, double far2) {
    if (far2 <= r2) {  // the whole box inside the sphere: every point of the cell counts
      count += cell.count;
      return count >= stop_after;
    }
    for (std::int32_t k = cell.head; k >= 0;) {
      const Chunk& chunk = chunks_[static_cast<std::size_t>(k)];
      for (int i = 0; i < chunk.n; ++i) {
        const double dx = chunk.x[i] - c.x();
        const double dy = chunk.y[i] - c.y();
        const double dz = chunk.z[i] - c.z();
        if (dx * dx + dy * dy + dz * dz <= r2 && ++count >= stop_after) return true;
      }
      k = chunk.next;
    }
    return false;
  });
  return stopped ? stop_after : count;
}

bool SlidingWindowMap::maybe_occupied(const Eigen::Vector3d& p_m, double radius_m) const {
  if (points_ == 0 || radius_m < 0.0) return false;
  return for_cells_near(p_m + origin_world_, radius_m, [](const Cell&, double) { return true; });
}

bool SlidingWindowMap::bounds(Eigen::Vector3d* lo_m, Eigen::Vector3d* hi_m) const {
  *lo_m = box_lo_ - origin_world_;
  *hi_m = box_hi_ - origin_world_;
  return true;  // an empty map gives an empty box: no ray is marched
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
      if (p.chunk != kUnlinked) out->emplace_back(p.x, p.y, p.z);
    }
  }
}

void SlidingWindowMap::clear() {
  for (Slot& s : slots_) {
    s.points.clear();
    s.ground.clear();
    s.used = false;
  }
  block_index_.clear();
  blocks_.clear();
  free_blocks_.clear();
  chunks_.clear();
  free_chunks_.clear();
  occupied_cells_ = 0;
  box_lo_.setConstant(INFINITY);
  box_hi_.setConstant(-INFINITY);
  icp_voxels_.clear();
  scans_ = 0;
  points_ = 0;
  newest_ = slots_.size() - 1;
  origin_world_.setZero();
}

}  // namespace canyon
