#include "hjspar/segment_index.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>

namespace hjspar {
namespace {

double cross(double ax, double ay, double bx, double by) { return ax * by - ay * bx; }

// Orientation of c relative to the directed line a -> b: > 0 left, < 0 right, 0 collinear.
double orientation(const Vec2& a, const Vec2& b, const Vec2& c) { return cross(b.x - a.x, b.y - a.y, c.x - a.x, c.y - a.y); }

bool overlap_1d(double a0, double a1, double b0, double b1) {
  return std::max(std::min(a0, a1), std::min(b0, b1)) <= std::min(std::max(a0, a1), std::max(b0, b1));
}

bool segments_intersect(const Vec2& p0, const Vec2& p1, const Vec2& q0, const Vec2& q1) {
  const double o1 = orientation(p0, p1, q0), o2 = orientation(p0, p1, q1);
  const double o3 = orientation(q0, q1, p0), o4 = orientation(q0, q1, p1);
  if (o1 == 0 && o2 == 0)  // collinear: they meet when their extents overlap on both axes
    return overlap_1d(p0.x, p1.x, q0.x, q1.x) && overlap_1d(p0.y, p1.y, q0.y, q1.y);
  return o1 * o2 <= 0 && o3 * o4 <= 0;
}

}  // namespace

CellGrid CellGrid::covering(const std::vector<Vec2>& start, const std::vector<Vec2>& end, double cell_size,
                            std::int64_t max_cells) {
  if (!(cell_size > 0)) throw std::invalid_argument("CellGrid: cell_size must be positive");
  CellGrid g;
  if (start.empty()) return g;
  double xmin = start[0].x, xmax = xmin, ymin = start[0].y, ymax = ymin;
  for (std::size_t i = 0; i < start.size(); ++i) {
    xmin = std::min({xmin, start[i].x, end[i].x});
    xmax = std::max({xmax, start[i].x, end[i].x});
    ymin = std::min({ymin, start[i].y, end[i].y});
    ymax = std::max({ymax, start[i].y, end[i].y});
  }
  const double span_x = xmax - xmin, span_y = ymax - ymin;
  g.cell = std::max(cell_size, std::sqrt(span_x * span_y / static_cast<double>(max_cells)));
  const auto fit = [&] {
    g.nx = static_cast<std::int64_t>(span_x / g.cell) + 3;
    g.ny = static_cast<std::int64_t>(span_y / g.cell) + 3;
  };
  fit();
  while (g.nx * g.ny > max_cells) {  // a long thin box: the area bound above is not enough
    g.cell *= 1.5;
    fit();
  }
  g.inv_cell = 1 / g.cell;
  g.x0 = xmin - g.cell;
  g.y0 = ymin - g.cell;
  return g;
}

std::int64_t CellGrid::column(double x) const {
  return std::clamp(static_cast<std::int64_t>(std::floor((x - x0) / cell)), std::int64_t{0}, nx - 1);
}

std::int64_t CellGrid::row(double y) const {
  return std::clamp(static_cast<std::int64_t>(std::floor((y - y0) / cell)), std::int64_t{0}, ny - 1);
}

void CellGrid::for_each_cell(const Vec2& a, const Vec2& b,
                             const std::function<void(std::int64_t, std::int64_t)>& fn) const {
  // Column by column: the segment's y-extent within each column, padded a little so that a
  // segment running along a cell edge lands in the cells on both sides.
  const double x_lo = std::min(a.x, b.x), x_hi = std::max(a.x, b.x);
  const double y_lo = std::min(a.y, b.y), y_hi = std::max(a.y, b.y);
  const double dx = b.x - a.x, dy = b.y - a.y, pad = 1e-9 * cell;
  const std::int64_t i0 = column(x_lo), i1 = column(x_hi);
  for (std::int64_t i = i0; i <= i1; ++i) {
    const double lo = i == i0 ? x_lo : x0 + static_cast<double>(i) * cell;
    const double hi = i == i1 ? x_hi : x0 + static_cast<double>(i + 1) * cell;
    double ya = a.y, yb = b.y;
    if (dx != 0) {
      ya = a.y + (lo - a.x) * (dy / dx);
      yb = a.y + (hi - a.x) * (dy / dx);
    }
    const std::int64_t j0 = row(std::max(std::min(ya, yb), y_lo) - pad);
    const std::int64_t j1 = row(std::min(std::max(ya, yb), y_hi) + pad);
    for (std::int64_t j = j0; j <= j1; ++j) fn(i, j);
  }
}

std::vector<std::pair<int, int>> segment_crossings(const std::vector<Vec2>& start, const std::vector<Vec2>& end,
                                                   double cell_size, const std::function<bool(int, int)>& ignore,
                                                   std::size_t max_pairs) {
  if (start.size() != end.size()) throw std::invalid_argument("segment_crossings: as many segment ends as starts");
  const CellGrid grid = CellGrid::covering(start, end, cell_size, SegmentIndex::kDefaultMaxCells);
  // (cell, segment) pairs sorted by cell: the segments sharing a cell, without a dense grid.
  std::vector<std::pair<std::int64_t, int>> keyed;
  for (std::size_t s = 0; s < start.size(); ++s)
    grid.for_each_cell(start[s], end[s], [&](std::int64_t i, std::int64_t j) {
      keyed.emplace_back(j * grid.nx + i, static_cast<int>(s));
    });
  std::sort(keyed.begin(), keyed.end());
  std::set<std::pair<int, int>> found;
  for (std::size_t first = 0; first < keyed.size() && found.size() < max_pairs;) {
    std::size_t last = first;
    while (last < keyed.size() && keyed[last].first == keyed[first].first) ++last;
    for (std::size_t a = first; a < last; ++a)
      for (std::size_t b = a + 1; b < last; ++b) {
        const int i = std::min(keyed[a].second, keyed[b].second), j = std::max(keyed[a].second, keyed[b].second);
        if (i == j || ignore(i, j)) continue;
        if (segments_intersect(start[static_cast<std::size_t>(i)], end[static_cast<std::size_t>(i)],
                               start[static_cast<std::size_t>(j)], end[static_cast<std::size_t>(j)]))
          found.emplace(i, j);
      }
    first = last;
  }
  std::vector<std::pair<int, int>> pairs(found.begin(), found.end());
  if (pairs.size() > max_pairs) pairs.resize(max_pairs);
  return pairs;
}

SegmentIndex::SegmentIndex(const std::vector<Vec2>& start, const std::vector<Vec2>& end, double cell_size,
                           const std::vector<int>& loops, std::int64_t max_cells) {
  if (start.size() != end.size()) throw std::invalid_argument("SegmentIndex: as many segment ends as starts");
  if (!loops.empty()) {
    int first = 0;
    for (const int size : loops) {
      if (size < 2) throw std::invalid_argument("SegmentIndex: a closed polyline has at least 2 segments");
      for (int k = 0; k < size; ++k) {
        next_.push_back(first + (k + 1) % size);
        prev_.push_back(first + (k + size - 1) % size);
      }
      first += size;
    }
    if (next_.size() != start.size()) throw std::invalid_argument("SegmentIndex: loop sizes must add up to the segments");
  }
  grid_ = CellGrid::covering(start, end, cell_size, max_cells);
  if (start.empty()) return;
  segments_.reserve(start.size());
  for (std::size_t i = 0; i < start.size(); ++i) {
    const double dx = end[i].x - start[i].x, dy = end[i].y - start[i].y, len2 = dx * dx + dy * dy;
    segments_.push_back({start[i].x, start[i].y, dx, dy, len2 > 0 ? 1 / len2 : 0.0, static_cast<int>(i)});
  }
  // Bucket contents, then the chessboard distance transform and propagated seeds, which are only
  // needed to find each cell centre's exact nearest segment.
  build_buckets();
  build_seeds();
  build_centre_distances(build_first_rings());
}

void SegmentIndex::descend(double x, double y, Hit* best) const {
  if (next_.empty()) return;
  for (const auto* step : {&next_, &prev_}) {
    for (int moves = 0; moves < size(); ++moves) {
      const int id = (*step)[static_cast<std::size_t>(best->segment)];
      double u = 0;
      const double d2 = distance2(segments_[static_cast<std::size_t>(id)], x, y, &u);
      if (!(d2 < best->distance2)) break;
      *best = {id, u, d2};
    }
  }
}

void SegmentIndex::build_buckets() {
  // Each segment goes into the cells it passes through (two passes: count, then fill).
  const auto cells_of = [&](const Entry& e, const std::function<void(std::int64_t, std::int64_t)>& fn) {
    grid_.for_each_cell({e.ax, e.ay}, {e.ax + e.dx, e.ay + e.dy}, fn);
  };
  const std::int64_t nx = grid_.nx;
  std::vector<std::uint32_t> start_of(static_cast<std::size_t>(grid_.nx * grid_.ny + 1), 0);
  for (const Entry& e : segments_)
    cells_of(e, [&](std::int64_t i, std::int64_t j) { ++start_of[static_cast<std::size_t>(j * nx + i + 1)]; });
  for (std::size_t c = 1; c < start_of.size(); ++c) start_of[c] += start_of[c - 1];
  entries_.resize(start_of.back());
  std::vector<std::uint32_t> fill(start_of.begin(), start_of.end() - 1);
  for (const Entry& e : segments_)
    cells_of(e, [&](std::int64_t i, std::int64_t j) { entries_[fill[static_cast<std::size_t>(j * nx + i)]++] = e; });
  cells_.resize(static_cast<std::size_t>(grid_.nx * grid_.ny));
  for (std::size_t c = 0; c < cells_.size(); ++c) cells_[c] = {start_of[c], start_of[c + 1], -1, 0.0f};
}

std::vector<std::int32_t> SegmentIndex::build_first_rings() const {
  // Chessboard distance transform (two raster passes): how many rings out the first segment is.
  const std::int32_t far = std::numeric_limits<std::int32_t>::max() / 2;
  std::vector<std::int32_t> ring(cells_.size(), far);
  const auto at = [&](std::int64_t i, std::int64_t j) -> std::int32_t& { return ring[static_cast<std::size_t>(j * grid_.nx + i)]; };
  for (std::size_t c = 0; c < cells_.size(); ++c)
    if (cells_[c].end > cells_[c].begin) ring[c] = 0;
  for (std::int64_t j = 0; j < grid_.ny; ++j)
    for (std::int64_t i = 0; i < grid_.nx; ++i) {
      std::int32_t& d = at(i, j);
      if (i > 0) d = std::min(d, at(i - 1, j) + 1);
      if (j > 0)
        for (std::int64_t k = std::max<std::int64_t>(0, i - 1); k <= std::min(grid_.nx - 1, i + 1); ++k)
          d = std::min(d, at(k, j - 1) + 1);
    }
  for (std::int64_t j = grid_.ny - 1; j >= 0; --j)
    for (std::int64_t i = grid_.nx - 1; i >= 0; --i) {
      std::int32_t& d = at(i, j);
      if (i + 1 < grid_.nx) d = std::min(d, at(i + 1, j) + 1);
      if (j + 1 < grid_.ny)
        for (std::int64_t k = std::max<std::int64_t>(0, i - 1); k <= std::min(grid_.nx - 1, i + 1); ++k)
          d = std::min(d, at(k, j + 1) + 1);
    }
  return ring;
}

Vec2 SegmentIndex::cell_centre(std::int64_t cx, std::int64_t cy) const {
  return {grid_.x0 + (static_cast<double>(cx) + 0.5) * grid_.cell, grid_.y0 + (static_cast<double>(cy) + 0.5) * grid_.cell};
}

void SegmentIndex::build_seeds() {
  // Propagate nearest-segment candidates over the grid (two raster passes, each cell offered its
  // already visited neighbours' seeds): nearly exact, and a good start for the exact search.
  std::vector<double> best(cells_.size(), std::numeric_limits<double>::infinity());
  const auto offer = [&](std::int64_t i, std::int64_t j, int id) {
    const std::size_t c = static_cast<std::size_t>(j * grid_.nx + i);
    const Vec2 centre = cell_centre(i, j);
    double u = 0;
    const double d2 = distance2(segments_[static_cast<std::size_t>(id)], centre.x, centre.y, &u);
    if (d2 < best[c]) {
      best[c] = d2;
      cells_[c].seed = id;
    }
  };
  for (std::int64_t j = 0; j < grid_.ny; ++j)
    for (std::int64_t i = 0; i < grid_.nx; ++i) {
      const Cell& cell = cells_[static_cast<std::size_t>(j * grid_.nx + i)];
      for (std::uint32_t k = cell.begin; k < cell.end; ++k) offer(i, j, entries_[k].id);
    }
  const auto pass = [&](std::int64_t step) {
    const std::int64_t j_begin = step > 0 ? 0 : grid_.ny - 1, j_end = step > 0 ? grid_.ny : -1;
    const std::int64_t i_begin = step > 0 ? 0 : grid_.nx - 1, i_end = step > 0 ? grid_.nx : -1;
    for (std::int64_t j = j_begin; j != j_end; j += step)
      for (std::int64_t i = i_begin; i != i_end; i += step) {
        const std::int64_t neighbours[4][2] = {{i - step, j}, {i - 1, j - step}, {i, j - step}, {i + 1, j - step}};
        for (const auto& nb : neighbours) {
          if (nb[0] < 0 || nb[0] >= grid_.nx || nb[1] < 0 || nb[1] >= grid_.ny) continue;
          const int id = cells_[static_cast<std::size_t>(nb[1] * grid_.nx + nb[0])].seed;
          if (id >= 0) offer(i, j, id);
        }
      }
  };
  pass(1);
  pass(-1);
}

void SegmentIndex::build_centre_distances(const std::vector<std::int32_t>& first_ring) {
  // Within kExactReach cells of a segment, the exact nearest segment of each cell centre: the disk
  // scan, excluding the square of cells the chessboard transform proves empty. Farther out (deep
  // in an infield, where an exact search would cost the most and queries are rare), the
  // chessboard bound itself: every segment is at least (rings - 1/2) cells from the centre.
  constexpr std::int32_t kExactReach = 8;
  const auto count = static_cast<std::ptrdiff_t>(cells_.size());
#pragma omp parallel for schedule(dynamic, 256) if (count > 16384)
  for (std::ptrdiff_t c = 0; c < count; ++c) {
    Cell& cell = cells_[static_cast<std::size_t>(c)];
    const std::int64_t empty = first_ring[static_cast<std::size_t>(c)];
    double distance = (static_cast<double>(empty) - 0.5) * grid_.cell;
    if (empty <= kExactReach) {
      const std::int64_t cx = c % grid_.nx, cy = c / grid_.nx;
      const Vec2 centre = cell_centre(cx, cy);
      Hit best{cell.seed, 0, 0};
      best.distance2 = distance2(segments_[static_cast<std::size_t>(cell.seed)], centre.x, centre.y, &best.u);
      descend(centre.x, centre.y, &best);
      scan_disk(centre.x, centre.y, &best, [&](std::int64_t j) {
        return std::abs(j - cy) < empty ? std::pair{cx - empty + 1, cx + empty - 1}
                                        : std::pair{std::int64_t{1}, std::int64_t{0}};
      });
      cell.seed = best.segment;
      distance = std::sqrt(best.distance2);
    }
    float rounded = static_cast<float>(std::max(distance, 0.0));
    if (static_cast<double>(rounded) > distance) rounded = std::nextafter(rounded, 0.0f);
    cell.centre_distance = rounded;
  }
}

void SegmentIndex::scan_cell(std::int64_t cx, std::int64_t cy, double x, double y, Hit* best) const {
  // Skip the cell when even its closest point is no nearer than the best segment so far.
  const double left = grid_.x0 + static_cast<double>(cx) * grid_.cell, bottom = grid_.y0 + static_cast<double>(cy) * grid_.cell;
  const double gx = std::max({0.0, left - x, x - (left + grid_.cell)});
  const double gy = std::max({0.0, bottom - y, y - (bottom + grid_.cell)});
  if (gx * gx + gy * gy >= best->distance2) return;
  const Cell& cell = cells_[static_cast<std::size_t>(cy * grid_.nx + cx)];
  for (std::uint32_t k = cell.begin; k < cell.end; ++k) {
    const Entry& e = entries_[k];
    double u = 0;
    const double d2 = distance2(e, x, y, &u);
    if (d2 < best->distance2) *best = {e.id, u, d2};
  }
}

void SegmentIndex::scan_span(std::int64_t i0, std::int64_t i1, std::int64_t cy, double x, double y, Hit* best) const {
  for (std::int64_t i = i0; i <= i1; ++i) scan_cell(i, cy, x, y, best);
}

template <class Excluded>
void SegmentIndex::scan_disk(double x, double y, Hit* best, const Excluded& excluded) const {
  const auto clamp_cell = [](double v, std::int64_t n) {
    return std::clamp(static_cast<std::int64_t>(std::floor(v)), std::int64_t{0}, n - 1);
  };
  const double radius = std::sqrt(best->distance2);
  const std::int64_t j0 = clamp_cell((y - radius - grid_.y0) * grid_.inv_cell, grid_.ny);
  const std::int64_t j1 = clamp_cell((y + radius - grid_.y0) * grid_.inv_cell, grid_.ny);
  for (std::int64_t j = j0; j <= j1; ++j) {
    const double bottom = grid_.y0 + static_cast<double>(j) * grid_.cell;
    const double gy = std::max({0.0, bottom - y, y - (bottom + grid_.cell)});
    const double room = best->distance2 - gy * gy;  // the disk shrinks as closer segments turn up
    if (room <= 0) continue;
    const double half = std::sqrt(room);
    const std::int64_t i0 = clamp_cell((x - half - grid_.x0) * grid_.inv_cell, grid_.nx);
    const std::int64_t i1 = clamp_cell((x + half - grid_.x0) * grid_.inv_cell, grid_.nx);
    const auto [lo, hi] = excluded(j);
    if (lo > hi) {
      scan_span(i0, i1, j, x, y, best);
    } else {
      scan_span(i0, std::min(i1, lo - 1), j, x, y, best);
      scan_span(std::max(i0, hi + 1), i1, j, x, y, best);
    }
  }
}

SegmentIndex::Hit SegmentIndex::nearest(double x, double y) const {
  if (segments_.empty() || std::isnan(x) || std::isnan(y)) return Hit{};
  // Bucket coordinates of the query, possibly outside the grid (clamped far enough to stay exact
  // in 64-bit arithmetic: beyond that distance the lower bounds below are still valid).
  const auto to_cell = [&](double v, double origin) {
    return static_cast<std::int64_t>(std::floor(std::clamp((v - origin) * grid_.inv_cell, -1e12, 1e12)));
  };
  const std::int64_t cx = to_cell(x, grid_.x0), cy = to_cell(y, grid_.y0);
  const bool inside = cx >= 0 && cx < grid_.nx && cy >= 0 && cy < grid_.ny;
  return inside ? nearest_inside(cx, cy, x, y) : nearest_outside(cx, cy, x, y);
}

SegmentIndex::Hit SegmentIndex::nearest_inside(std::int64_t cx, std::int64_t cy, double x, double y) const {
  const Cell& cell = cells_[static_cast<std::size_t>(cy * grid_.nx + cx)];
  Hit best{cell.seed, 0, 0};
  best.distance2 = distance2(segments_[static_cast<std::size_t>(cell.seed)], x, y, &best.u);
  descend(x, y, &best);
  // No segment is nearer than the centre's nearest less the way from the centre (a nanometre
  // less, against rounding): cells wholly inside that disk hold nothing worth scanning.
  const Vec2 centre = cell_centre(cx, cy);
  const double ox = x - centre.x, oy = y - centre.y;
  const double lower = static_cast<double>(cell.centre_distance) - std::sqrt(ox * ox + oy * oy) - 1e-9;
  scan_disk(x, y, &best, [&](std::int64_t j) {
    const double bottom = grid_.y0 + static_cast<double>(j) * grid_.cell;
    const double reach = std::max(std::abs(y - bottom), std::abs(y - (bottom + grid_.cell)));  // the row's far edge
    if (lower <= reach) return std::pair{std::int64_t{1}, std::int64_t{0}};
    const double half = std::sqrt(lower * lower - reach * reach);
    return std::pair{static_cast<std::int64_t>(std::ceil((x - half - grid_.x0) * grid_.inv_cell)),
                     static_cast<std::int64_t>(std::floor((x + half - grid_.x0) * grid_.inv_cell)) - 1};
  });
  return best;
}

SegmentIndex::Hit SegmentIndex::nearest_outside(std::int64_t cx, std::int64_t cy, double x, double y) const {
  Hit best;
  const std::int64_t outside_x = std::max({std::int64_t{0}, -cx, cx - (grid_.nx - 1)});
  const std::int64_t outside_y = std::max({std::int64_t{0}, -cy, cy - (grid_.ny - 1)});
  const std::int64_t first = std::max(outside_x, outside_y);
  const std::int64_t last = std::max({cx, grid_.nx - 1 - cx, cy, grid_.ny - 1 - cy});
  for (std::int64_t r = first; r <= last; ++r) {
    // Every cell r rings out is at least (r - 1) cells from the query point.
    if (r >= 1) {
      const double bound = static_cast<double>(r - 1) * grid_.cell;
      if (bound * bound >= best.distance2) break;
    }
    const std::int64_t i0 = std::max<std::int64_t>(cx - r, 0), i1 = std::min(cx + r, grid_.nx - 1);
    const std::int64_t j0 = std::max<std::int64_t>(cy - r, 0), j1 = std::min(cy + r, grid_.ny - 1);
    if (i0 > i1 || j0 > j1) continue;
    // Top and bottom rows of the ring, then its left and right columns without the corners.
    for (const std::int64_t j : {cy - r, cy + r})
      if (j >= 0 && j < grid_.ny) scan_span(i0, i1, j, x, y, &best);
    for (const std::int64_t i : {cx - r, cx + r})
      if (i >= 0 && i < grid_.nx)
        for (std::int64_t j = std::max(j0, cy - r + 1); j <= std::min(j1, cy + r - 1); ++j) scan_cell(i, j, x, y, &best);
  }
  return best;
}

}  // namespace hjspar
