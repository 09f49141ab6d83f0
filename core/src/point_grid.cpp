#include "point_grid.h"

#include <algorithm>
#include <array>
#include <limits>
#include <numeric>
#include <tuple>
#include <utility>

namespace semmap::grid {
namespace {

std::size_t powerOfTwoAtLeast(std::size_t n) {
  std::size_t p = 16;
  while (p < n) p <<= 1;
  return p;
}

Cell offset(const Cell& c, int dx, int dy, int dz) { return {c.x + dx, c.y + dy, c.z + dz}; }

// The 13 neighbour offsets that come after (0, 0, 0) in (z, y, x) order:
// visiting only these from every cell visits every pair of adjacent cells once.
constexpr std::array<std::array<int, 3>, 13> kForwardOffsets = {{{1, 0, 0},
                                                                 {-1, 1, 0},
                                                                 {0, 1, 0},
                                                                 {1, 1, 0},
                                                                 {-1, -1, 1},
                                                                 {0, -1, 1},
                                                                 {1, -1, 1},
                                                                 {-1, 0, 1},
                                                                 {0, 0, 1},
                                                                 {1, 0, 1},
                                                                 {-1, 1, 1},
                                                                 {0, 1, 1},
                                                                 {1, 1, 1}}};

// The smallest and largest coordinates per axis of non-empty `cells`.
std::pair<Cell, Cell> cellBounds(const std::vector<Cell>& cells) {
  Cell lo = cells.front(), hi = cells.front();
  for (const Cell& c : cells) {
    lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)};
    hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
  }
  return {lo, hi};
}

// Slots 0..n-1 of `cells` (distinct) sorted by cellLess. Sorting one 64-bit
// key per cell (z, y, x offsets from the smallest, 21 bits each) instead of
// comparing cells through their slots: the keys sort in cellLess order and
// are unique. A box too large for 21 bits an axis sorts the slots directly.
std::vector<std::uint32_t> slotsInCellOrder(const std::vector<Cell>& cells) {
  std::vector<std::uint32_t> order(cells.size());
  std::iota(order.begin(), order.end(), 0u);
  if (cells.empty()) return order;
  const auto [lo, hi] = cellBounds(cells);
  constexpr std::int64_t kAxisBits = 21;
  constexpr std::int64_t kAxisCells = std::int64_t{1} << kAxisBits;
  if (std::int64_t{hi.x} - lo.x >= kAxisCells || std::int64_t{hi.y} - lo.y >= kAxisCells ||
      std::int64_t{hi.z} - lo.z >= kAxisCells) {
    std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return cellLess(cells[a], cells[b]); });
    return order;
  }
  struct Keyed {
    std::uint64_t key;
    std::uint32_t slot;
  };
  std::vector<Keyed> keyed(cells.size());
  for (std::uint32_t slot = 0; slot < cells.size(); ++slot) {
    const Cell& c = cells[slot];
    const auto dx = static_cast<std::uint64_t>(std::int64_t{c.x} - lo.x);
    const auto dy = static_cast<std::uint64_t>(std::int64_t{c.y} - lo.y);
    const auto dz = static_cast<std::uint64_t>(std::int64_t{c.z} - lo.z);
    keyed[slot] = {(dz << (2 * kAxisBits)) | (dy << kAxisBits) | dx, slot};
  }
  std::sort(keyed.begin(), keyed.end(), [](const Keyed& a, const Keyed& b) { return a.key < b.key; });
  for (std::size_t i = 0; i < keyed.size(); ++i) order[i] = keyed[i].slot;
  return order;
}

}  // namespace

CellTable::CellTable(std::size_t expected_cells)
    : table_(powerOfTwoAtLeast(2 * expected_cells), kEmpty), mask_(table_.size() - 1) {
  cells_.reserve(expected_cells);
}

std::uint32_t CellTable::findOrInsert(const Cell& c) {
  std::size_t i = hash(c) & mask_;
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

std::uint32_t CellTable::find(const Cell& c) const {
  std::size_t i = hash(c) & mask_;
  while (true) {
    const std::uint32_t slot = table_[i];
    if (slot == kEmpty || cells_[slot] == c) return slot;
    i = (i + 1) & mask_;
  }
}

void CellTable::grow() {
  table_.assign(table_.size() * 2, kEmpty);
  mask_ = table_.size() - 1;
  for (std::uint32_t slot = 0; slot < cells_.size(); ++slot) {
    std::size_t i = hash(cells_[slot]) & mask_;
    while (table_[i] != kEmpty) i = (i + 1) & mask_;
    table_[i] = slot;
  }
}

CellIndex::CellIndex(std::span<const Eigen::Vector3f> points, std::span<const int> ids, float cell_size_m)
    : cell_size_(cell_size_m), inverse_size_(1.0f / cell_size_m), table_(ids.size() / 4 + 16) {
  std::vector<std::uint32_t> slot_of(ids.size());
  std::uint32_t last = CellTable::kEmpty;
  Cell last_cell;
  for (std::size_t n = 0; n < ids.size(); ++n) {
    const Cell c = cellOf(points[static_cast<std::size_t>(ids[n])], inverse_size_);
    // Neighbouring ids are often in the same cell (image rows, voxel order).
    if (last == CellTable::kEmpty || !(c == last_cell)) {
      last = table_.findOrInsert(c);
      last_cell = c;
    }
    slot_of[n] = last;
  }
  begin_.assign(table_.size() + 1, 0);
  for (std::uint32_t s : slot_of) ++begin_[s + 1];
  std::partial_sum(begin_.begin(), begin_.end(), begin_.begin());
  std::vector<std::uint32_t> fill(begin_.begin(), begin_.end() - 1);
  members_.resize(ids.size());
  points_.resize(ids.size());
  for (std::size_t n = 0; n < ids.size(); ++n) {
    const std::uint32_t position = fill[slot_of[n]]++;
    members_[position] = ids[n];
    points_[position] = points[static_cast<std::size_t>(ids[n])];
  }
  if (table_.size() > 0) {
    std::tie(min_, max_) = cellBounds(table_.cells());
    const std::int64_t nx = std::int64_t{max_.x} - min_.x + 1, ny = std::int64_t{max_.y} - min_.y + 1,
                       nz = std::int64_t{max_.z} - min_.z + 1;
    // A depth frame's points fill a few percent of their box: a box of up
    // to kDenseCellsPerPoint cells per point (4 bytes each) costs less to
    // clear than the hash lookups it saves.
    constexpr std::int64_t kDenseCellsPerPoint = 64, kDenseMinCells = 1 << 16;
    const std::int64_t limit = std::max<std::int64_t>(kDenseMinCells, kDenseCellsPerPoint * static_cast<std::int64_t>(ids.size()));
    if (nx <= limit && ny <= limit && nz <= limit && nx * ny <= limit && nx * ny * nz <= limit) {
      extent_[0] = static_cast<std::uint32_t>(nx);
      extent_[1] = static_cast<std::uint32_t>(ny);
      extent_[2] = static_cast<std::uint32_t>(nz);
      dense_.assign(static_cast<std::size_t>(nx * ny * nz), CellTable::kEmpty);
      const std::vector<Cell>& cells = table_.cells();
      for (std::uint32_t slot = 0; slot < cells.size(); ++slot) {
        const Cell& c = cells[slot];
        dense_[(static_cast<std::size_t>(c.z - min_.z) * extent_[1] + static_cast<std::size_t>(c.y - min_.y)) *
                   extent_[0] +
               static_cast<std::size_t>(c.x - min_.x)] = slot;
      }
    }
  }
}

Cloud voxelCentroids(std::span<const Eigen::Vector3f> points, double leaf_m) {
  if (points.empty()) return {};
  const float inverse_leaf = 1.0f / static_cast<float>(leaf_m);
  CellTable table(points.size() / 8 + 16);
  std::vector<Eigen::Vector3d> sums;
  std::vector<std::uint32_t> counts;
  sums.reserve(points.size() / 8 + 16);
  counts.reserve(points.size() / 8 + 16);
  std::uint32_t last = CellTable::kEmpty;
  Cell last_cell;
  for (const Eigen::Vector3f& p : points) {
    const Cell c = cellOf(p, inverse_leaf);
    // Consecutive pixels of an image row mostly fall into the same voxel:
    // only a change of voxel needs the hash table.
    if (last == CellTable::kEmpty || !(c == last_cell)) {
      last = table.findOrInsert(c);
      last_cell = c;
      if (last == sums.size()) {
        sums.emplace_back(Eigen::Vector3d::Zero());
        counts.push_back(0);
      }
    }
    sums[last] += p.cast<double>();
    ++counts[last];
  }
  const std::vector<std::uint32_t> order = slotsInCellOrder(table.cells());
  Cloud out;
  out.reserve(order.size());
  for (std::uint32_t s : order) out.push_back((sums[s] / static_cast<double>(counts[s])).cast<float>());
  return out;
}

std::vector<std::vector<int>> euclideanClusters(std::span<const Eigen::Vector3f> points, std::span<const int> ids,
                                                double tolerance_m, int min_points, int max_points) {
  std::vector<std::vector<int>> out;
  if (ids.empty()) return out;
  // Cells of edge = tolerance: every neighbour of a point is in its own or
  // one of the 26 adjacent cells.
  const CellIndex index(points, ids, static_cast<float>(tolerance_m));
  // kd-tree radius search (FLANN) counts neighbours strictly inside the radius.
  const float tolerance2 = static_cast<float>(tolerance_m * tolerance_m);
  std::vector<std::uint32_t> parent(index.memberCount());
  std::iota(parent.begin(), parent.end(), 0u);
  auto root = [&](std::uint32_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  auto join = [&](std::uint32_t a, std::uint32_t b) {
    a = root(a);
    b = root(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  };
  auto near = [&](std::uint32_t a, std::uint32_t b) {
    return (index.pointAt(a) - index.pointAt(b)).squaredNorm() < tolerance2;
  };
  // Whether all of a cell's points are in one component (so far): then a
  // neighbouring cell needs only its first link to it, and none once it is
  // in that component too. Components only ever merge, so a true stays true.
  std::vector<std::uint8_t> whole(index.cellCount(), 0);
  auto isWhole = [&](std::size_t cell) {
    if (whole[cell]) return true;
    const std::uint32_t r = root(index.begin(cell));
    for (std::uint32_t a = index.begin(cell) + 1; a < index.end(cell); ++a) {
      if (root(a) != r) return false;
    }
    whole[cell] = 1;
    return true;
  };
  // Links every point of `other` to the component of the whole cell `cell`
  // if any point of it is near: the first near point settles it.
  auto linkToWhole = [&](std::size_t cell, std::size_t other) {
    for (std::uint32_t b = index.begin(other); b < index.end(other); ++b) {
      if (root(b) == root(index.begin(cell))) continue;
      for (std::uint32_t a = index.begin(cell); a < index.end(cell); ++a) {
        if (near(a, b)) {
          join(a, b);
          break;
        }
      }
    }
  };
  for (std::size_t s = 0; s < index.cellCount(); ++s) {
    const std::uint32_t b0 = index.begin(s), e0 = index.end(s);
    for (std::uint32_t a = b0; a < e0; ++a) {
      for (std::uint32_t b = a + 1; b < e0; ++b) {
        if (near(a, b)) join(a, b);
      }
    }
    const Cell& c = index.cell(s);
    for (const auto& o : kForwardOffsets) {
      const std::uint32_t t = index.slotOf(offset(c, o[0], o[1], o[2]));
      if (t == CellTable::kEmpty) continue;
      // Only links between different components change the result: a cell
      // that is one component needs one link per component of the other.
      if (isWhole(s)) {
        linkToWhole(s, t);
      } else if (isWhole(t)) {
        linkToWhole(t, s);
      } else {
        for (std::uint32_t a = b0; a < e0; ++a) {
          for (std::uint32_t b = index.begin(t); b < index.end(t); ++b) {
            if (near(a, b)) join(a, b);
          }
        }
      }
    }
  }
  // Group positions by root.
  std::vector<int> group_of(parent.size(), -1);
  std::vector<std::vector<int>> groups;
  for (std::uint32_t i = 0; i < parent.size(); ++i) {
    const std::uint32_t r = root(i);
    if (group_of[r] < 0) {
      group_of[r] = static_cast<int>(groups.size());
      groups.emplace_back();
    }
    groups[static_cast<std::size_t>(group_of[r])].push_back(index.idAt(i));
  }
  for (auto& g : groups) {
    const int size = static_cast<int>(g.size());
    if (size < min_points || size > max_points) continue;
    std::sort(g.begin(), g.end());
    out.push_back(std::move(g));
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    if (a.size() != b.size()) return a.size() > b.size();
    return a.front() < b.front();
  });
  return out;
}

std::vector<float> meanNeighbourDistances(std::span<const Eigen::Vector3f> points, std::span<const int> query_ids,
                                          int k, double typical_kth_distance_m) {
  std::vector<float> out(query_ids.size(), 0.0f);
  if (query_ids.empty() || static_cast<int>(points.size()) <= k) return out;
  std::vector<int> all(points.size());
  std::iota(all.begin(), all.end(), 0);
  // Cells of half the typical k-th neighbour distance and blocks of 5^3
  // cells around a query's cell: the block reaches at least that distance
  // in every direction (so it usually settles at once) while holding far
  // fewer points than 3^3 cells of the full distance would.
  constexpr int kBaseRadius = 2;
  const CellIndex index(points, all, static_cast<float>(typical_kth_distance_m / kBaseRadius));
  const double cell = index.cellSize();
  // The query's position in `out` by point id (-1: not a query).
  std::vector<int> query_of(points.size(), -1);
  for (std::size_t q = 0; q < query_ids.size(); ++q) query_of[static_cast<std::size_t>(query_ids[q])] = static_cast<int>(q);
  const int span_cells =
      std::max({index.maxCell().x - index.minCell().x, index.maxCell().y - index.minCell().y,
                index.maxCell().z - index.minCell().z});

  // The candidates' squared distances: every point of the query's block
  // (within the query's bound, when it has one).
  std::vector<float> d2;
  // How far p is from the outside of the (2r+1)^3 block of cells around its
  // cell c: no point outside the block is nearer than that.
  auto clearance = [&](const Eigen::Vector3f& p, const Cell& c, int r) {
    const Eigen::Vector3d lo = Eigen::Vector3d(c.x - r, c.y - r, c.z - r) * cell;
    const Eigen::Vector3d hi = Eigen::Vector3d(c.x + r + 1, c.y + r + 1, c.z + r + 1) * cell;
    const Eigen::Vector3d q = p.cast<double>();
    return std::min((q - lo).minCoeff(), (hi - q).minCoeff());
  };
  // Whether the k + 1 smallest of d2 (moved to its front) are the k + 1
  // nearest of all points: the (k+1)-th is no farther than the block's
  // clearance, or the block covers every occupied cell.
  // Moves the k + 1 smallest of d2 to its front, d2[k] the largest of them.
  // Neighbouring queries have about the same (k+1)-th distance: split at the
  // last one's first (without branches: which side a candidate falls on is
  // a coin toss), and the k + 1 smallest are the values below it give or
  // take a few, taken off or added one extreme at a time; only when many are
  // off does a selection run (over the one side that holds the k-th).
  constexpr std::size_t kFewOff = 8;
  float guess2 = static_cast<float>(typical_kth_distance_m * typical_kth_distance_m);
  std::vector<float> below, above;
  auto selectNearest = [&] {
    const std::size_t want = static_cast<std::size_t>(k) + 1, n = d2.size();
    below.resize(n);
    above.resize(n);
    std::size_t nb = 0, na = 0;
    for (const float d : d2) {
      below[nb] = d;
      above[na] = d;
      const bool low = d <= guess2;
      nb += low ? 1 : 0;
      na += low ? 0 : 1;
    }
    auto argExtreme = [](const std::vector<float>& v, std::size_t size, bool largest) {
      std::size_t at = 0;
      for (std::size_t i = 1; i < size; ++i) {
        if (largest ? v[i] > v[at] : v[i] < v[at]) at = i;
      }
      return at;
    };
    if (nb >= want && nb - want <= kFewOff) {
      for (; nb > want; --nb) std::swap(below[argExtreme(below, nb, true)], below[nb - 1]);  // largest to the end
      std::swap(below[argExtreme(below, want, true)], below[want - 1]);
      // below[0..nb) are the k + 1 nearest; the taken-off ones follow them.
      nb = n - na;
    } else if (nb < want && want - nb <= kFewOff) {
      // Every value above the guess is larger than every value below it: the
      // smallest of above, in increasing order, come next.
      for (; nb < want; ++nb) {
        const std::size_t at = argExtreme(above, na, false);
        below[nb] = above[at];
        above[at] = above[--na];
      }
    } else if (nb >= want) {
      std::nth_element(below.begin(), below.begin() + k, below.begin() + static_cast<std::ptrdiff_t>(nb));
      nb = n - na;
    } else {
      std::copy(above.begin(), above.begin() + static_cast<std::ptrdiff_t>(na), below.begin() + static_cast<std::ptrdiff_t>(nb));
      std::nth_element(below.begin() + static_cast<std::ptrdiff_t>(nb), below.begin() + k, below.begin() + static_cast<std::ptrdiff_t>(n));
      nb = n;
      na = 0;
    }
    std::copy(below.begin(), below.begin() + static_cast<std::ptrdiff_t>(nb), d2.begin());
    std::copy(above.begin(), above.begin() + static_cast<std::ptrdiff_t>(na), d2.begin() + static_cast<std::ptrdiff_t>(nb));
    guess2 = d2[static_cast<std::size_t>(k)];
  };
  auto settled = [&](const Eigen::Vector3f& p, const Cell& c, int r) {
    if (r > span_cells) {
      if (static_cast<int>(d2.size()) > k) selectNearest();
      return true;
    }
    if (static_cast<int>(d2.size()) <= k) return false;
    selectNearest();
    return std::sqrt(static_cast<double>(d2[static_cast<std::size_t>(k)])) <= clearance(p, c, r);
  };
  // Adds the candidates of the cells at Chebyshev distance exactly r from c
  // (the shell that widens the block from radius r - 1 to r).
  auto addShell = [&](const Eigen::Vector3f& p, const Cell& c, int r, float bound2) {
    for (int dz = -r; dz <= r; ++dz) {
      for (int dy = -r; dy <= r; ++dy) {
        const bool face = dz == -r || dz == r || dy == -r || dy == r;
        for (int dx = -r; dx <= r; dx += face ? 1 : 2 * r) {
          const std::uint32_t t = index.slotOf(offset(c, dx, dy, dz));
          if (t == CellTable::kEmpty) continue;
          for (std::uint32_t b = index.begin(t); b < index.end(t); ++b) {
            const float d = (p - index.pointAt(b)).squaredNorm();
            if (d <= bound2) d2.push_back(d);
          }
        }
      }
    }
  };

  // The base block is shared by every query of a cell: gather its points
  // once per cell, coordinates apart so that the distances vectorize.
  std::vector<float> block_x, block_y, block_z, block_d2;
  for (std::size_t s = 0; s < index.cellCount(); ++s) {
    bool has_query = false;
    for (std::uint32_t a = index.begin(s); a < index.end(s) && !has_query; ++a) has_query = query_of[index.idAt(a)] >= 0;
    if (!has_query) continue;
    const Cell& c = index.cell(s);
    block_x.clear();
    block_y.clear();
    block_z.clear();
    for (int dz = -kBaseRadius; dz <= kBaseRadius; ++dz) {
      for (int dy = -kBaseRadius; dy <= kBaseRadius; ++dy) {
        for (int dx = -kBaseRadius; dx <= kBaseRadius; ++dx) {
          const std::uint32_t t = index.slotOf(offset(c, dx, dy, dz));
          if (t == CellTable::kEmpty) continue;
          for (std::uint32_t b = index.begin(t); b < index.end(t); ++b) {
            const Eigen::Vector3f& q = index.pointAt(b);
            block_x.push_back(q.x());
            block_y.push_back(q.y());
            block_z.push_back(q.z());
          }
        }
      }
    }
    const std::size_t block_size = block_x.size();
    block_d2.resize(block_size);
    // The previous query's (k+1)-th nearest distance bounds this one's by
    // the triangle inequality (its k + 1 nearest are within that plus the
    // step between the two): only candidates within the bound need ranking.
    double previous_radius = -1.0;
    Eigen::Vector3f previous;
    for (std::uint32_t a = index.begin(s); a < index.end(s); ++a) {
      const int q = query_of[index.idAt(a)];
      if (q < 0) continue;
      const Eigen::Vector3f& p = index.pointAt(a);
      // Summed in the order of Eigen's squaredNorm, so that the distances
      // are the same floats as those of the shells and of the kd-tree.
      for (std::size_t b = 0; b < block_size; ++b) {
        const float dx = p.x() - block_x[b], dy = p.y() - block_y[b], dz = p.z() - block_z[b];
        block_d2[b] = dx * dx + dy * dy + dz * dz;
      }
      float bound2 = std::numeric_limits<float>::infinity();
      if (previous_radius >= 0.0) {
        const double bound = previous_radius + static_cast<double>((p - previous).norm());
        bound2 = static_cast<float>(bound * bound * (1.0 + 1e-6));  // float rounding of d2
      }
      d2.resize(block_size);
      std::size_t n = 0;
      for (std::size_t b = 0; b < block_size; ++b) {  // branch-free compaction
        d2[n] = block_d2[b];
        n += block_d2[b] <= bound2 ? 1 : 0;
      }
      d2.resize(n);
      // Sometimes (sparse surroundings, a point near its block's side) the
      // block is too small: widen it shell by shell until the result is
      // exact. Points beyond the bound cannot be among the k + 1 nearest.
      for (int r = kBaseRadius; !settled(p, c, r);) addShell(p, c, ++r, bound2);
      if (static_cast<int>(d2.size()) > k) {
        previous_radius = std::sqrt(static_cast<double>(d2[static_cast<std::size_t>(k)]));
        previous = p;
      }
      // The k + 1 nearest include the query itself (distance 0), which PCL
      // drops as its first result: sum the k + 1 and take the smallest off.
      const std::size_t nearest = std::min<std::size_t>(static_cast<std::size_t>(k) + 1, d2.size());
      double sum = 0.0;
      float smallest = d2.empty() ? 0.0f : d2[0];
      for (std::size_t i = 0; i < nearest; ++i) {
        sum += std::sqrt(static_cast<double>(d2[i]));
        smallest = std::min(smallest, d2[i]);
      }
      sum -= std::sqrt(static_cast<double>(smallest));
      out[static_cast<std::size_t>(q)] = static_cast<float>(sum / k);
    }
  }
  return out;
}

}  // namespace semmap::grid
