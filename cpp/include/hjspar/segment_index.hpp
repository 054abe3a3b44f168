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
  // segments' bounding box would need more than max_cells buckets. `loops`, when given, says that
  // the segments form closed polylines of these sizes, in id order (segment i + 1 follows i): a
  // query then first slides along its polyline to the locally nearest segment, which makes the
  // search radius tight.
  SegmentIndex(const std::vector<Vec2>& start, const std::vector<Vec2>& end, double cell_size,
               const std::vector<int>& loops = {}, std::int64_t max_cells = 4'000'000);

  int size() const { return static_cast<int>(segments_.size()); }
  double cell_size() const { return cell_; }

  // Exact nearest segment. Inside the grid: start from the segment precomputed as (nearly)
  // nearest to the query's cell centre, whose distance d bounds the answer, then scan, row by row,
  // the buckets that meet the disk of radius d (shrinking as closer segments turn up), skipping
  // the square round the query that a chessboard distance transform proves empty. Outside the
  // grid: rings of buckets outwards until no closer segment can exist.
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

  // Squared distance from (x, y) to the segment, and the nearest point's parameter.
  static double distance2(const Entry& e, double x, double y, double* u) {
    const double px = x - e.ax, py = y - e.ay;
    double t = (px * e.dx + py * e.dy) * e.inv_length2;
    t = t < 0 ? 0 : (t > 1 ? 1 : t);
    const double ex = px - t * e.dx, ey = py - t * e.dy;
    *u = t;
    return ex * ex + ey * ey;
  }
  // Slides from `best` along its closed polyline while the distance decreases.
  void descend(double x, double y, Hit* best) const;
  void scan_cell(std::int64_t cx, std::int64_t cy, double x, double y, Hit* best) const;
  void scan_span(std::int64_t i0, std::int64_t i1, std::int64_t cy, double x, double y, Hit* best) const;
  Hit nearest_inside(std::int64_t cx, std::int64_t cy, double x, double y) const;
  Hit nearest_outside(std::int64_t cx, std::int64_t cy, double x, double y) const;
  void build_buckets();
  void build_first_rings();
  void build_seeds();

  std::vector<Entry> segments_;           // by id
  std::vector<std::uint32_t> cell_start_;  // CSR offsets into entries_, one per cell plus one
  std::vector<Entry> entries_;
  std::vector<std::int32_t> first_ring_;  // chessboard distance (in cells) to the nearest non-empty cell
  std::vector<std::int32_t> seed_;        // per cell: a segment (nearly) nearest to the cell centre
  std::vector<std::int32_t> next_, prev_;  // neighbours along the polylines (empty without loops)
  double x0_ = 0, y0_ = 0, cell_ = 1;
  std::int64_t nx_ = 0, ny_ = 0;
};

}  // namespace hjspar
