// Sliding-window map (seed Eq. 1-2): the last N_sw registered scans in ENU, incrementally
// inserted and evicted, answering NLOS occupancy queries and feeding the ICP target.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/common/param_spec.h"
#include "core/lidar/voxel_table.h"
#include "core/nlos/occupancy.h"

namespace canyon {

struct SlidingWindowMapOptions {
  // N_sw. The seed gives no number. With LidarOdometry's 2 m keyframes, 40 slots hold ~80 m of
  // street: enough to see a facade 11 m away up to ~15 m from scans far back (the HDL-32E's upper
  // beam is +10.7 deg), which is what detects 30-50 deg NLOS in a 22 m canyon (measured on the
  // canyon1 simulation: recall 0.04 with 10 consecutive scans, 0.56 with 40 x 2 m keyframes),
  // while the drift over the window stays bounded.
  double window_scans = 40;  // integer
  // Occupancy cell. Cells are grouped 4 x 4 x 4 into blocks and blocks 4 x 4 x 4 into
  // superblocks, each level with an occupancy bit mask and a box of its points, so a query
  // finds the one or two superblocks its sphere overlaps (a dense grid, no hashing) and visits
  // only occupied cells near it; a cell near the NLOS search radius keeps a count to a few
  // cells, and a ray's empty stretches are told from the block boxes alone.
  double cell_m = 1.0;
  // Seed: only objects within ~250 m of the receiver cause NLOS; farther points are dropped.
  double sliding_radius_m = 250.0;
  // Per-scan capacity; points beyond it are dropped and counted (HDL-32E: <= 70k per turn).
  double max_points_per_scan = 131072;  // integer
  // Voxel whose centroid is one ICP target point (obstacles and ground alike).
  double icp_voxel_m = 0.3;

  bool is_valid(std::string* error) const;
};
std::span<const ParamSpec<SlidingWindowMapOptions>> sliding_window_map_params();

struct SwmInsertStats {
  std::size_t inserted = 0;         // obstacle points added
  std::size_t ground_inserted = 0;  // ground points added (ICP target only)
  std::size_t beyond_radius = 0;    // dropped at insertion: farther than sliding_radius_m
  std::size_t over_capacity = 0;    // dropped: more than max_points_per_scan
  std::size_t evicted = 0;          // obstacle points of the evicted oldest scan
  std::size_t pruned = 0;           // older points now beyond the radius of the newest centre
};

// Points are stored once, in a fixed world ENU frame (the first scan's LiDAR centre is near its
// origin), and never moved: re-anchoring at the newest frame is the translation origin_world().
// Queries (OccupancyQuery) take ENU offsets from the newest LiDAR centre. Ground points are not
// part of the occupancy map; they only feed the ICP target.
class SlidingWindowMap final : public OccupancyQuery {
 public:
  explicit SlidingWindowMap(const SlidingWindowMapOptions& options = {});

  // Adds one registered scan (LiDAR-frame points, world_T_lidar from registration) and evicts
  // the oldest scan once N_sw are held. With replace_newest the scan takes the newest scan's
  // slot instead (that scan is evicted): the keyframe policy of LidarOdometry keeps the window's
  // slots apart in space while the newest slot always holds the live view. Cost: proportional
  // to this scan's and the evicted scan's points.
  SwmInsertStats insert(std::span<const Eigen::Vector3f> obstacles_lidar,
                        std::span<const Eigen::Vector3f> ground_lidar,
                        const Eigen::Isometry3d& world_T_lidar, bool replace_newest = false);

  int count_within(const Eigen::Vector3d& p_m, double radius_m, int stop_after) const override;
  std::size_t size() const override { return points_; }
  // Any cell whose point box is within radius_m (no point is visited).
  bool maybe_occupied(const Eigen::Vector3d& p_m, double radius_m) const override;
  // Walks the superblocks, blocks and cells whose boxes, grown by the radius, the ray's
  // stretch passes through (slab tests, no point visited).
  bool ray_candidates(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir, double step_m,
                      int k_first, int count, double radius_m,
                      std::uint64_t* candidates) const override;
  bool bounds(Eigen::Vector3d* lo_m, Eigen::Vector3d* hi_m) const override;

  // The newest LiDAR centre in the world frame (the query origin).
  const Eigen::Vector3d& origin_world() const { return origin_world_; }
  std::size_t scans() const { return scans_; }
  std::size_t cells() const { return occupied_cells_; }
  const SlidingWindowMapOptions& options() const { return options_; }

  // ICP target: one centroid per occupied ICP voxel (obstacles and ground), world frame.
  void icp_targets(std::vector<Eigen::Vector3f>* out) const;
  // All occupancy points, world frame (tests, plots); out is cleared first.
  void copy_points(std::vector<Eigen::Vector3f>* out) const;

  void clear();

 private:
  // A point as its slot keeps it (for eviction and pruning); the copy queries read sits in a
  // chunk of its cell.
  struct MapPoint {
    float x = 0.0F;
    float y = 0.0F;
    float z = 0.0F;
    std::int32_t chunk = -1;  // kUnlinked once evicted or pruned
    std::int32_t index = 0;   // position in that chunk
  };
  // Cell points are stored kChunkPoints at a time in contiguous chunks (structure of arrays),
  // so a query walks a few cache lines per cell instead of chasing one pointer per point
  // through the scans' slots. The head chunk is the only partly filled one: inserts fill it,
  // a removal moves its last point into the hole.
  static constexpr int kChunkPoints = 8;
  struct Chunk {
    float x[kChunkPoints];
    float y[kChunkPoints];
    float z[kChunkPoints];
    std::int32_t owner[kChunkPoints];  // global point id (slot << slot_shift_ | index)
    std::int32_t next = -1;
    std::int32_t n = 0;
  };
  // lo/hi bound the cell's points (grown on insert, reset when the cell empties: conservative
  // after evictions, which only costs pruning).
  struct Cell {
    std::int32_t head = -1;  // chunk
    std::int32_t count = 0;
    float lo[3] = {0.0F, 0.0F, 0.0F};
    float hi[3] = {0.0F, 0.0F, 0.0F};
  };
  static constexpr int kBlockShift = 2;  // 4 cells per block edge
  static constexpr std::int64_t kBlockMask = (1 << kBlockShift) - 1;
  struct Block {
    std::uint64_t occupied = 0;        // bit (x + 4 y + 16 z): cell holds points
    float lo[3] = {0.0F, 0.0F, 0.0F};  // box of the cells' boxes (grown, reset when allocated)
    float hi[3] = {0.0F, 0.0F, 0.0F};
    Cell cells[64];
  };
  // Blocks are grouped 4 x 4 x 4 into superblocks (16 cells a side), the only hashed level: a
  // query sphere of the search radius touches 1-2 superblocks where it would touch 1-8 blocks
  // (the empty-space test's 4 x radius sphere: ~3 instead of 27), and the superblock's box and
  // block mask reject empty space before any block is read.
  static constexpr int kSuperShift = 2;  // 4 blocks per superblock edge
  static constexpr int kSuperCellShift = kBlockShift + kSuperShift;
  struct Super {
    std::uint64_t present = 0;         // bit (x + 4 y + 16 z): block allocated
    float lo[3] = {0.0F, 0.0F, 0.0F};  // box of the blocks' boxes (grown, reset when allocated)
    float hi[3] = {0.0F, 0.0F, 0.0F};
    std::int32_t block[64];             // index into blocks_ where the bit is set
    std::int32_t coord[3] = {0, 0, 0};  // superblock coordinates (cell index >> 4)
  };
  struct CellRef {
    Super* super = nullptr;
    Block* block = nullptr;  // null when the block is not allocated
    int block_bit = 0;
    int bit = 0;
    std::uint64_t super_key = 0;
  };
  struct IcpVoxel {
    double sx = 0.0;
    double sy = 0.0;
    double sz = 0.0;
    std::int32_t n = 0;
  };
  struct Slot {
    std::vector<MapPoint> points;         // obstacles, world frame
    std::vector<Eigen::Vector3f> ground;  // world frame
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    double reach_m = 0.0;  // largest horizontal distance of a kept point from centre
    Eigen::Vector3f lo = Eigen::Vector3f::Zero();  // box of the obstacle points as inserted
    Eigen::Vector3f hi = Eigen::Vector3f::Zero();
    bool used = false;
  };
  static constexpr std::int32_t kUnlinked = -2;

  CellRef find_cell(float x, float y, float z);
  CellRef insert_cell(float x, float y, float z);
  void release_block(const CellRef& ref);
  // The superblock at superblock coordinates s, null when none (queries only).
  const Super* lookup_super(std::int64_t sx, std::int64_t sy, std::int64_t sz) const;
  void rebuild_super_grid();
  std::int32_t allocate_chunk();
  // Calls f(cell, far2) for every occupied cell whose point box is within radius_m of c (world
  // frame; far2: squared distance to the box's farthest point) until f returns true; true if
  // it did.
  // Squared distance from c to the farthest corner of the cell's point box.
  static double cell_far2(const Cell& cell, const Eigen::Vector3d& c);
  template <typename F>
  bool for_cells_near(const Eigen::Vector3d& c, double radius_m, F&& f) const;
  std::uint64_t icp_key(float x, float y, float z) const;
  MapPoint& point_at(std::int32_t g) {
    return slots_[static_cast<std::size_t>(g) >> slot_shift_].points[g & slot_mask_];
  }
  const MapPoint& point_at(std::int32_t g) const {
    return slots_[static_cast<std::size_t>(g) >> slot_shift_].points[g & slot_mask_];
  }
  void unlink(std::int32_t g);
  void icp_add(const Eigen::Vector3f& p, int sign);
  void evict(std::size_t slot, SwmInsertStats* stats);
  void prune(std::size_t slot, SwmInsertStats* stats);

  SlidingWindowMapOptions options_;
  std::vector<Slot> slots_;
  std::size_t newest_ = 0;
  std::size_t scans_ = 0;
  std::size_t points_ = 0;
  std::uint32_t slot_shift_ = 0;
  std::int32_t slot_mask_ = 0;
  double inv_cell_ = 1.0;
  double inv_icp_ = 1.0;
  // Superblock key -> index into supers_. Superblocks and blocks live in pools: freed ones are
  // reused, so the pools only grow while the map warms up.
  VoxelTable<std::int32_t> super_index_;
  std::vector<Super> supers_;
  std::vector<std::int32_t> free_supers_;
  // Queries find superblocks in a dense grid over the live superblocks' extent instead (no
  // hashing), rebuilt after an insert that allocated or freed one; skipped when the extent
  // exceeds kMaxSuperGrid entries (outliers far above the street), the hash table then serves.
  static constexpr std::int64_t kMaxSuperGrid = std::int64_t{1} << 18;
  std::vector<std::int32_t> super_grid_;
  std::int64_t grid_lo_[3] = {0, 0, 0};
  std::int64_t grid_n_[3] = {0, 0, 0};
  bool grid_valid_ = false;
  bool supers_changed_ = false;
  std::vector<Block> blocks_;
  std::vector<std::int32_t> free_blocks_;
  std::vector<Chunk> chunks_;  // pool, like blocks_
  std::vector<std::int32_t> free_chunks_;
  std::size_t occupied_cells_ = 0;
  VoxelTable<IcpVoxel> icp_voxels_;
  Eigen::Vector3d origin_world_ = Eigen::Vector3d::Zero();
  // Union of the used slots' boxes (world frame), refreshed per insert; empty when lo > hi.
  Eigen::Vector3d box_lo_ = Eigen::Vector3d::Constant(INFINITY);
  Eigen::Vector3d box_hi_ = Eigen::Vector3d::Constant(-INFINITY);
};

}  // namespace canyon
