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

// A uniform grid of square cells over a bounding box: origin, cell edge and size.
struct CellGrid {
  double x0 = 0, y0 = 0, cell = 1, inv_cell = 1;
  std::int64_t nx = 0, ny = 0;

  // Covers the segments' bounding box and one empty cell all round, with cells of at least
  // cell_size, grown until there are at most max_cells.
  static CellGrid covering(const std::vector<Vec2>& start, const std::vector<Vec2>& end, double cell_size,
                           std::int64_t max_cells);
  std::int64_t column(double x) const;  // clamped into [0, nx)
  std::int64_t row(double y) const;     // clamped into [0, ny)
  // Calls fn(i, j) for every cell the segment a -> b passes through (touching counts).
  void for_each_cell(const Vec2& a, const Vec2& b, const std::function<void(std::int64_t, std::int64_t)>& fn) const;
};

// Pairs (i < j) of segments that intersect or touch, except those `ignore(i, j)` excuses (e.g.
// neighbours on one polyline); sorted, at most max_pairs. Memory grows with the segments' total
// length in cells, not with their bounding box.
std::vector<std::pair<int, int>> segment_crossings(const std::vector<Vec2>& start, const std::vector<Vec2>& end,
                                                   double cell_size, const std::function<bool(int, int)>& ignore,
                                                   std::size_t max_pairs);

class SegmentIndex {
 public:
  // The nearest point of the nearest segment: segment id, its parameter u in [0, 1] from the
  // segment's start, and the squared distance. segment is -1 only for an empty index or NaN input.
  struct Hit {
    int segment = -1;
    double u = 0;
    double distance2 = std::numeric_limits<double>::infinity();
  };

  static constexpr std::int64_t kDefaultMaxCells = 2'000'000;

  SegmentIndex() = default;
  // Segment i runs from start[i] to end[i]. cell_size is the bucket edge; it grows when the
  // segments' bounding box would need more than max_cells buckets. `loops`, when given, says that
  // the segments form closed polylines of these sizes, in id order (segment i + 1 follows i): a
  // query then first slides along its polyline to the locally nearest segment, which makes the
  // search radius tight.
  SegmentIndex(const std::vector<Vec2>& start, const std::vector<Vec2>& end, double cell_size,
               const std::vector<int>& loops = {}, std::int64_t max_cells = kDefaultMaxCells);

  int size() const { return static_cast<int>(segments_.size()); }
  double cell_size() const { return grid_.cell; }

  // Exact nearest segment. Inside the grid: start from the segment nearest to the query's cell
  // centre and slide to the locally nearest one; its distance d bounds the answer from above,
  // and the cell centre's distance (exact within 8 cells of a segment, a chessboard bound
  // farther out), less the query's offset from the centre, bounds it from below. Only the
  // buckets in that annulus are scanned, row by row. Outside the grid: rings of buckets outwards
  // until no closer segment can exist.
  Hit nearest(double x, double y) const;

 private:
  // A segment as stored in each bucket it crosses (copied, so a bucket scan reads contiguous memory).
  struct Entry {
    double ax, ay, dx, dy, inv_length2;
    int id;
  };
  // Everything a query needs about its cell, in one 16-byte record (one cache line to start).
  struct Cell {
    std::uint32_t begin, end;  // its entries_
    std::int32_t seed;         // a segment (near the track: the segment) nearest to the cell centre
    float centre_distance;     // a lower bound on the centre's distance to any segment (near the
                               // segments: the exact distance, rounded down)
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
  // Scans the buckets that meet the disk of radius |best| round (x, y), except the run of columns
  // excluded(row) = {lo, hi} in each row (lo > hi: none), which must be known to hold nothing closer.
  template <class Excluded>
  void scan_disk(double x, double y, Hit* best, const Excluded& excluded) const;
  Hit nearest_inside(std::int64_t cx, std::int64_t cy, double x, double y) const;
  Hit nearest_outside(std::int64_t cx, std::int64_t cy, double x, double y) const;
  Vec2 cell_centre(std::int64_t cx, std::int64_t cy) const;

  void build_buckets();
  std::vector<std::int32_t> build_first_rings() const;
  void build_seeds();
  void build_centre_distances(const std::vector<std::int32_t>& first_ring);

  CellGrid grid_;
  std::vector<Entry> segments_;            // by id
  std::vector<Entry> entries_;             // bucket contents, cell after cell
  std::vector<Cell> cells_;                // row-major, grid_.nx by grid_.ny
  std::vector<std::int32_t> next_, prev_;  // neighbours along the polylines (empty without loops)
};

}  // namespace hjspar
