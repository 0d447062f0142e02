// Sliding-window map: per-scan point slots linked into a cell / block / superblock index;
// insert/evict in O(scan).
#include "core/lidar/sliding_window_map.h"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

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

// floor() as an index without the libm call (SSE2 has no rounding instruction); the same
// value as voxel_index for every finite input in range.
inline std::int64_t floor_index(double v) {
  const auto i = static_cast<std::int64_t>(v);
  return i - static_cast<std::int64_t>(static_cast<double>(i) > v);
}

// Bit masks of a 4 x 4 x 4 group (bit x + 4 y + 16 z) whose coordinate along one axis lies in
// [from, to]: kAxisRange[axis][from][to].
constexpr std::array<std::array<std::array<std::uint64_t, 4>, 4>, 3> make_axis_ranges() {
  std::array<std::array<std::array<std::uint64_t, 4>, 4>, 3> t{};
  for (int axis = 0; axis < 3; ++axis) {
    for (int from = 0; from < 4; ++from) {
      for (int to = from; to < 4; ++to) {
        for (int bit = 0; bit < 64; ++bit) {
          const int v = (bit >> (2 * axis)) & 3;
          if (v >= from && v <= to) t[axis][from][to] |= std::uint64_t{1} << bit;
        }
      }
    }
  }
  return t;
}
constexpr auto kAxisRange = make_axis_ranges();

// Squared distance from c to the box [lo, hi] (0 inside).
inline double box_near2(const float* lo, const float* hi, const Eigen::Vector3d& c) {
  double near2 = 0.0;
  for (int a = 0; a < 3; ++a) {
    const double below = lo[a] - c[a];
    const double above = c[a] - hi[a];
    const double v = below > 0.0 ? below : (above > 0.0 ? above : 0.0);
    near2 += v * v;
  }
  return near2;
}

// The stretch [t0, t1] of the ray o + t dir (inv: 1 / dir, inf for a zero component) inside the
// box [lo - grow, hi + grow], clipped to the given [t0, t1]; false if none.
inline bool ray_slab(const float* lo, const float* hi, double grow, const Eigen::Vector3d& o,
                     const Eigen::Vector3d& dir, const double* inv, double* t0, double* t1) {
  double a = *t0, b = *t1;
  for (int i = 0; i < 3; ++i) {
    const double l = lo[i] - grow;
    const double h = hi[i] + grow;
    if (dir[i] == 0.0) {
      if (o[i] < l || o[i] > h) return false;
      continue;
    }
    double u = (l - o[i]) * inv[i];
    double v = (h - o[i]) * inv[i];
    if (u > v) std::swap(u, v);
    a = std::max(a, u);
    b = std::min(b, v);
    if (a > b) return false;
  }
  *t0 = a;
  *t1 = b;
  return true;
}

// Point counting over a cell's chunk list, a whole chunk (kChunkPoints = 8 slots) at a time in
// double precision: the scalar test d2 = (dx dx + dy dy) + dz dz <= r2 with dx = x - c.x, lane
// by lane (no fused multiply-add), so the count is the scalar loop's. The unused slots of a
// partly filled head chunk are masked off; stopping a chunk late gives the same answer, since a
// stopped count is reported as stop_after. True once *count reaches stop_after.
constexpr std::array<std::uint8_t, 256> make_popcount8() {
  std::array<std::uint8_t, 256> t{};
  for (int i = 0; i < 256; ++i)
    t[i] = static_cast<std::uint8_t>(std::popcount(static_cast<unsigned>(i)));
  return t;
}
constexpr auto kPopcount8 = make_popcount8();  // x86-64 baseline has no popcnt instruction

#if defined(__x86_64__)
template <typename ChunkT>
bool count_chunks_sse2(const ChunkT* chunks, std::int32_t head, const Eigen::Vector3d& c, double r2,
                       int stop_after, int* count) {
  static_assert(sizeof(ChunkT::x) / sizeof(float) == 8);
  const __m128d cx = _mm_set1_pd(c.x());
  const __m128d cy = _mm_set1_pd(c.y());
  const __m128d cz = _mm_set1_pd(c.z());
  const __m128d rr = _mm_set1_pd(r2);
  for (std::int32_t k = head; k >= 0;) {
    const ChunkT& chunk = chunks[k];
    unsigned mask = 0;
    for (int i = 0; i < 8; i += 4) {
      const __m128 x4 = _mm_loadu_ps(chunk.x + i);
      const __m128 y4 = _mm_loadu_ps(chunk.y + i);
      const __m128 z4 = _mm_loadu_ps(chunk.z + i);
      for (int half = 0; half < 2; ++half) {
        const __m128 xs = half == 0 ? x4 : _mm_movehl_ps(x4, x4);
        const __m128 ys = half == 0 ? y4 : _mm_movehl_ps(y4, y4);
        const __m128 zs = half == 0 ? z4 : _mm_movehl_ps(z4, z4);
        const __m128d dx = _mm_sub_pd(_mm_cvtps_pd(xs), cx);
        const __m128d dy = _mm_sub_pd(_mm_cvtps_pd(ys), cy);
        const __m128d dz = _mm_sub_pd(_mm_cvtps_pd(zs), cz);
        const __m128d d2 =
            _mm_add_pd(_mm_add_pd(_mm_mul_pd(dx, dx), _mm_mul_pd(dy, dy)), _mm_mul_pd(dz, dz));
        mask |= static_cast<unsigned>(_mm_movemask_pd(_mm_cmple_pd(d2, rr))) << (i + 2 * half);
      }
    }
    *count += kPopcount8[mask & ((1U << static_cast<unsigned>(chunk.n)) - 1U)];
    if (*count >= stop_after) return true;
    k = chunk.next;
  }
  return false;
}

// The same four points per instruction where the CPU has AVX2 (FMA stays off: the products
// and sums are rounded as in the scalar test).
template <typename ChunkT>
__attribute__((target("avx2"))) bool count_chunks_avx2(const ChunkT* chunks, std::int32_t head,
                                                       const Eigen::Vector3d& c, double r2,
                                                       int stop_after, int* count) {
  const __m256d cx = _mm256_set1_pd(c.x());
  const __m256d cy = _mm256_set1_pd(c.y());
  const __m256d cz = _mm256_set1_pd(c.z());
  const __m256d rr = _mm256_set1_pd(r2);
  for (std::int32_t k = head; k >= 0;) {
    const ChunkT& chunk = chunks[k];
    unsigned mask = 0;
    for (int i = 0; i < 8; i += 4) {
      const __m256d dx = _mm256_sub_pd(_mm256_cvtps_pd(_mm_loadu_ps(chunk.x + i)), cx);
      const __m256d dy = _mm256_sub_pd(_mm256_cvtps_pd(_mm_loadu_ps(chunk.y + i)), cy);
      const __m256d dz = _mm256_sub_pd(_mm256_cvtps_pd(_mm_loadu_ps(chunk.z + i)), cz);
      const __m256d d2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                                       _mm256_mul_pd(dz, dz));
      mask |= static_cast<unsigned>(_mm256_movemask_pd(_mm256_cmp_pd(d2, rr, _CMP_LE_OQ))) << i;
    }
    *count += kPopcount8[mask & ((1U << static_cast<unsigned>(chunk.n)) - 1U)];
    if (*count >= stop_after) return true;
    k = chunk.next;
  }
  return false;
}

bool cpu_has_avx2() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") != 0;
}
const bool kHasAvx2 = cpu_has_avx2();
#endif

// Other targets: the same test one point at a time.
template <typename ChunkT>
bool count_chunks_scalar(const ChunkT* chunks, std::int32_t head, const Eigen::Vector3d& c,
                         double r2, int stop_after, int* count) {
  for (std::int32_t k = head; k >= 0;) {
    const ChunkT& chunk = chunks[k];
    for (int i = 0; i < chunk.n; ++i) {
      const double dx = chunk.x[i] - c.x();
      const double dy = chunk.y[i] - c.y();
      const double dz = chunk.z[i] - c.z();
      *count += dx * dx + dy * dy + dz * dz <= r2 ? 1 : 0;
    }
    if (*count >= stop_after) return true;
    k = chunk.next;
  }
  return false;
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
      super_index_(1 << 10),
      icp_voxels_(1 << 16) {
  newest_ = slots_.size() - 1;
}

SlidingWindowMap::CellRef SlidingWindowMap::find_cell(float x, float y, float z) {
  const std::int64_t ix = floor_index(x * inv_cell_);
  const std::int64_t iy = floor_index(y * inv_cell_);
  const std::int64_t iz = floor_index(z * inv_cell_);
  CellRef ref;
  ref.super_key = pack_voxel(ix >> kSuperCellShift, iy >> kSuperCellShift, iz >> kSuperCellShift);
  ref.block_bit =
      static_cast<int>(((ix >> kBlockShift) & kBlockMask) + 4 * ((iy >> kBlockShift) & kBlockMask) +
                       16 * ((iz >> kBlockShift) & kBlockMask));
  ref.bit = static_cast<int>((ix & kBlockMask) + 4 * (iy & kBlockMask) + 16 * (iz & kBlockMask));
  const std::int32_t* index = super_index_.find(ref.super_key);
  if (index == nullptr) return ref;
  ref.super = &supers_[static_cast<std::size_t>(*index)];
  if ((ref.super->present >> ref.block_bit) & 1U) {
    ref.block = &blocks_[static_cast<std::size_t>(ref.super->block[ref.block_bit])];
  }
  return ref;
}

SlidingWindowMap::CellRef SlidingWindowMap::insert_cell(float x, float y, float z) {
  CellRef ref = find_cell(x, y, z);
  if (ref.block != nullptr) return ref;
  const float xyz[3] = {x, y, z};
  if (ref.super == nullptr) {
    std::int32_t index;
    if (!free_supers_.empty()) {
      index = free_supers_.back();
      free_supers_.pop_back();
    } else {
      index = static_cast<std::int32_t>(supers_.size());
      supers_.emplace_back();
    }
    super_index_.get_or_insert(ref.super_key) = index;
    ref.super = &supers_[static_cast<std::size_t>(index)];
    ref.super->present = 0;
    ref.super->coord[0] = static_cast<std::int32_t>(floor_index(x * inv_cell_) >> kSuperCellShift);
    ref.super->coord[1] = static_cast<std::int32_t>(floor_index(y * inv_cell_) >> kSuperCellShift);
    ref.super->coord[2] = static_cast<std::int32_t>(floor_index(z * inv_cell_) >> kSuperCellShift);
    supers_changed_ = true;
    for (int a = 0; a < 3; ++a) ref.super->lo[a] = ref.super->hi[a] = xyz[a];
  }
  std::int32_t index;
  if (!free_blocks_.empty()) {
    index = free_blocks_.back();
    free_blocks_.pop_back();
  } else {
    index = static_cast<std::int32_t>(blocks_.size());
    blocks_.emplace_back();
  }
  ref.super->block[ref.block_bit] = index;
  ref.super->present |= std::uint64_t{1} << ref.block_bit;
  ref.block = &blocks_[static_cast<std::size_t>(index)];
  ref.block->occupied = 0;
  for (int a = 0; a < 3; ++a) ref.block->lo[a] = ref.block->hi[a] = xyz[a];
  return ref;
}

void SlidingWindowMap::release_block(const CellRef& ref) {
  free_blocks_.push_back(static_cast<std::int32_t>(ref.block - blocks_.data()));
  ref.super->present &= ~(std::uint64_t{1} << ref.block_bit);
  if (ref.super->present != 0) return;
  free_supers_.push_back(static_cast<std::int32_t>(ref.super - supers_.data()));
  super_index_.erase(ref.super_key);
  supers_changed_ = true;
}

inline const SlidingWindowMap::Super* SlidingWindowMap::lookup_super(std::int64_t sx,
                                                                     std::int64_t sy,
                                                                     std::int64_t sz) const {
  if (grid_valid_) {
    const std::int64_t ix = sx - grid_lo_[0];
    const std::int64_t iy = sy - grid_lo_[1];
    const std::int64_t iz = sz - grid_lo_[2];
    if (ix < 0 || iy < 0 || iz < 0 || ix >= grid_n_[0] || iy >= grid_n_[1] || iz >= grid_n_[2]) {
      return nullptr;
    }
    const std::int32_t index =
        super_grid_[static_cast<std::size_t>((iz * grid_n_[1] + iy) * grid_n_[0] + ix)];
    return index < 0 ? nullptr : &supers_[static_cast<std::size_t>(index)];
  }
  const std::int32_t* index = super_index_.find(pack_voxel(sx, sy, sz));
  return index == nullptr ? nullptr : &supers_[static_cast<std::size_t>(*index)];
}

void SlidingWindowMap::rebuild_super_grid() {
  supers_changed_ = false;
  std::int64_t lo[3] = {std::numeric_limits<std::int64_t>::max(),
                        std::numeric_limits<std::int64_t>::max(),
                        std::numeric_limits<std::int64_t>::max()};
  std::int64_t hi[3] = {std::numeric_limits<std::int64_t>::min(),
                        std::numeric_limits<std::int64_t>::min(),
                        std::numeric_limits<std::int64_t>::min()};
  for (const Super& s : supers_) {
    if (s.present == 0) continue;  // free
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min<std::int64_t>(lo[a], s.coord[a]);
      hi[a] = std::max<std::int64_t>(hi[a], s.coord[a]);
    }
  }
  grid_valid_ = true;
  if (lo[0] > hi[0]) {  // no superblock: every lookup misses
    for (int a = 0; a < 3; ++a) grid_lo_[a] = grid_n_[a] = 0;
    return;
  }
  std::int64_t total = 1;
  for (int a = 0; a < 3; ++a) {
    grid_lo_[a] = lo[a];
    grid_n_[a] = hi[a] - lo[a] + 1;
    total *= grid_n_[a];
  }
  if (total > kMaxSuperGrid) {
    grid_valid_ = false;
    return;
  }
  super_grid_.assign(static_cast<std::size_t>(total), -1);
  for (std::size_t i = 0; i < supers_.size(); ++i) {
    const Super& s = supers_[i];
    if (s.present == 0) continue;
    const std::int64_t ix = s.coord[0] - grid_lo_[0];
    const std::int64_t iy = s.coord[1] - grid_lo_[1];
    const std::int64_t iz = s.coord[2] - grid_lo_[2];
    super_grid_[static_cast<std::size_t>((iz * grid_n_[1] + iy) * grid_n_[0] + ix)] =
        static_cast<std::int32_t>(i);
  }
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
      if (ref.block->occupied == 0) release_block(ref);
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
      ref.super->lo[a] = std::min(ref.super->lo[a], xyz[a]);
      ref.super->hi[a] = std::max(ref.super->hi[a], xyz[a]);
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
  if (supers_changed_) rebuild_super_grid();
  return stats;
}

double SlidingWindowMap::cell_far2(const Cell& cell, const Eigen::Vector3d& c) {
  double far2 = 0.0;
  for (int a = 0; a < 3; ++a) {
    const double w = std::max(c[a] - cell.lo[a], cell.hi[a] - c[a]);
    far2 += w * w;
  }
  return far2;
}

template <typename F>
bool SlidingWindowMap::for_cells_near(const Eigen::Vector3d& c, double radius_m, F&& f) const {
  const double r2 = radius_m * radius_m;
  // Cells that can hold a point within the radius (a superset: the boxes decide).
  std::int64_t lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = floor_index((c[a] - radius_m) * inv_cell_);
    hi[a] = floor_index((c[a] + radius_m) * inv_cell_);
  }
  constexpr std::int64_t kSuperCells = std::int64_t{1} << kSuperCellShift;
  for (std::int64_t sz = lo[2] >> kSuperCellShift; sz <= hi[2] >> kSuperCellShift; ++sz) {
    for (std::int64_t sy = lo[1] >> kSuperCellShift; sy <= hi[1] >> kSuperCellShift; ++sy) {
      for (std::int64_t sx = lo[0] >> kSuperCellShift; sx <= hi[0] >> kSuperCellShift; ++sx) {
        const Super* sp = lookup_super(sx, sy, sz);
        if (sp == nullptr) continue;
        const Super& s = *sp;
        if (box_near2(s.lo, s.hi, c) > r2) continue;
        // The superblock's blocks, then each block's cells, inside the sphere's bounding box.
        const std::int64_t sbase[3] = {sx * kSuperCells, sy * kSuperCells, sz * kSuperCells};
        int b0[3], b1[3];
        for (int a = 0; a < 3; ++a) {
          b0[a] = static_cast<int>(std::max<std::int64_t>(lo[a] - sbase[a], 0) >> kBlockShift);
          b1[a] = static_cast<int>(std::min<std::int64_t>(hi[a] - sbase[a], kSuperCells - 1) >>
                                   kBlockShift);
        }
        const std::uint64_t bmask = s.present & kAxisRange[0][b0[0]][b1[0]] &
                                    kAxisRange[1][b0[1]][b1[1]] & kAxisRange[2][b0[2]][b1[2]];
        for (std::uint64_t blocks = bmask; blocks != 0; blocks &= blocks - 1) {
          const int bb = std::countr_zero(blocks);
          const Block& b = blocks_[static_cast<std::size_t>(s.block[bb])];
          if (box_near2(b.lo, b.hi, c) > r2) continue;
          const std::int64_t base[3] = {sbase[0] + ((bb & 3) << kBlockShift),
                                        sbase[1] + (((bb >> 2) & 3) << kBlockShift),
                                        sbase[2] + (((bb >> 4) & 3) << kBlockShift)};
          int c0[3], c1[3];
          for (int a = 0; a < 3; ++a) {
            c0[a] = static_cast<int>(std::max<std::int64_t>(lo[a] - base[a], 0));
            c1[a] = static_cast<int>(std::min<std::int64_t>(hi[a] - base[a], kBlockMask));
          }
          const std::uint64_t cmask = b.occupied & kAxisRange[0][c0[0]][c1[0]] &
                                      kAxisRange[1][c0[1]][c1[1]] & kAxisRange[2][c0[2]][c1[2]];
          for (std::uint64_t cells = cmask; cells != 0; cells &= cells - 1) {
            const Cell& cell = b.cells[std::countr_zero(cells)];
            // Distance to the box of the cell's points: a facade fills a thin slab of its cell,
            // so most cells the sphere's bounding box overlaps are rejected without a walk.
            if (box_near2(cell.lo, cell.hi, c) > r2) continue;
            if (f(cell, cell_far2(cell, c))) return true;
          }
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
  const auto visit = [&](const Cell& cell, double far2) {
    if (far2 <= r2) {  // the whole box inside the sphere: every point of the cell counts
      count += cell.count;
      return count >= stop_after;
    }
#if defined(__x86_64__)
    return kHasAvx2 ? count_chunks_avx2(chunks_.data(), cell.head, c, r2, stop_after, &count)
                    : count_chunks_sse2(chunks_.data(), cell.head, c, r2, stop_after, &count);
#else
    return count_chunks_scalar(chunks_.data(), cell.head, c, r2, stop_after, &count);
#endif
  };
  // The cell holding the query point first: inside a surface it alone usually exceeds the
  // threshold (the count does not depend on the order of the cells).
  const Cell* first = nullptr;
  {
    const std::int64_t ix = floor_index(c.x() * inv_cell_);
    const std::int64_t iy = floor_index(c.y() * inv_cell_);
    const std::int64_t iz = floor_index(c.z() * inv_cell_);
    const Super* s =
        lookup_super(ix >> kSuperCellShift, iy >> kSuperCellShift, iz >> kSuperCellShift);
    const int bb = static_cast<int>(((ix >> kBlockShift) & kBlockMask) +
                                    4 * ((iy >> kBlockShift) & kBlockMask) +
                                    16 * ((iz >> kBlockShift) & kBlockMask));
    if (s != nullptr && ((s->present >> bb) & 1U) != 0) {
      const Block& b = blocks_[static_cast<std::size_t>(s->block[bb])];
      const int bit =
          static_cast<int>((ix & kBlockMask) + 4 * (iy & kBlockMask) + 16 * (iz & kBlockMask));
      if (((b.occupied >> bit) & 1U) != 0 && box_near2(b.cells[bit].lo, b.cells[bit].hi, c) <= r2) {
        first = &b.cells[bit];
        if (visit(*first, cell_far2(*first, c))) return stop_after;
      }
    }
  }
  const bool stopped = for_cells_near(c, radius_m, [&](const Cell& cell, double far2) {
    return &cell != first && visit(cell, far2);
  });
  return stopped ? stop_after : count;
}

bool SlidingWindowMap::maybe_occupied(const Eigen::Vector3d& p_m, double radius_m) const {
  if (points_ == 0 || radius_m < 0.0) return false;
  return for_cells_near(p_m + origin_world_, radius_m, [](const Cell&, double) { return true; });
}

bool SlidingWindowMap::ray_candidates(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir,
                                      double step_m, int k_first, int count, double radius_m,
                                      std::uint64_t* candidates) const {
  *candidates = 0;
  count = std::min(count, 64);
  if (points_ == 0 || count <= 0 || !(step_m > 0.0) || radius_m < 0.0) return true;
  const std::uint64_t all = count == 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << count) - 1;
  const Eigen::Vector3d o = origin_m + origin_world_;
  // A search point within radius_m (Euclidean) of a point lies in the box of the point's block
  // grown by radius_m along each axis. The margin covers the rounding of the search points
  // (the marcher's origin + (k step) dir, shifted to the world frame) and of the slab
  // divisions: below 1e-9 m for any map within 1e5 m of its origin. Blocks, not cells: on the
  // street maps the cells' boxes name hardly fewer search points and cost more to test than
  // the counts they save.
  const double grow = radius_m + 1e-6;
  const double t_first = k_first * step_m;
  const double t_last = (k_first + count - 1) * step_m;
  double inv[3];
  for (int a = 0; a < 3; ++a) inv[a] = dir[a] == 0.0 ? 0.0 : 1.0 / dir[a];
  // Bits of the search points k with t0 <= k step <= t1, widened by 1e-9 in k for the
  // rounding of the divisions (k_first step / step may come out just above k_first).
  const auto sample_bits = [&](double t0, double t1) -> std::uint64_t {
    const auto k0 =
        static_cast<int>(std::max<std::int64_t>(-floor_index(1e-9 - t0 / step_m) - k_first, 0));
    const auto k1 = static_cast<int>(
        std::min<std::int64_t>(floor_index(t1 / step_m + 1e-9) - k_first, count - 1));
    if (k0 > k1) return 0;
    const std::uint64_t upto = k1 >= 63 ? ~std::uint64_t{0} : (std::uint64_t{1} << (k1 + 1)) - 1;
    return upto & ~((std::uint64_t{1} << k0) - 1);
  };
  // Cells of the stretch [t0, t1]'s bounding box grown by radius_m.
  const auto cell_range = [&](double t0, double t1, std::int64_t* lo, std::int64_t* hi) {
    for (int a = 0; a < 3; ++a) {
      const double u = o[a] + t0 * dir[a];
      const double v = o[a] + t1 * dir[a];
      lo[a] = floor_index((std::min(u, v) - grow) * inv_cell_);
      hi[a] = floor_index((std::max(u, v) + grow) * inv_cell_);
    }
  };
  std::int64_t lo[3], hi[3];
  cell_range(t_first, t_last, lo, hi);
  constexpr std::int64_t kSuperCells = std::int64_t{1} << kSuperCellShift;
  std::uint64_t mask = 0;
  for (std::int64_t sz = lo[2] >> kSuperCellShift; sz <= hi[2] >> kSuperCellShift; ++sz) {
    for (std::int64_t sy = lo[1] >> kSuperCellShift; sy <= hi[1] >> kSuperCellShift; ++sy) {
      for (std::int64_t sx = lo[0] >> kSuperCellShift; sx <= hi[0] >> kSuperCellShift; ++sx) {
        const Super* sp = lookup_super(sx, sy, sz);
        if (sp == nullptr) continue;
        const Super& s = *sp;
        double s0 = t_first, s1 = t_last;
        if (!ray_slab(s.lo, s.hi, grow, o, dir, inv, &s0, &s1)) continue;
        // The blocks of the superblock near the stretch inside its grown box.
        std::int64_t slo[3], shi[3];
        cell_range(s0, s1, slo, shi);
        const std::int64_t sbase[3] = {sx * kSuperCells, sy * kSuperCells, sz * kSuperCells};
        int b0[3], b1[3];
        bool outside = false;
        for (int a = 0; a < 3; ++a) {
          b0[a] = static_cast<int>(std::max<std::int64_t>(slo[a] - sbase[a], 0) >> kBlockShift);
          b1[a] = static_cast<int>(std::min<std::int64_t>(shi[a] - sbase[a], kSuperCells - 1) >>
                                   kBlockShift);
          outside = outside || b0[a] > b1[a];
        }
        if (outside) continue;
        const std::uint64_t bmask = s.present & kAxisRange[0][b0[0]][b1[0]] &
                                    kAxisRange[1][b0[1]][b1[1]] & kAxisRange[2][b0[2]][b1[2]];
        for (std::uint64_t blocks = bmask; blocks != 0; blocks &= blocks - 1) {
          const Block& b = blocks_[static_cast<std::size_t>(s.block[std::countr_zero(blocks)])];
          double u0 = s0, u1 = s1;
          if (!ray_slab(b.lo, b.hi, grow, o, dir, inv, &u0, &u1)) continue;
          mask |= sample_bits(u0, u1);
          if (mask == all) {
            *candidates = mask;
            return true;
          }
        }
      }
    }
  }
  *candidates = mask;
  return true;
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
  super_index_.clear();
  supers_.clear();
  free_supers_.clear();
  rebuild_super_grid();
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
