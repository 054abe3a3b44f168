// Nearest-segment queries and crossing tests over a fixed set of plane line segments, bucketed in a
// uniform grid of square cells. Distances are exact point-to-segment distances; the grid only
// decides which segments need looking at.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <utility>
#include <vector>

namespace hjspar {

struct Vec2 {
  double x = 0, y = 0;
};

class SegmentIndex {
 public:
  // The nearest point of the nearest segment: segment id, its parameter u in [0, 1] from the
  // segment's start, and the squared distance. segment is -1 only for an empty index or NaN input.
  struct Hit {
    int segment = -1;
    double u = 0;
    double distance2 = std::numeric_limits<double>::infinity();
  };

  SegmentIndex() = default;
  // Segment i runs from start[i] to end[i]. cell_size is the bucket edge; it grows when the
  // segments' bounding box would need more than max_cells buckets.
  SegmentIndex(const std::vector<Vec2>& start, const std::vector<Vec2>& end, double cell_size,
               std::int64_t max_cells = 4'000'000);

  int size() const { return static_cast<int>(segments_.size()); }
  double cell_size() const { return cell_; }

  // Rings of buckets around the query's bucket, starting at the first ring that holds a segment
  // (a precomputed chessboard distance transform) and stopping once no closer segment can exist.
  Hit nearest(double x, double y) const;

  // Pairs (i < j) of segments that intersect or touch, except those `ignore(i, j)` excuses (e.g.
  // neighbours on one polyline). Sorted; at most max_pairs.
  std::vector<std::pair<int, int>> crossings(const std::function<bool(int, int)>& ignore,
                                             std::size_t max_pairs) const;

 private:
  // A segment as stored in each bucket it overlaps (copied, so a bucket scan reads contiguous memory).
  struct Entry {
    double ax, ay, dx, dy, inv_length2;
    int id;
  };

  void scan_cell(std::int64_t cx, std::int64_t cy, double x, double y, Hit* best) const;

  std::vector<Entry> segments_;          // by id
  std::vector<std::int64_t> cell_start_;  // CSR offsets into entries_, one per cell plus one
  std::vector<Entry> entries_;
  std::vector<std::int32_t> first_ring_;  // chessboard distance (in cells) to the nearest non-empty cell
  double x0_ = 0, y0_ = 0, cell_ = 1;
  std::int64_t nx_ = 0, ny_ = 0;
};

}  // namespace hjspar
