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
  if (!(cell_size > 0)) throw std::invalid_argument("SegmentIndex: cell_size must be positive");
  if (start.empty()) return;
  double xmin = start[0].x, xmax = xmin, ymin = start[0].y, ymax = ymin;
  segments_.reserve(start.size());
  for (std::size_t i = 0; i < start.size(); ++i) {
    const Vec2 &a = start[i], &b = end[i];
    xmin = std::min({xmin, a.x, b.x});
    xmax = std::max({xmax, a.x, b.x});
    ymin = std::min({ymin, a.y, b.y});
    ymax = std::max({ymax, a.y, b.y});
    const double dx = b.x - a.x, dy = b.y - a.y, len2 = dx * dx + dy * dy;
    segments_.push_back({a.x, a.y, dx, dy, len2 > 0 ? 1 / len2 : 0.0, static_cast<int>(i)});
  }
  // One empty ring of cells all round, so that every segment lies strictly inside the grid.
  const double span_x = xmax - xmin, span_y = ymax - ymin;
  cell_ = std::max(cell_size, std::sqrt(span_x * span_y / static_cast<double>(max_cells)));
  nx_ = static_cast<std::int64_t>(span_x / cell_) + 3;
  ny_ = static_cast<std::int64_t>(span_y / cell_) + 3;
  while (nx_ * ny_ > max_cells) {  // a long thin box: the area bound above is not enough
    cell_ *= 1.5;
    nx_ = static_cast<std::int64_t>(span_x / cell_) + 3;
    ny_ = static_cast<std::int64_t>(span_y / cell_) + 3;
  }
  x0_ = xmin - cell_;
  y0_ = ymin - cell_;

  build_buckets();
  build_first_rings();
  build_seeds();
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
  // Each segment goes into the cells its bounding box covers (two passes: count, then fill).
  const auto cell_range = [&](const Entry& e, std::int64_t* i0, std::int64_t* i1, std::int64_t* j0, std::int64_t* j1) {
    const auto to_cell = [&](double v, double origin, std::int64_t n) {
      return std::clamp(static_cast<std::int64_t>(std::floor((v - origin) / cell_)), std::int64_t{0}, n - 1);
    };
    *i0 = to_cell(std::min(e.ax, e.ax + e.dx), x0_, nx_);
    *i1 = to_cell(std::max(e.ax, e.ax + e.dx), x0_, nx_);
    *j0 = to_cell(std::min(e.ay, e.ay + e.dy), y0_, ny_);
    *j1 = to_cell(std::max(e.ay, e.ay + e.dy), y0_, ny_);
  };
  cell_start_.assign(static_cast<std::size_t>(nx_ * ny_ + 1), 0);
  for (const Entry& e : segments_) {
    std::int64_t i0, i1, j0, j1;
    cell_range(e, &i0, &i1, &j0, &j1);
    for (std::int64_t j = j0; j <= j1; ++j)
      for (std::int64_t i = i0; i <= i1; ++i) ++cell_start_[static_cast<std::size_t>(j * nx_ + i + 1)];
  }
  for (std::size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
  entries_.resize(cell_start_.back());
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (const Entry& e : segments_) {
    std::int64_t i0, i1, j0, j1;
    cell_range(e, &i0, &i1, &j0, &j1);
    for (std::int64_t j = j0; j <= j1; ++j)
      for (std::int64_t i = i0; i <= i1; ++i) entries_[fill[static_cast<std::size_t>(j * nx_ + i)]++] = e;
  }
}

void SegmentIndex::build_first_rings() {
  // Chessboard distance transform (two raster passes): how many rings out the first segment is.
  const std::int32_t far = std::numeric_limits<std::int32_t>::max() / 2;
  first_ring_.assign(static_cast<std::size_t>(nx_ * ny_), far);
  const auto at = [&](std::int64_t i, std::int64_t j) -> std::int32_t& { return first_ring_[j * nx_ + i]; };
  for (std::int64_t c = 0; c < nx_ * ny_; ++c)
    if (cell_start_[c + 1] > cell_start_[c]) first_ring_[c] = 0;
  for (std::int64_t j = 0; j < ny_; ++j)
    for (std::int64_t i = 0; i < nx_; ++i) {
      std::int32_t& d = at(i, j);
      if (i > 0) d = std::min(d, at(i - 1, j) + 1);
      if (j > 0)
        for (std::int64_t k = std::max<std::int64_t>(0, i - 1); k <= std::min(nx_ - 1, i + 1); ++k)
          d = std::min(d, at(k, j - 1) + 1);
    }
  for (std::int64_t j = ny_ - 1; j >= 0; --j)
    for (std::int64_t i = nx_ - 1; i >= 0; --i) {
      std::int32_t& d = at(i, j);
      if (i + 1 < nx_) d = std::min(d, at(i + 1, j) + 1);
      if (j + 1 < ny_)
        for (std::int64_t k = std::max<std::int64_t>(0, i - 1); k <= std::min(nx_ - 1, i + 1); ++k)
          d = std::min(d, at(k, j + 1) + 1);
    }
}

void SegmentIndex::build_seeds() {
  // Propagate nearest-segment candidates over the grid (two raster passes, each cell offered its
  // already visited neighbours' seeds). The result need not be exact: it only bounds the search.
  const std::int64_t n = nx_ * ny_;
  seed_.assign(static_cast<std::size_t>(n), -1);
  std::vector<double> best(static_cast<std::size_t>(n), std::numeric_limits<double>::infinity());
  const auto offer = [&](std::int64_t i, std::int64_t j, int id) {
    const std::int64_t c = j * nx_ + i;
    const double cx = x0_ + (static_cast<double>(i) + 0.5) * cell_, cy = y0_ + (static_cast<double>(j) + 0.5) * cell_;
    double u = 0;
    const double d2 = distance2(segments_[static_cast<std::size_t>(id)], cx, cy, &u);
    if (d2 < best[c]) {
      best[c] = d2;
      seed_[c] = id;
    }
  };
  for (std::int64_t j = 0; j < ny_; ++j)
    for (std::int64_t i = 0; i < nx_; ++i) {
      const std::int64_t c = j * nx_ + i;
      for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) offer(i, j, entries_[k].id);
    }
  const auto pass = [&](std::int64_t step) {
    const std::int64_t j_begin = step > 0 ? 0 : ny_ - 1, j_end = step > 0 ? ny_ : -1;
    const std::int64_t i_begin = step > 0 ? 0 : nx_ - 1, i_end = step > 0 ? nx_ : -1;
    for (std::int64_t j = j_begin; j != j_end; j += step)
      for (std::int64_t i = i_begin; i != i_end; i += step) {
        const std::int64_t neighbours[4][2] = {{i - step, j}, {i - 1, j - step}, {i, j - step}, {i + 1, j - step}};
        for (const auto& nb : neighbours) {
          if (nb[0] < 0 || nb[0] >= nx_ || nb[1] < 0 || nb[1] >= ny_) continue;
          const int id = seed_[nb[1] * nx_ + nb[0]];
          if (id >= 0) offer(i, j, id);
        }
      }
  };
  pass(1);
  pass(-1);
}

void SegmentIndex::scan_cell(std::int64_t cx, std::int64_t cy, double x, double y, Hit* best) const {
  // Skip the cell when even its closest point is no nearer than the best segment so far.
  const double left = x0_ + static_cast<double>(cx) * cell_, bottom = y0_ + static_cast<double>(cy) * cell_;
  const double gx = std::max({0.0, left - x, x - (left + cell_)});
  const double gy = std::max({0.0, bottom - y, y - (bottom + cell_)});
  if (gx * gx + gy * gy >= best->distance2) return;
  const std::int64_t c = cy * nx_ + cx;
  for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
    const Entry& e = entries_[k];
    double u = 0;
    const double d2 = distance2(e, x, y, &u);
    if (d2 < best->distance2) *best = {e.id, u, d2};
  }
}

void SegmentIndex::scan_span(std::int64_t i0, std::int64_t i1, std::int64_t cy, double x, double y, Hit* best) const {
  for (std::int64_t i = i0; i <= i1; ++i) scan_cell(i, cy, x, y, best);
}

SegmentIndex::Hit SegmentIndex::nearest(double x, double y) const {
  if (segments_.empty() || std::isnan(x) || std::isnan(y)) return Hit{};
  // Bucket coordinates of the query, possibly outside the grid (clamped far enough to stay exact
  // in 64-bit arithmetic: beyond that distance the lower bounds below are still valid).
  const auto to_cell = [&](double v, double origin) {
    return static_cast<std::int64_t>(std::floor(std::clamp((v - origin) / cell_, -1e12, 1e12)));
  };
  const std::int64_t cx = to_cell(x, x0_), cy = to_cell(y, y0_);
  const bool inside = cx >= 0 && cx < nx_ && cy >= 0 && cy < ny_;
  return inside ? nearest_inside(cx, cy, x, y) : nearest_outside(cx, cy, x, y);
}

SegmentIndex::Hit SegmentIndex::nearest_inside(std::int64_t cx, std::int64_t cy, double x, double y) const {
  const std::int64_t c = cy * nx_ + cx;
  const Entry& seed = segments_[static_cast<std::size_t>(seed_[c])];
  Hit best{seed.id, 0, 0};
  best.distance2 = distance2(seed, x, y, &best.u);
  descend(x, y, &best);
  const std::int64_t empty = first_ring_[c];  // cells fewer rings out than this hold nothing
  const double radius = std::sqrt(best.distance2);
  const auto clamp_cell = [](double v, std::int64_t n) {
    return std::clamp(static_cast<std::int64_t>(std::floor(v)), std::int64_t{0}, n - 1);
  };
  const std::int64_t j0 = clamp_cell((y - radius - y0_) / cell_, ny_), j1 = clamp_cell((y + radius - y0_) / cell_, ny_);
  for (std::int64_t j = j0; j <= j1; ++j) {
    const double bottom = y0_ + static_cast<double>(j) * cell_;
    const double gy = std::max({0.0, bottom - y, y - (bottom + cell_)});
    const double room = best.distance2 - gy * gy;
    if (room <= 0) continue;
    const double half = std::sqrt(room);
    const std::int64_t i0 = clamp_cell((x - half - x0_) / cell_, nx_), i1 = clamp_cell((x + half - x0_) / cell_, nx_);
    if (std::abs(j - cy) < empty) {  // this row crosses the empty square: scan either side of it
      scan_span(i0, std::min(i1, cx - empty), j, x, y, &best);
      scan_span(std::max(i0, cx + empty), i1, j, x, y, &best);
    } else {
      scan_span(i0, i1, j, x, y, &best);
    }
  }
  return best;
}

SegmentIndex::Hit SegmentIndex::nearest_outside(std::int64_t cx, std::int64_t cy, double x, double y) const {
  Hit best;
  const std::int64_t outside_x = std::max({std::int64_t{0}, -cx, cx - (nx_ - 1)});
  const std::int64_t outside_y = std::max({std::int64_t{0}, -cy, cy - (ny_ - 1)});
  const std::int64_t first = std::max(outside_x, outside_y);
  const std::int64_t last = std::max({cx, nx_ - 1 - cx, cy, ny_ - 1 - cy});
  for (std::int64_t r = first; r <= last; ++r) {
    // Every cell r rings out is at least (r - 1) cells from the query point.
    if (r >= 1) {
      const double bound = static_cast<double>(r - 1) * cell_;
      if (bound * bound >= best.distance2) break;
    }
    const std::int64_t i0 = std::max<std::int64_t>(cx - r, 0), i1 = std::min(cx + r, nx_ - 1);
    const std::int64_t j0 = std::max<std::int64_t>(cy - r, 0), j1 = std::min(cy + r, ny_ - 1);
    if (i0 > i1 || j0 > j1) continue;
    // Top and bottom rows of the ring, then its left and right columns without the corners.
    for (const std::int64_t j : {cy - r, cy + r})
      if (j >= 0 && j < ny_) scan_span(i0, i1, j, x, y, &best);
    for (const std::int64_t i : {cx - r, cx + r})
      if (i >= 0 && i < nx_)
        for (std::int64_t j = std::max(j0, cy - r + 1); j <= std::min(j1, cy + r - 1); ++j) scan_cell(i, j, x, y, &best);
  }
  return best;
}

std::vector<std::pair<int, int>> SegmentIndex::crossings(const std::function<bool(int, int)>& ignore,
                                                         std::size_t max_pairs) const {
  std::set<std::pair<int, int>> found;
  for (std::int64_t c = 0; c + 1 < static_cast<std::int64_t>(cell_start_.size()) && found.size() < max_pairs; ++c) {
    for (std::int64_t a = cell_start_[c]; a < cell_start_[c + 1]; ++a) {
      const Entry& ea = entries_[static_cast<std::size_t>(a)];
      for (std::int64_t b = a + 1; b < cell_start_[c + 1]; ++b) {
        const Entry& eb = entries_[static_cast<std::size_t>(b)];
        const int i = std::min(ea.id, eb.id), j = std::max(ea.id, eb.id);
        if (i == j || ignore(i, j)) continue;
        const Vec2 p0{ea.ax, ea.ay}, p1{ea.ax + ea.dx, ea.ay + ea.dy};
        const Vec2 q0{eb.ax, eb.ay}, q1{eb.ax + eb.dx, eb.ay + eb.dy};
        if (segments_intersect(p0, p1, q0, q1)) found.emplace(i, j);
      }
    }
  }
  std::vector<std::pair<int, int>> pairs(found.begin(), found.end());
  if (pairs.size() > max_pairs) pairs.resize(max_pairs);
  return pairs;
}

}  // namespace hjspar
