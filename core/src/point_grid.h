// Private: uniform grids over point clouds, the neighbourhood structure the
// preprocessing and clustering stages use instead of kd-trees. A cloud from
// a depth image sampled on a voxel lattice has about one point per voxel, so
// a hash over grid cells finds every neighbour within a radius by looking at
// a fixed block of cells; no tree has to be built or walked.
//
// Cell coordinates are full int32 per axis (no packing), so there is no
// range limit short of 2^31 cells. Not thread-safe per object; pure
// functions are thread-safe for distinct inputs.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "semmap/core/types.h"

namespace semmap::grid {

struct Cell {
  std::int32_t x = 0, y = 0, z = 0;
  friend bool operator==(const Cell&, const Cell&) = default;
};

// z, then y, then x: the order of PCL VoxelGrid's voxel index (x fastest),
// so that our voxel order equals PCL's and results stay comparable.
inline bool cellLess(const Cell& a, const Cell& b) {
  if (a.z != b.z) return a.z < b.z;
  if (a.y != b.y) return a.y < b.y;
  return a.x < b.x;
}

// floor(p * inverse_size) per axis, as PCL's VoxelGrid computes its voxel
// coordinates (float multiply by the inverse leaf), so that voxel
// membership is the same.
// std::floor is a libm call on baseline x86-64 (no SSE4.1 round): 3 per
// point were most of the voxel grid's time. Truncate and correct instead;
// equal to floor for every float in int32 range.
inline std::int32_t floorToInt(float v) {
  const auto i = static_cast<std::int32_t>(v);
  return i - static_cast<std::int32_t>(v < static_cast<float>(i));
}
inline Cell cellOf(const Eigen::Vector3f& p, float inverse_size) {
  return {floorToInt(p.x() * inverse_size), floorToInt(p.y() * inverse_size), floorToInt(p.z() * inverse_size)};
}

// Slots 0..n-1 of `cells` sorted by cellLess, equal cells in slot order.
std::vector<std::uint32_t> slotsInCellOrder(const std::vector<Cell>& cells);

// Open-addressing hash map Cell -> dense slot number (0, 1, 2 ... in order of
// insertion). Linear probing; grows at half load.
class CellTable {
 public:
  static constexpr std::uint32_t kEmpty = 0xffffffffu;

  explicit CellTable(std::size_t expected_cells = 1024);
  // The slot of `c`, inserting it with the next slot number if absent.
  // Inline: the voxel grid's and the cell index's hot step.
  std::uint32_t findOrInsert(const Cell& c) { return findOrInsert(c, hash(c)); }
  // The same with c's hash computed ahead (a batch of cells at a time,
  // each prefetched some lookups before its own): the table's loads then
  // need not wait for the hash, nor for memory.
  static std::uint64_t hash(const Cell& c) {
    // The three coordinates combined with large odd multipliers, then
    // MurmurHash3's 64-bit finalizer, so that the low bits the table uses
    // depend on every coordinate bit (lattice coordinates are dense).
    std::uint64_t h = static_cast<std::uint32_t>(c.x) * 0x9E3779B97F4A7C15ull +
                      static_cast<std::uint32_t>(c.y) * 0xC2B2AE3D27D4EB4Full +
                      static_cast<std::uint32_t>(c.z) * 0x165667B19E3779F9ull;
    h ^= h >> 33;
    h *= 0xff51afd7ed558ccdull;
    h ^= h >> 33;
    return h;
  }
  void prefetch(std::uint64_t hash) const { __builtin_prefetch(table_.data() + (hash & mask_)); }
  std::uint32_t findOrInsert(const Cell& c, std::uint64_t hash) {
    std::size_t i = hash & mask_;
    while (true) {
      const std::uint32_t slot = table_[i];
      if (slot == kEmpty) break;
      if (cells_[slot] == c) return slot;
      i = (i + 1) & mask_;
    }
    const auto slot = static_cast<std::uint32_t>(cells_.size());
    table_[i] = slot;
    cells_.push_back(c);
    if (2 * cells_.size() > table_.size()) grow();
    return slot;
  }
  // The slot of `c` or kEmpty.
  std::uint32_t find(const Cell& c) const {
    std::size_t i = hash(c) & mask_;
    while (true) {
      const std::uint32_t slot = table_[i];
      if (slot == kEmpty || cells_[slot] == c) return slot;
      i = (i + 1) & mask_;
    }
  }
  std::size_t size() const { return cells_.size(); }
  const std::vector<Cell>& cells() const { return cells_; }  // by slot

 private:
  void grow();

  std::vector<std::uint32_t> table_;  // slot or kEmpty, size a power of two
  std::vector<Cell> cells_;           // by slot
  std::size_t mask_ = 0;
};

// The points of a subset of a cloud bucketed by cell of a given size: each
// occupied cell's points are contiguous (a radix sort by cell, O(n), for
// a box of at most 2^32 cells).
class CellIndex {
 public:
  // `ids` index into `points`; they are kept in their order inside a cell.
  CellIndex(std::span<const Eigen::Vector3f> points, std::span<const int> ids, float cell_size_m);

  float cellSize() const { return cell_size_; }
  std::size_t cellCount() const { return cells_.size(); }
  // Slots are numbered in cell order (cellLess).
  const Cell& cell(std::size_t slot) const { return cells_[slot]; }
  // Members are numbered by position 0..n-1, grouped by slot: slot s holds
  // positions begin(s)..end(s)-1.
  std::uint32_t begin(std::size_t slot) const { return begin_[slot]; }
  std::uint32_t end(std::size_t slot) const { return begin_[slot + 1]; }
  int idAt(std::uint32_t position) const { return members_[position]; }
  // The position of ids[n].
  std::uint32_t positionOf(std::size_t n) const { return position_of_[n]; }
  // The member's point. Stored by position, coordinates apart: the members
  // of a run of cells are then three contiguous arrays, which the neighbour
  // searches read in place (vectorized) instead of gathering them.
  Eigen::Vector3f pointAt(std::uint32_t position) const { return {xs_[position], ys_[position], zs_[position]}; }
  const float* xs() const { return xs_.data(); }
  const float* ys() const { return ys_.data(); }
  const float* zs() const { return zs_.data(); }
  std::size_t memberCount() const { return members_.size(); }
  // The slot of a cell, or CellTable::kEmpty.
  std::uint32_t slotOf(const Cell& c) const {
    if (next_slot_.empty()) {
      return table_.find(c);
    }
    // In unsigned arithmetic (no overflow): a cell below the box wraps
    // around to a large offset, outside the extent.
    const std::uint32_t x = static_cast<std::uint32_t>(c.x) - static_cast<std::uint32_t>(min_.x),
                        y = static_cast<std::uint32_t>(c.y) - static_cast<std::uint32_t>(min_.y),
                        z = static_cast<std::uint32_t>(c.z) - static_cast<std::uint32_t>(min_.z);
    if (x >= extent_[0] || y >= extent_[1] || z >= extent_[2]) return CellTable::kEmpty;
    const std::uint32_t entry = next_slot_[rowStart(y, z) + x];
    return entry & kOccupied ? entry & ~kOccupied : CellTable::kEmpty;
  }
  // The slots of the occupied cells among `first` .. `first` + (cells - 1,
  // 0, 0) along x: one range, as slots are in cell order (empty if those
  // cells are).
  std::pair<std::uint32_t, std::uint32_t> rowSlots(const Cell& first, int cells) const {
    if (next_slot_.empty()) {
      std::uint32_t lowest = CellTable::kEmpty, highest = CellTable::kEmpty;
      for (int dx = 0; dx < cells; ++dx) {
        const std::uint32_t slot = slotOf({first.x + dx, first.y, first.z});
        if (slot == CellTable::kEmpty) continue;
        if (lowest == CellTable::kEmpty) lowest = slot;
        highest = slot;
      }
      if (lowest == CellTable::kEmpty) return {0, 0};
      return {lowest, highest + 1};
    }
    // Two loads: the first occupied slot at or after each end of the range
    // (unsigned offsets: below the box wraps around to outside it).
    const std::uint32_t y = static_cast<std::uint32_t>(first.y) - static_cast<std::uint32_t>(min_.y),
                        z = static_cast<std::uint32_t>(first.z) - static_cast<std::uint32_t>(min_.z);
    if (y >= extent_[1] || z >= extent_[2]) return {0, 0};
    const std::int64_t x_first = std::int64_t{first.x} - min_.x;
    const std::int64_t from = std::clamp<std::int64_t>(x_first, 0, extent_[0]),
                       to = std::clamp<std::int64_t>(x_first + cells, 0, extent_[0]);
    const std::size_t row = rowStart(y, z);
    return {next_slot_[row + static_cast<std::size_t>(from)] & ~kOccupied,
            next_slot_[row + static_cast<std::size_t>(to)] & ~kOccupied};
  }
  // The positions of the members of those cells: one range too.
  std::pair<std::uint32_t, std::uint32_t> rowPositions(const Cell& first, int cells) const {
    const auto [slot_begin, slot_end] = rowSlots(first, cells);
    return {begin_[slot_begin], begin_[slot_end]};
  }
  // Whether slotOf reads the dense array (else the hash table).
  bool denseLookup() const { return !next_slot_.empty(); }
  // Bounding box of the occupied cells.
  const Cell& minCell() const { return min_; }
  const Cell& maxCell() const { return max_; }

 private:
  float cell_size_;
  CellTable table_;                    // cell -> slot, when next_slot_ is empty
  std::vector<Cell> cells_;            // by slot
  std::vector<int> members_;           // ids grouped by slot
  std::vector<std::uint32_t> position_of_;  // by index into ids
  std::vector<float> xs_, ys_, zs_;    // point coordinates by position
  std::vector<std::uint32_t> begin_;   // slot -> first member; size cells + 1
  Cell min_, max_;
  // Over the occupied box, rows along x with one extra entry at each row's
  // end: the first slot at or after that cell in cell order (cellCount()
  // past the last), with kOccupied set where it is that cell's own, when
  // the box is small enough to fill cheaply. A lookup is then one load
  // instead of a hash and a probe, and the members of a run of cells along
  // x are the positions between two entries: the hot steps of the neighbour
  // searches. Empty: use table_.
  static constexpr std::uint32_t kOccupied = 0x80000000u;  // slots are < 2^31 (ids are int)
  std::vector<std::uint32_t> next_slot_;
  std::size_t rowStart(std::uint32_t y, std::uint32_t z) const {
    return (static_cast<std::size_t>(z) * extent_[1] + y) * (std::size_t{extent_[0]} + 1);
  }
  std::uint32_t extent_[3] = {0, 0, 0};
};

// Whether a cell is one of a set of cells or one of their 26 neighbours.
// A bitmap over the set's box grown by one cell, dilated once, so that a
// lookup is one load; a set whose box is too large for its cells keeps a
// hash table and looks up the cell and its neighbours instead.
class CellNeighbourhood {
 public:
  // `cells` may repeat a cell.
  explicit CellNeighbourhood(const std::vector<Cell>& cells);
  bool contains(const Cell& c) const;
  // Whether the bitmap is used (else the hash table).
  bool dense() const { return !near_.empty(); }

 private:
  CellTable table_;                 // the cells, when not dense
  std::vector<std::uint8_t> near_;  // by offset in the grown box, x fastest
  std::int64_t low_[3] = {0, 0, 0};
  std::int64_t size_[3] = {0, 0, 0};
};

// One point per occupied voxel of edge `leaf_m`, the centroid of its points,
// voxels in PCL VoxelGrid's order (z, y, x of the voxel coordinates): the
// same voxels and (up to float rounding) the same centroids as
// pcl::VoxelGrid with default settings.
Cloud voxelCentroids(std::span<const Eigen::Vector3f> points, double leaf_m);

// voxelCentroids over points given a chunk at a time (a depth image's rows
// as they are back-projected, so that the full-resolution cloud is never
// allocated): the same voxels and centroids as voxelCentroids over the
// chunks in order.
class VoxelAccumulator {
 public:
  // `expected_points` only sizes the table.
  VoxelAccumulator(double leaf_m, std::size_t expected_points);
  void add(std::span<const Eigen::Vector3f> points);
  // The points (x[i], y[i], z[i]), i < n: the same as add() of them.
  void add(const float* x, const float* y, const float* z, std::size_t n);
  std::size_t pointsAdded() const { return points_added_; }
  // The centroids, in voxelCentroids' order.
  Cloud centroids() const;

 private:
  static constexpr std::size_t kBlockPoints = 1024;  // 37 KiB of scratch below: stays in L2
  void addBlock(const float* x, const float* y, const float* z, std::size_t n);

  float inverse_leaf_;
  CellTable table_;
  std::vector<Eigen::Vector3d> sums_;  // by table slot
  std::vector<std::uint32_t> counts_;
  std::size_t points_added_ = 0;
  // Scratch of addBlock, by point: cell coordinates, whether it starts a
  // run; by run: first point (one more at the end), cell hash; and add()'s
  // coordinates.
  std::vector<std::int32_t> cell_x_, cell_y_, cell_z_;
  std::vector<std::uint32_t> run_start_;
  std::vector<std::uint8_t> starts_run_;  // by point, padded to whole 8-byte words
  std::vector<std::uint64_t> run_hash_;
  std::vector<float> x_, y_, z_;
};

// Connected components of the graph "distance < tolerance_m" over
// points[ids] (what pcl::EuclideanClusterExtraction computes with a
// kd-tree): components with min_points..max_points points, each as
// ascending indices into `points`, largest first, ties by smallest index.
std::vector<std::vector<int>> euclideanClusters(std::span<const Eigen::Vector3f> points, std::span<const int> ids,
                                                double tolerance_m, int min_points, int max_points);

// For every query id, the mean distance to its k nearest other points of
// the whole of `points` (what pcl::StatisticalOutlierRemoval computes with a
// kd-tree over its input cloud, also when it filters only some indices),
// exact: the search widens its block of cells until no point outside can be
// nearer (or, far from everything, ranks every point).
// `typical_kth_distance_m` only affects speed (cells are half of it, blocks
// start 5 cells wide). Requires points.size() > k.
std::vector<float> meanNeighbourDistances(std::span<const Eigen::Vector3f> points, std::span<const int> query_ids,
                                          int k, double typical_kth_distance_m);

}  // namespace semmap::grid
