#include "point_grid.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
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

// The 13 neighbours that come after (0, 0, 0) in (z, y, x) order, as runs
// along x {dx of the first, dy, dz, cells}: visiting only these from every
// cell visits every pair of adjacent cells once. A run's occupied cells are
// one range of slots (two lookups instead of one a cell).
struct ForwardRun {
  int dx, dy, dz, cells;
};
constexpr std::array<ForwardRun, 5> kForwardRuns = {{{1, 0, 0, 1}, {-1, 1, 0, 3}, {-1, -1, 1, 3}, {-1, 0, 1, 3}, {-1, 1, 1, 3}}};

// The smallest and largest coordinates per axis of non-empty `cells`.
std::pair<Cell, Cell> cellBounds(const std::vector<Cell>& cells) {
  Cell lo = cells.front(), hi = cells.front();
  for (const Cell& c : cells) {
    lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)};
    hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
  }
  return {lo, hi};
}

// The `want` smallest of one query's candidate squared distances. Ranked
// by a histogram over [0, 2 guess), the guess being the previous query's
// want-th: neighbouring queries have about the same, and squared distances
// to the points of a surface spread evenly (as the area within a radius
// does), so the bucket that holds the want-th holds a few values, and only
// those need sorting. The last bucket takes everything beyond.
class NearestSelector {
 public:
  explicit NearestSelector(std::size_t want) : want_(want), nearest_(want + 1) {}

  // Starts a query whose want-th smallest is expected near guess2.
  void start(float guess2) {
    const float scale = static_cast<float>(kBuckets) / (2.0f * guess2);
    scale_ = std::isfinite(scale) ? scale : 0.0f;  // a guess of 0: one bucket, all ranked
    size_ = 0;
    counted_ = 0;
    count_.fill(0);
  }
  // Adds the squared distances from p to the n points (xs, ys, zs), to be
  // counted by count() before rank(): a query's candidates come a run of
  // cells at a time, a few points each, and are counted all at once.
  void append(const Eigen::Vector3f& p, const float* xs, const float* ys, const float* zs, std::size_t n) {
    const std::size_t first = size_;
    makeRoom(n);
    size_ += n;
    // Raw pointers, so that the loop vectorizes. Summed (x^2 + y^2) + z^2,
    // as FLANN's L2 (the kd-tree's) sums them: the same floats. (Eigen's
    // squaredNorm sums x^2 + (y^2 + z^2), which the widened blocks' shells
    // used until they read the index's arrays too.)
    float* values = d2_.data() + first;
    std::uint32_t* buckets = bucket_of_.data() + first;
    const float scale = scale_;  // a local: the float stores could alias the member
    for (std::size_t i = 0; i < n; ++i) {
      const float dx = p.x() - xs[i], dy = p.y() - ys[i], dz = p.z() - zs[i];
      const float d = dx * dx + dy * dy + dz * dz;
      values[i] = d;
      buckets[i] = bucketOf(d, scale);
    }
  }
  // Counts the candidates appended since the last count() into the histogram.
  void count() {
    const std::uint32_t* buckets = bucket_of_.data();
    // Four histograms, so that increments of one bucket in a row do not
    // wait for each other; members, zeroed as they are merged (a local
    // array's zeroing per call was a tenth of the search's time).
    std::size_t i = counted_;
    for (; i + 4 <= size_; i += 4) {
      ++partial_[0][buckets[i]];
      ++partial_[1][buckets[i + 1]];
      ++partial_[2][buckets[i + 2]];
      ++partial_[3][buckets[i + 3]];
    }
    for (; i < size_; ++i) ++partial_[0][buckets[i]];
    for (std::size_t b = 0; b <= kBuckets; ++b) {
      count_[b] += partial_[0][b] + partial_[1][b] + partial_[2][b] + partial_[3][b];
      partial_[0][b] = partial_[1][b] = partial_[2][b] = partial_[3][b] = 0;
    }
    counted_ = size_;
  }
  std::size_t size() const { return size_; }

  // The want-th smallest candidate (requires size() >= want, all counted);
  // also keeps the want smallest for sumOfNearestDistances().
  float rank() {
    std::size_t below = 0;
    std::uint32_t nth = 0;
    while (below + count_[nth] < want_) below += count_[nth++];
    if (ranked_.size() < count_[nth] + 1) ranked_.resize(count_[nth] + 1);
    const float* values = d2_.data();
    const std::uint32_t* buckets = bucket_of_.data();
    float* into_ranked = ranked_.data();
    float* into_nearest = nearest_.data();
    std::size_t in_bucket = 0, in_lower = 0;
    for (std::size_t i = 0; i < size_; ++i) {  // branch-free compactions
      const float v = values[i];
      into_ranked[in_bucket] = v;
      in_bucket += buckets[i] == nth ? 1 : 0;
      into_nearest[in_lower] = v;
      in_lower += buckets[i] < nth ? 1 : 0;
    }
    // The lower buckets' `below` values, then the smallest of the bucket.
    const auto rank = static_cast<std::ptrdiff_t>(want_ - below - 1);
    std::nth_element(ranked_.begin(), ranked_.begin() + rank, ranked_.begin() + static_cast<std::ptrdiff_t>(in_bucket));
    std::copy(ranked_.begin(), ranked_.begin() + rank + 1, nearest_.begin() + static_cast<std::ptrdiff_t>(below));
    return ranked_[static_cast<std::size_t>(rank)];
  }
  // The sum of the square roots of the want smallest, after rank().
  double sumOfNearestDistances() {
    // Square roots in a loop of their own and two sums, so that both
    // vectorize or pipeline.
    double* roots = roots_.data();
    for (std::size_t i = 0; i < want_; ++i) roots[i] = std::sqrt(static_cast<double>(nearest_[i]));
    double even = 0.0, odd = 0.0;
    std::size_t i = 0;
    for (; i + 1 < want_; i += 2) {
      even += roots[i];
      odd += roots[i + 1];
    }
    if (i < want_) even += roots[i];
    return even + odd;
  }

 private:
  static constexpr std::uint32_t kBuckets = 32;
  static std::uint32_t bucketOf(float d, float scale) {
    const float x = d * scale;
    constexpr auto kTop = static_cast<float>(kBuckets);
    return static_cast<std::uint32_t>(static_cast<std::int32_t>(x < kTop ? x : kTop));
  }

  // Grows the candidate buffers (never shrunk, never cleared: size_ says
  // how much of them holds this query's candidates) for n more.
  void makeRoom(std::size_t n) {
    if (size_ + n <= d2_.size()) return;
    const std::size_t capacity = std::max(2 * d2_.size(), size_ + n);
    d2_.resize(capacity);
    bucket_of_.resize(capacity);
  }

  std::size_t want_;
  float scale_ = 0.0f;  // bucket = squared distance * scale_, at most kBuckets
  std::size_t size_ = 0;  // candidates of this query: the first size_ of d2_ and bucket_of_
  std::size_t counted_ = 0;  // of which the histogram holds the first counted_
  std::vector<float> d2_;
  std::vector<std::uint32_t> bucket_of_;
  std::array<std::uint32_t, kBuckets + 1> count_{};
  std::array<std::array<std::uint32_t, kBuckets + 1>, 4> partial_{};  // count()'s, zero between calls
  std::vector<float> ranked_;  // the want-th's bucket
  std::vector<float> nearest_;  // want + 1: room for a compaction's last write
  std::vector<double> roots_ = std::vector<double>(want_);
};

}  // namespace

// Slots 0..n-1 of `cells` sorted by cellLess, stably (equal cells keep
// their order). Each cell's offset in the cells' bounding box, x fastest,
// is a key in cellLess order; when the box has at most 2^32 cells the keys
// are sorted by a radix sort (a few linear passes instead of n log n
// comparisons), else the slots are compared through their cells.
std::vector<std::uint32_t> slotsInCellOrder(const std::vector<Cell>& cells) {
  std::vector<std::uint32_t> order(cells.size());
  std::iota(order.begin(), order.end(), 0u);
  if (cells.empty()) return order;
  const auto [lo, hi] = cellBounds(cells);
  const std::uint64_t nx = static_cast<std::uint64_t>(std::int64_t{hi.x} - lo.x) + 1,
                      ny = static_cast<std::uint64_t>(std::int64_t{hi.y} - lo.y) + 1,
                      nz = static_cast<std::uint64_t>(std::int64_t{hi.z} - lo.z) + 1;
  // nx * ny * nz <= 2^32, tested by divisions: each side can be 2^32 cells
  // (coordinates clamped to int32), whose products overflow 64 bits.
  constexpr std::uint64_t kKeyCells = std::uint64_t{1} << 32;
  if (nx > kKeyCells || ny > kKeyCells / nx || nz > kKeyCells / (nx * ny)) {
    std::stable_sort(order.begin(), order.end(),
                     [&](std::uint32_t a, std::uint32_t b) { return cellLess(cells[a], cells[b]); });
    return order;
  }
  std::vector<std::uint32_t> keys(cells.size());
  for (std::size_t slot = 0; slot < cells.size(); ++slot) {
    const Cell& c = cells[slot];
    keys[slot] = static_cast<std::uint32_t>(
        (static_cast<std::uint64_t>(std::int64_t{c.z} - lo.z) * ny + static_cast<std::uint64_t>(std::int64_t{c.y} - lo.y)) * nx +
        static_cast<std::uint64_t>(std::int64_t{c.x} - lo.x));
  }
  // Least significant digit first; each pass is stable, so after the pass
  // of the highest digit that is not always 0 the keys are in order.
  constexpr int kDigitBits = 11;
  constexpr std::uint32_t kDigitMask = (1u << kDigitBits) - 1;
  const std::uint64_t largest_key = nx * ny * nz - 1;
  std::vector<std::uint32_t> sorted_keys(cells.size()), sorted_order(cells.size());
  std::vector<std::uint32_t> first(std::size_t{1} << kDigitBits);
  for (int shift = 0; shift < 32 && (largest_key >> shift) != 0; shift += kDigitBits) {
    std::fill(first.begin(), first.end(), 0u);
    for (const std::uint32_t key : keys) ++first[(key >> shift) & kDigitMask];
    std::exclusive_scan(first.begin(), first.end(), first.begin(), 0u);
    for (std::size_t i = 0; i < keys.size(); ++i) {
      const std::uint32_t at = first[(keys[i] >> shift) & kDigitMask]++;
      sorted_keys[at] = keys[i];
      sorted_order[at] = order[i];
    }
    keys.swap(sorted_keys);
    order.swap(sorted_order);
  }
  return order;
}

CellTable::CellTable(std::size_t expected_cells)
    : table_(powerOfTwoAtLeast(2 * expected_cells), kEmpty), mask_(table_.size() - 1) {
  cells_.reserve(expected_cells);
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
    : cell_size_(cell_size_m), table_(1) {
  // The members sorted by cell (z, y, x), stably (ids keep their order
  // inside a cell): the occupied cells of a row of the grid are then
  // consecutive slots, and their members consecutive positions. A radix
  // sort of the points' box offsets, cheaper than hashing every point.
  std::vector<Cell> cell_of(ids.size());
  const float inverse_size = 1.0f / cell_size_m;
  for (std::size_t n = 0; n < ids.size(); ++n) cell_of[n] = cellOf(points[static_cast<std::size_t>(ids[n])], inverse_size);
  const std::vector<std::uint32_t> order = slotsInCellOrder(cell_of);
  members_.resize(ids.size());
  xs_.resize(ids.size());
  ys_.resize(ids.size());
  zs_.resize(ids.size());
  position_of_.resize(ids.size());
  for (std::uint32_t position = 0; position < order.size(); ++position) {
    const std::uint32_t n = order[position];
    if (cells_.empty() || !(cell_of[n] == cells_.back())) {
      cells_.push_back(cell_of[n]);
      begin_.push_back(position);
    }
    position_of_[n] = position;
    members_[position] = ids[n];
    const Eigen::Vector3f& p = points[static_cast<std::size_t>(ids[n])];
    xs_[position] = p.x();
    ys_[position] = p.y();
    zs_[position] = p.z();
  }
  begin_.push_back(static_cast<std::uint32_t>(ids.size()));
  if (!cells_.empty()) {
    std::tie(min_, max_) = cellBounds(cells_);
    const std::int64_t nx = std::int64_t{max_.x} - min_.x + 1, ny = std::int64_t{max_.y} - min_.y + 1,
                       nz = std::int64_t{max_.z} - min_.z + 1;
    // A depth frame's points fill a few percent of their box: a box of up
    // to kDenseCellsPerPoint cells per point (4 bytes each) costs less to
    // fill than the hash lookups it saves.
    constexpr std::int64_t kDenseCellsPerPoint = 64, kDenseMinCells = 1 << 16;
    const std::int64_t limit = std::max<std::int64_t>(kDenseMinCells, kDenseCellsPerPoint * static_cast<std::int64_t>(ids.size()));
    if (nx <= limit && ny <= limit && nz <= limit && nx * ny <= limit && nx * ny * nz <= limit) {
      extent_[0] = static_cast<std::uint32_t>(nx);
      extent_[1] = static_cast<std::uint32_t>(ny);
      extent_[2] = static_cast<std::uint32_t>(nz);
      next_slot_.resize(static_cast<std::size_t>((nx + 1) * ny * nz));
      // Slots are in the array's order: each entry up to a slot's own gets
      // that slot.
      std::size_t filled = 0;
      for (std::uint32_t slot = 0; slot < cells_.size(); ++slot) {
        const Cell& c = cells_[slot];
        const std::size_t at = rowStart(static_cast<std::uint32_t>(c.y - min_.y), static_cast<std::uint32_t>(c.z - min_.z)) +
                               static_cast<std::size_t>(c.x - min_.x);
        std::fill(next_slot_.begin() + static_cast<std::ptrdiff_t>(filled), next_slot_.begin() + static_cast<std::ptrdiff_t>(at), slot);
        next_slot_[at] = slot | kOccupied;
        filled = at + 1;
      }
      std::fill(next_slot_.begin() + static_cast<std::ptrdiff_t>(filled), next_slot_.end(), static_cast<std::uint32_t>(cells_.size()));
    } else {
      table_ = CellTable(cells_.size());
      for (const Cell& c : cells_) table_.findOrInsert(c);  // in slot order: each cell's entry is its slot
    }
  }
}

CellNeighbourhood::CellNeighbourhood(const std::vector<Cell>& cells) : table_(1) {
  if (cells.empty()) return;
  // The box grown by one cell on every side holds every neighbour. At most
  // 64 bytes per cell of the set (a compact object's box is a few times
  // its cells) or 64 KiB, else the hash table.
  const auto [lo, hi] = cellBounds(cells);
  low_[0] = std::int64_t{lo.x} - 1, low_[1] = std::int64_t{lo.y} - 1, low_[2] = std::int64_t{lo.z} - 1;
  size_[0] = std::int64_t{hi.x} - lo.x + 3, size_[1] = std::int64_t{hi.y} - lo.y + 3, size_[2] = std::int64_t{hi.z} - lo.z + 3;
  std::int64_t box = 1;
  constexpr std::int64_t kHuge = std::int64_t{1} << 40;  // products stay below 2^63
  for (const std::int64_t side : size_) box = side > kHuge / box ? kHuge : box * side;
  constexpr std::int64_t kBytesPerCell = 64, kMinBytes = 1 << 16;
  if (box > std::max(kMinBytes, kBytesPerCell * static_cast<std::int64_t>(cells.size()))) {
    table_ = CellTable(cells.size());
    for (const Cell& c : cells) table_.findOrInsert(c);
    return;
  }
  const auto nx = static_cast<std::size_t>(size_[0]), ny = static_cast<std::size_t>(size_[1]),
             nz = static_cast<std::size_t>(size_[2]);
  std::vector<std::uint8_t> marked(static_cast<std::size_t>(box), 0);
  for (const Cell& c : cells) {
    marked[(static_cast<std::size_t>(c.z - low_[2]) * ny + static_cast<std::size_t>(c.y - low_[1])) * nx +
           static_cast<std::size_t>(c.x - low_[0])] = 1;
  }
  // Dilation by a 3x3x3 block, one axis at a time: along an axis of `count`
  // cells whose neighbours are `stride` entries apart, every entry takes its
  // own and its two neighbours' marks. (The box's faces hold no cell of the
  // set, so no pass needs the cells beyond them.)
  auto dilate = [](const std::vector<std::uint8_t>& in, std::vector<std::uint8_t>& out, std::size_t stride,
                   std::size_t count) {
    for (std::size_t block = 0; block < in.size(); block += stride * count) {
      for (std::size_t k = 0; k < count; ++k) {
        const std::uint8_t* at = in.data() + block + k * stride;
        std::uint8_t* to = out.data() + block + k * stride;
        for (std::size_t i = 0; i < stride; ++i) {
          to[i] = at[i] | (k > 0 ? at[i - stride] : 0) | (k + 1 < count ? at[i + stride] : 0);
        }
      }
    }
  };
  near_.assign(marked.size(), 0);
  dilate(marked, near_, 1, nx);
  dilate(near_, marked, nx, ny);
  dilate(marked, near_, nx * ny, nz);
}

bool CellNeighbourhood::contains(const Cell& c) const {
  if (near_.empty()) {
    if (table_.size() == 0) return false;
    for (std::int64_t dz = -1; dz <= 1; ++dz) {
      for (std::int64_t dy = -1; dy <= 1; ++dy) {
        for (std::int64_t dx = -1; dx <= 1; ++dx) {
          const std::int64_t x = c.x + dx, y = c.y + dy, z = c.z + dz;  // beyond int32: no cell there
          if (x != static_cast<std::int32_t>(x) || y != static_cast<std::int32_t>(y) || z != static_cast<std::int32_t>(z)) continue;
          if (table_.find({static_cast<std::int32_t>(x), static_cast<std::int32_t>(y), static_cast<std::int32_t>(z)}) !=
              CellTable::kEmpty) {
            return true;
          }
        }
      }
    }
    return false;
  }
  const std::int64_t x = c.x - low_[0], y = c.y - low_[1], z = c.z - low_[2];
  if (x < 0 || y < 0 || z < 0 || x >= size_[0] || y >= size_[1] || z >= size_[2]) return false;
  return near_[static_cast<std::size_t>((z * size_[1] + y) * size_[0] + x)] != 0;
}

VoxelAccumulator::VoxelAccumulator(double leaf_m, std::size_t expected_points)
    : inverse_leaf_(1.0f / static_cast<float>(leaf_m)),
      table_(expected_points / 8 + 16),
      cell_x_(kBlockPoints),
      cell_y_(kBlockPoints),
      cell_z_(kBlockPoints),
      run_start_(kBlockPoints + 1),
      starts_run_(kBlockPoints + 8),
      run_hash_(kBlockPoints) {
  sums_.reserve(expected_points / 8 + 16);
  counts_.reserve(expected_points / 8 + 16);
}

void VoxelAccumulator::add(std::span<const Eigen::Vector3f> points) {
  x_.resize(kBlockPoints);
  y_.resize(kBlockPoints);
  z_.resize(kBlockPoints);
  for (std::size_t first = 0; first < points.size(); first += kBlockPoints) {
    const std::size_t n = std::min(kBlockPoints, points.size() - first);
    for (std::size_t i = 0; i < n; ++i) {
      x_[i] = points[first + i].x();
      y_[i] = points[first + i].y();
      z_[i] = points[first + i].z();
    }
    addBlock(x_.data(), y_.data(), z_.data(), n);
  }
}

void VoxelAccumulator::add(const float* x, const float* y, const float* z, std::size_t n) {
  for (std::size_t first = 0; first < n; first += kBlockPoints) {
    addBlock(x + first, y + first, z + first, std::min(kBlockPoints, n - first));
  }
}

void VoxelAccumulator::addBlock(const float* x, const float* y, const float* z, std::size_t n) {
  if (n == 0) return;
  points_added_ += n;
  // Consecutive pixels of an image row mostly fall into the same voxel:
  // only a change of voxel (a run's first point) needs the hash table.
  // Each step in a loop of its own, so that the cells vectorize and the
  // run boundaries are found without a branch per point; the lookups then
  // go run by run, each run's table entry prefetched a few runs ahead (the
  // lookups' latency, not their number, is most of the voxel grid's time).
  const float scale = inverse_leaf_;
  std::int32_t* cx = cell_x_.data();
  std::int32_t* cy = cell_y_.data();
  std::int32_t* cz = cell_z_.data();
  for (std::size_t i = 0; i < n; ++i) {
    cx[i] = floorToInt(x[i] * scale);
    cy[i] = floorToInt(y[i] * scale);
    cz[i] = floorToInt(z[i] * scale);
  }
  // Whether each point starts a run, as bytes (a loop that vectorizes),
  // then read 8 at a time: a run is a few points long, so most words hold
  // one start or none, and each start is one count-trailing-zeros (a
  // compaction point by point waited on its own stores).
  std::uint8_t* starts_run = starts_run_.data();
  starts_run[0] = 1;
  for (std::size_t i = 1; i < n; ++i) {
    starts_run[i] = static_cast<std::uint8_t>((cx[i] != cx[i - 1]) | (cy[i] != cy[i - 1]) | (cz[i] != cz[i - 1]));
  }
  std::fill(starts_run + n, starts_run + ((n + 7) & ~std::size_t{7}), std::uint8_t{0});
  std::uint32_t* start = run_start_.data();
  std::size_t runs = 0;
  for (std::size_t word_start = 0; word_start < n; word_start += 8) {
    std::uint64_t word;
    std::memcpy(&word, starts_run + word_start, sizeof word);
    while (word != 0) {  // bytes are 0 or 1: each set bit is a start, in memory order
      int bit;
      if constexpr (std::endian::native == std::endian::little) {
        bit = std::countr_zero(word);
        start[runs++] = static_cast<std::uint32_t>(word_start + static_cast<std::size_t>(bit / 8));
      } else {
        bit = 63 - std::countl_zero(word);
        start[runs++] = static_cast<std::uint32_t>(word_start + static_cast<std::size_t>(7 - bit / 8));
      }
      word &= ~(std::uint64_t{1} << bit);
    }
  }
  start[runs] = static_cast<std::uint32_t>(n);
  std::uint64_t* hash = run_hash_.data();
  for (std::size_t r = 0; r < runs; ++r) hash[r] = CellTable::hash({cx[start[r]], cy[start[r]], cz[start[r]]});
  constexpr std::size_t kPrefetchRuns = 4;
  for (std::size_t r = 0; r < runs; ++r) {
    if (r + kPrefetchRuns < runs) table_.prefetch(hash[r + kPrefetchRuns]);
    const std::uint32_t first = start[r], end = start[r + 1];
    const std::uint32_t slot = table_.findOrInsert({cx[first], cy[first], cz[first]}, hash[r]);
    if (slot == sums_.size()) {
      sums_.emplace_back(Eigen::Vector3d::Zero());
      counts_.push_back(0);
    }
    // The run summed in the points' order (so the same sums as point by
    // point) in scalar registers: sums of an Eigen vector went through
    // memory, each addition waiting for the last's store.
    double sx = sums_[slot].x(), sy = sums_[slot].y(), sz = sums_[slot].z();
    for (std::uint32_t i = first; i < end; ++i) {
      sx += static_cast<double>(x[i]);
      sy += static_cast<double>(y[i]);
      sz += static_cast<double>(z[i]);
    }
    sums_[slot] = {sx, sy, sz};
    counts_[slot] += end - first;
  }
}

Cloud VoxelAccumulator::centroids() const {
  if (sums_.empty()) return {};
  const std::vector<std::uint32_t> order = slotsInCellOrder(table_.cells());
  Cloud out;
  out.reserve(order.size());
  for (std::uint32_t s : order) out.push_back((sums_[s] / static_cast<double>(counts_[s])).cast<float>());
  return out;
}

Cloud voxelCentroids(std::span<const Eigen::Vector3f> points, double leaf_m) {
  VoxelAccumulator voxels(leaf_m, points.size());
  voxels.add(points);
  return voxels.centroids();
}

namespace {

// Components of the "nearer than the tolerance" graph over a CellIndex of
// edge = tolerance (every neighbour of a point is in its own or one of the
// 26 adjacent cells), as a union-find over index positions.
class ComponentLinker {
 public:
  ComponentLinker(const CellIndex& index, double tolerance_m)
      // kd-tree radius search (FLANN) counts neighbours strictly inside the radius.
      : index_(index),
        tolerance2_(static_cast<float>(tolerance_m * tolerance_m)),
        parent_(index.memberCount()),
        whole_(index.cellCount(), 0) {
    std::iota(parent_.begin(), parent_.end(), 0u);
  }

  // First every cell's own links, so that the second pass finds most cells
  // whole (a cell of edge = tolerance on a surface usually is): two whole
  // cells then need one root comparison, and a link only when they are
  // still apart.
  void linkAll() {
    for (std::size_t s = 0; s < index_.cellCount(); ++s) linkPairs(s, s);
    for (std::size_t s = 0; s < index_.cellCount(); ++s) {
      const Cell& c = index_.cell(s);
      for (const ForwardRun& run : kForwardRuns) {
        const auto [run_begin, run_end] = index_.rowSlots(offset(c, run.dx, run.dy, run.dz), run.cells);
        for (std::uint32_t t = run_begin; t < run_end; ++t) linkCells(s, t);
      }
    }
  }

  std::uint32_t root(std::uint32_t i) {
    while (parent_[i] != i) i = parent_[i] = parent_[parent_[i]];
    return i;
  }

 private:
  bool near(std::uint32_t a, std::uint32_t b) const {
    return (index_.pointAt(a) - index_.pointAt(b)).squaredNorm() < tolerance2_;
  }
  void join(std::uint32_t a, std::uint32_t b) {
    a = root(a);
    b = root(b);
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }

  // Only links between different components change the result: a cell that
  // is one component needs one link per component of the other.
  void linkCells(std::size_t s, std::size_t t) {
    const bool s_whole = isWhole(s), t_whole = isWhole(t);
    if (s_whole && t_whole && root(index_.begin(s)) == root(index_.begin(t))) return;  // one component already
    if (s_whole) {
      linkToWhole(s, t);
    } else if (t_whole) {
      linkToWhole(t, s);
    } else {
      linkPairs(s, t);
    }
  }

  // Every near pair of a point of cell s and one of cell t (each pair once when s == t).
  void linkPairs(std::size_t s, std::size_t t) {
    for (std::uint32_t a = index_.begin(s); a < index_.end(s); ++a) {
      for (std::uint32_t b = s == t ? a + 1 : index_.begin(t); b < index_.end(t); ++b) {
        if (near(a, b)) join(a, b);
      }
    }
  }

  // Whether all of a cell's points are in one component (so far): then a
  // neighbouring cell needs only its first link to it, and none once it is
  // in that component too. Components only ever merge, so a true stays true.
  bool isWhole(std::size_t cell) {
    if (whole_[cell]) return true;
    const std::uint32_t r = root(index_.begin(cell));
    for (std::uint32_t a = index_.begin(cell) + 1; a < index_.end(cell); ++a) {
      if (root(a) != r) return false;
    }
    whole_[cell] = 1;
    return true;
  }

  // Links every point of `other` to the component of the whole cell `cell`
  // if any point of it is near: the first near point settles it. (The
  // cell's root is looked up once and kept through its joins.)
  void linkToWhole(std::size_t cell, std::size_t other) {
    std::uint32_t cell_root = root(index_.begin(cell));
    for (std::uint32_t b = index_.begin(other); b < index_.end(other); ++b) {
      const std::uint32_t b_root = root(b);
      if (b_root == cell_root) continue;
      for (std::uint32_t a = index_.begin(cell); a < index_.end(cell); ++a) {
        if (near(a, b)) {
          parent_[std::max(b_root, cell_root)] = std::min(b_root, cell_root);
          cell_root = std::min(b_root, cell_root);
          break;
        }
      }
    }
  }

  const CellIndex& index_;
  const float tolerance2_;
  std::vector<std::uint32_t> parent_;
  std::vector<std::uint8_t> whole_;
};

// The components as groups of ids, in the order of `ids`: ascending ids (as
// callers pass them) make ascending groups without sorting each.
std::vector<std::vector<int>> groupsByComponent(const CellIndex& index, ComponentLinker& components,
                                                std::span<const int> ids) {
  std::vector<int> group_of(index.memberCount(), -1);
  std::vector<std::vector<int>> groups;
  for (std::size_t n = 0; n < ids.size(); ++n) {
    const std::uint32_t r = components.root(index.positionOf(n));
    if (group_of[r] < 0) {
      group_of[r] = static_cast<int>(groups.size());
      groups.emplace_back();
    }
    groups[static_cast<std::size_t>(group_of[r])].push_back(ids[n]);
  }
  return groups;
}

}  // namespace

std::vector<std::vector<int>> euclideanClusters(std::span<const Eigen::Vector3f> points, std::span<const int> ids,
                                                double tolerance_m, int min_points, int max_points) {
  std::vector<std::vector<int>> out;
  if (ids.empty()) return out;
  const CellIndex index(points, ids, static_cast<float>(tolerance_m));
  ComponentLinker components(index, tolerance_m);
  components.linkAll();
  const bool ascending = std::is_sorted(ids.begin(), ids.end());
  for (auto& g : groupsByComponent(index, components, ids)) {
    const int size = static_cast<int>(g.size());
    if (size < min_points || size > max_points) continue;
    if (!ascending) std::sort(g.begin(), g.end());
    out.push_back(std::move(g));
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    if (a.size() != b.size()) return a.size() > b.size();
    return a.front() < b.front();
  });
  return out;
}

namespace {

// The k nearest others of query points among all points of a CellIndex
// whose cells are half the typical k-th neighbour distance: the block of
// (2 kBaseRadius + 1)^3 cells around a query's cell reaches at least that
// distance in every direction (so it usually settles at once) while holding
// far fewer points than 3^3 cells of the full distance would.
class NeighbourSearch {
 public:
  static constexpr int kBaseRadius = 2;

  NeighbourSearch(const CellIndex& index, int k, double typical_kth_distance_m)
      : index_(index),
        cell_(index.cellSize()),
        k_(k),
        want_(static_cast<std::size_t>(k) + 1),
        nearest_(want_),
        guess2_(static_cast<float>(typical_kth_distance_m * typical_kth_distance_m)),
        span_cells_(std::max({index.maxCell().x - index.minCell().x, index.maxCell().y - index.minCell().y,
                              index.maxCell().z - index.minCell().z})) {}

  // The base block is shared by every query of a cell: its rows' ranges of
  // positions are found once per cell (at most (2 r + 1)^2 rows), and each
  // query reads the rows' coordinates in place.
  void startCell(std::size_t s) {
    cell_of_rows_ = index_.cell(s);
    row_count_ = 0;
    for (int dz = -kBaseRadius; dz <= kBaseRadius; ++dz) {
      for (int dy = -kBaseRadius; dy <= kBaseRadius; ++dy) {
        const auto row = index_.rowPositions(offset(cell_of_rows_, -kBaseRadius, dy, dz), 2 * kBaseRadius + 1);
        if (row.first < row.second) rows_[row_count_++] = row;
      }
    }
  }

  // The mean distance from the point at position a of the started cell to its k nearest others.
  float meanDistance(std::uint32_t a) {
    const Eigen::Vector3f p = index_.pointAt(a);
    nearest_.start(guess2_);
    for (std::size_t i = 0; i < row_count_; ++i) {
      const auto [row_begin, row_end] = rows_[i];
      nearest_.append(p, index_.xs() + row_begin, index_.ys() + row_begin, index_.zs() + row_begin,
                      row_end - row_begin);
    }
    nearest_.count();
    widenUntilSettled(p, cell_of_rows_);
    return static_cast<float>(nearest_.sumOfNearestDistances() / k_);
  }

 private:
  static constexpr double kInfinity = std::numeric_limits<double>::infinity();

  // Sometimes (sparse surroundings, a point near its block's side) the block
  // is too small: widen it shell by shell until the result is exact. Far
  // from everything (an outlier, a hint far too small), a block of more
  // cells than there are points costs more than taking every point: then all
  // are candidates, as if the block covered all.
  void widenUntilSettled(const Eigen::Vector3f& p, const Cell& c) {
    for (int r = kBaseRadius; !settled(p, c, r);) {
      const std::int64_t next_block_cells = std::int64_t{2 * r + 3} * (2 * r + 3) * (2 * r + 3);
      if (next_block_cells <= static_cast<std::int64_t>(index_.memberCount())) {
        // The candidates' (k+1)-th nearest bounds the true one: when that
        // bound lies inside the next block, the cells of the next shell
        // farther than it hold none of the k + 1 nearest, and the block with
        // the shell's other cells gives the exact result. (A tenth of the
        // queries widen once; most need only the shell's cells on the side of
        // the block p is near. The margin covers the rounding of a point's cell.)
        const double bound = nearest_.size() >= want_ ? std::sqrt(static_cast<double>(guess2_)) : kInfinity;
        if (bound <= clearance(p, c, r + 1)) {
          addShell(p, c, ++r, bound + 1e-3 * cell_ + 1e-6 * (1.0 + p.cwiseAbs().maxCoeff()));
          guess2_ = nearest_.rank();
          return;
        }
        addShell(p, c, ++r, kInfinity);
        continue;
      }
      nearest_.start(guess2_);
      nearest_.append(p, index_.xs(), index_.ys(), index_.zs(), index_.memberCount());
      nearest_.count();
      r = std::max(r, span_cells_) + 1;
    }
  }

  // How far p is from the outside of the (2r+1)^3 block of cells around its
  // cell c: no point outside the block is nearer than that.
  double clearance(const Eigen::Vector3f& p, const Cell& c, int r) const {
    const Eigen::Vector3d lo = Eigen::Vector3d(c.x - r, c.y - r, c.z - r) * cell_;
    const Eigen::Vector3d hi = Eigen::Vector3d(c.x + r + 1, c.y + r + 1, c.z + r + 1) * cell_;
    const Eigen::Vector3d q = p.cast<double>();
    return std::min((q - lo).minCoeff(), (hi - q).minCoeff());
  }

  // Whether the k + 1 nearest candidates (the query itself, at distance 0,
  // among them: PCL drops it as its first result) are the k + 1 nearest of
  // all points: the (k+1)-th is no farther than the block's clearance, or
  // the block covers every occupied cell.
  bool settled(const Eigen::Vector3f& p, const Cell& c, int r) {
    if (nearest_.size() < want_) return r > span_cells_;
    guess2_ = nearest_.rank();
    return r > span_cells_ || std::sqrt(static_cast<double>(guess2_)) <= clearance(p, c, r);
  }

  // The squared distance from v to cell i along an axis.
  double gap2(float v, std::int32_t i) const {
    const double low = i * cell_;
    const double g = std::max({0.0, low - v, v - (low + cell_)});
    return g * g;
  }

  void addRow(const Eigen::Vector3f& p, const Cell& first, int cells) {
    const auto [row_begin, row_end] = index_.rowPositions(first, cells);
    nearest_.append(p, index_.xs() + row_begin, index_.ys() + row_begin, index_.zs() + row_begin, row_end - row_begin);
  }

  // Adds the points of the cells at Chebyshev distance exactly r from c (the
  // shell that widens the block from radius r - 1 to r) that can lie within
  // `reach` of p (every cell of it for an infinite reach).
  void addShell(const Eigen::Vector3f& p, const Cell& c, int r, double reach) {
    const double reach2 = reach * reach;
    for (int dz = -r; dz <= r; ++dz) {
      const double gap_z2 = gap2(p.z(), c.z + dz);
      for (int dy = -r; dy <= r; ++dy) {
        const double left2 = reach2 - gap_z2 - gap2(p.y(), c.y + dy);
        if (left2 < 0.0) continue;
        if (dz == -r || dz == r || dy == -r || dy == r) {  // on a face: the row's cells within reach
          int first = -r, last = r;
          while (first <= last && gap2(p.x(), c.x + first) > left2) ++first;
          while (last >= first && gap2(p.x(), c.x + last) > left2) --last;
          if (first <= last) addRow(p, offset(c, first, dy, dz), last - first + 1);
        } else {  // inside: the row's two ends
          if (gap2(p.x(), c.x - r) <= left2) addRow(p, offset(c, -r, dy, dz), 1);
          if (gap2(p.x(), c.x + r) <= left2) addRow(p, offset(c, r, dy, dz), 1);
        }
      }
    }
    nearest_.count();
  }

  static constexpr int kBaseRows = (2 * kBaseRadius + 1) * (2 * kBaseRadius + 1);

  const CellIndex& index_;
  const double cell_;
  const int k_;
  const std::size_t want_;
  NearestSelector nearest_;
  float guess2_;  // the previous query's (k+1)-th squared distance: where the next one's is expected
  const int span_cells_;
  Cell cell_of_rows_{};
  std::array<std::pair<std::uint32_t, std::uint32_t>, kBaseRows> rows_{};
  std::size_t row_count_ = 0;
};

}  // namespace

std::vector<float> meanNeighbourDistances(std::span<const Eigen::Vector3f> points, std::span<const int> query_ids,
                                          int k, double typical_kth_distance_m) {
  std::vector<float> out(query_ids.size(), 0.0f);
  if (query_ids.empty() || static_cast<int>(points.size()) <= k) return out;
  std::vector<int> all(points.size());
  std::iota(all.begin(), all.end(), 0);
  const CellIndex index(points, all, static_cast<float>(typical_kth_distance_m / NeighbourSearch::kBaseRadius));
  // The query's position in `out` by point id (-1: not a query).
  std::vector<int> query_of(points.size(), -1);
  for (std::size_t q = 0; q < query_ids.size(); ++q)
    query_of[static_cast<std::size_t>(query_ids[q])] = static_cast<int>(q);
  NeighbourSearch search(index, k, typical_kth_distance_m);
  for (std::size_t s = 0; s < index.cellCount(); ++s) {
    bool has_query = false;
    for (std::uint32_t a = index.begin(s); a < index.end(s) && !has_query; ++a) has_query = query_of[index.idAt(a)] >= 0;
    if (!has_query) continue;
    search.startCell(s);
    for (std::uint32_t a = index.begin(s); a < index.end(s); ++a) {
      const int q = query_of[index.idAt(a)];
      if (q >= 0) out[static_cast<std::size_t>(q)] = search.meanDistance(a);
    }
  }
  return out;
}

}  // namespace semmap::grid
