#include "hjspar/track.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <limits>

#include "hjspar/closed_curve.hpp"
#include "hjspar/segment_index.hpp"
#include "hjspar/spline.hpp"
#include "hjspar/track_csv.hpp"

namespace hjspar {
namespace {

constexpr int kMinPoints = 4;
// Consecutive points closer than this fraction of the median spacing are duplicates.
constexpr double kDuplicateFraction = 1e-3;
// The implicit closing gap (last point to first) may be at most this many median spacings.
constexpr double kMaxClosingGap = 4.0;
// Coordinates and widths are metres in a local frame; beyond this they are garbage, not a circuit.
constexpr double kMaxMagnitude = 1e7;
// The dense polylines: chords at most kMaxStep long, halved (at most kMaxHalvings times) until the
// curve's quarter points lie within kRefineTolerance of the chord. The deviation reported is then
// measured at the eighth points of every final chord too; the margin of 2 keeps it under 1 mm
// (the quarter points alone can miss the largest deviation by a few per cent).
constexpr double kMaxStep = 1.0;
constexpr double kRefineTolerance = 0.5e-3;
constexpr int kMaxHalvings = 20;
// Bucket edge of the spatial indexes, in median chords.
constexpr double kCellChords = 8.0;

std::string format(double value, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  return buf;
}

double median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

double point_segment_distance(const Vec2& p, const Vec2& a, const Vec2& b) {
  const double dx = b.x - a.x, dy = b.y - a.y, len2 = dx * dx + dy * dy;
  const double u = len2 > 0 ? std::clamp(((p.x - a.x) * dx + (p.y - a.y) * dy) / len2, 0.0, 1.0) : 0.0;
  return std::hypot(p.x - a.x - u * dx, p.y - a.y - u * dy);
}

// A closed curve sampled as a polyline: adaptive halving of the chords between `breaks`.
class PolylineSampler {
 public:
  template <class Curve>
  std::vector<PolylineVertex> sample(const Curve& curve, const std::vector<double>& breaks, double length) {
    std::vector<PolylineVertex> out;
    out.reserve(breaks.size() * 5 / 4);
    for (std::size_t k = 0; k < breaks.size(); ++k) {
      const double s0 = breaks[k], s1 = k + 1 < breaks.size() ? breaks[k + 1] : length;
      refine(curve, s0, curve(s0), s1, curve(s1), 0, &out);
    }
    return out;
  }
  double deviation() const { return deviation_; }

 private:
  template <class Curve>
  void refine(const Curve& curve, double s0, const Vec2& p0, double s1, const Vec2& p1, int depth,
              std::vector<PolylineVertex>* out) {
    const auto off_chord = [&](double u) { return point_segment_distance(curve(s0 + u * (s1 - s0)), p0, p1); };
    const double sm = 0.5 * (s0 + s1);
    const Vec2 pm = curve(sm);
    const double worst = std::max({off_chord(0.25), point_segment_distance(pm, p0, p1), off_chord(0.75)});
    if (worst > kRefineTolerance && depth < kMaxHalvings) {
      refine(curve, s0, p0, sm, pm, depth + 1, out);
      refine(curve, sm, pm, s1, p1, depth + 1, out);
      return;
    }
    deviation_ = std::max({deviation_, worst, off_chord(0.125), off_chord(0.375), off_chord(0.625), off_chord(0.875)});
    out->push_back({s0, p0.x, p0.y});
  }

  double deviation_ = 0;
};

// Unit left normal of the chord a -> b (zero for a degenerate chord).
Vec2 left_normal(const PolylineVertex& a, const PolylineVertex& b) {
  const double dx = b.x - a.x, dy = b.y - a.y, len = std::hypot(dx, dy);
  return len > 0 ? Vec2{-dy / len, dx / len} : Vec2{};
}

std::vector<Vec2> vertex_normals(const std::vector<PolylineVertex>& poly) {
  const std::size_t m = poly.size();
  std::vector<Vec2> normals(m);
  for (std::size_t k = 0; k < m; ++k) {
    const Vec2 before = left_normal(poly[(k + m - 1) % m], poly[k]), after = left_normal(poly[k], poly[(k + 1) % m]);
    normals[k] = {before.x + after.x, before.y + after.y};
  }
  return normals;
}

}  // namespace

struct Track::Impl {
  std::string source;
  std::vector<TrackPoint> points;
  std::vector<int> lines;
  ClosedCurve curve;
  PeriodicKnots width_knots;  // the points' arc lengths
  std::vector<CubicPiece> width_left, width_right;
  std::vector<PolylineVertex> centre, left, right;
  std::vector<double> centre_t;      // spline parameter of each centreline vertex
  std::vector<Vec2> left_normals, right_normals;  // vertex pseudo-normals (sum of the chords' left normals)
  SegmentIndex centre_index;
  SegmentIndex boundary_index;  // left chords (ids 0..left.size()-1), then right chords
  bool clockwise = false;
  double tolerance = 0;

  std::string label(std::size_t i) const {
    return lines.empty() ? "row " + std::to_string(i) : "line " + std::to_string(lines[i]);
  }
  std::string where(std::size_t i) const {
    return lines.empty() ? source + " row " + std::to_string(i) : source + ":" + std::to_string(lines[i]);
  }
  // The input row whose spline piece holds arc length s.
  std::size_t row_at(double s) const {
    double offset = 0;
    return static_cast<std::size_t>(curve.locate_s(s, &offset));
  }
  double width(Side side, double s) const {
    double u = 0;
    const int i = width_knots.locate(s, &u);
    return (side == Side::kLeft ? width_left : width_right)[static_cast<std::size_t>(i)].value(u);
  }
  Vec2 edge(Side side, double s) const {
    const CurveSample c = curve.at_s(s);
    const double w = side == Side::kLeft ? width(Side::kLeft, s) : -width(Side::kRight, s);
    return {c.x - w * c.dy, c.y + w * c.dx};
  }

  void check_rows() const;
  void check_spacing() const;
  void build_centreline(std::vector<double>* breaks);
  void check_folds() const;
  void build_edges(const std::vector<double>& breaks);
  void check_crossings() const;
  void build_indexes();
};

void Track::Impl::check_rows() const {
  if (points.size() < static_cast<std::size_t>(kMinPoints))
    throw TrackError(source + ": a track needs at least " + std::to_string(kMinPoints) + " points, got " +
                     std::to_string(points.size()));
  for (std::size_t i = 0; i < points.size(); ++i) {
    const TrackPoint& p = points[i];
    const std::array<std::pair<const char*, double>, 4> fields = {
        {{"x_m", p.x}, {"y_m", p.y}, {"w_tr_right_m", p.w_right}, {"w_tr_left_m", p.w_left}}};
    for (const auto& [name, value] : fields) {
      if (!std::isfinite(value)) throw TrackError(where(i) + ": " + name + " is not finite");
      if (std::abs(value) > kMaxMagnitude)
        throw TrackError(where(i) + ": " + name + " = " + format(value, 1) + " is beyond " + format(kMaxMagnitude, 0) +
                         " m (track files hold metres in a local frame)");
    }
    if (!(p.w_right > 0)) throw TrackError(where(i) + ": w_tr_right_m must be positive, got " + format(p.w_right, 3));
    if (!(p.w_left > 0)) throw TrackError(where(i) + ": w_tr_left_m must be positive, got " + format(p.w_left, 3));
  }
}

void Track::Impl::check_spacing() const {
  const std::size_t n = points.size();
  std::vector<double> gaps(n);
  for (std::size_t i = 0; i < n; ++i) {
    const TrackPoint &a = points[i], &b = points[(i + 1) % n];
    gaps[i] = std::hypot(b.x - a.x, b.y - a.y);
  }
  const double typical = median(gaps);
  for (std::size_t i = 0; i + 1 < n; ++i)
    if (gaps[i] <= kDuplicateFraction * typical)
      throw TrackError(where(i + 1) + ": duplicate of the previous point (" + label(i) + "): " + format(gaps[i], 6) +
                       " m apart, the median spacing is " + format(typical, 3) + " m");
  if (gaps[n - 1] <= kDuplicateFraction * typical)
    throw TrackError(where(n - 1) + ": the last point repeats the first (" + label(0) +
                     "): the loop closes implicitly, so leave the repeated point out");
  if (gaps[n - 1] > kMaxClosingGap * typical)
    throw TrackError(where(n - 1) + ": the loop is open: the last point is " + format(gaps[n - 1], 2) +
                     " m from the first (" + label(0) + "), more than " + format(kMaxClosingGap, 0) +
                     " times the median point spacing (" + format(typical, 3) +
                     " m); rows must go once round the circuit, and the loop closes implicitly");
}

void Track::Impl::build_centreline(std::vector<double>* breaks) {
  std::vector<double> x, y, knot_s;
  for (const TrackPoint& p : points) {
    x.push_back(p.x);
    y.push_back(p.y);
  }
  curve = ClosedCurve(x, y);
  const int n = curve.size();
  for (int i = 0; i < n; ++i) knot_s.push_back(curve.knot_s(i));
  width_knots = PeriodicKnots(knot_s, curve.length());
  std::vector<double> wl, wr;
  for (const TrackPoint& p : points) {
    wl.push_back(p.w_left);
    wr.push_back(p.w_right);
  }
  width_left = periodic_monotone_cubic(width_knots, wl);
  width_right = periodic_monotone_cubic(width_knots, wr);

  // Breakpoints: the points themselves, with long pieces cut into chords of at most kMaxStep.
  for (int i = 0; i < n; ++i) {
    const double s0 = curve.knot_s(i), s1 = curve.knot_s(i + 1);
    const int pieces = std::max(1, static_cast<int>(std::ceil((s1 - s0) / kMaxStep)));
    for (int k = 0; k < pieces; ++k) breaks->push_back(s0 + (s1 - s0) * k / pieces);
  }
  PolylineSampler sampler;
  centre = sampler.sample(
      [this](double s) {
        const CurveSample c = curve.at_s(s);
        return Vec2{c.x, c.y};
      },
      *breaks, curve.length());
  centre_t.clear();
  double area2 = 0;
  for (std::size_t k = 0; k < centre.size(); ++k) {
    centre_t.push_back(curve.t_of_s(centre[k].s));
    const PolylineVertex &a = centre[k], &b = centre[(k + 1) % centre.size()];
    area2 += a.x * b.y - b.x * a.y;
  }
  clockwise = area2 < 0;
}

void Track::Impl::check_folds() const {
  // An edge offset by w from a centreline of radius r < w on that side turns back on itself.
  for (const PolylineVertex& v : centre) {
    const double kappa = curve.at_t(curve.t_of_s(v.s)).curvature();
    for (const Side side : {Side::kLeft, Side::kRight}) {
      const double inward = side == Side::kLeft ? kappa : -kappa, w = width(side, v.s);
      if (inward * w < 1) continue;
      const char* name = side == Side::kLeft ? "left" : "right";
      throw TrackError(where(row_at(v.s)) + ": the " + name + " boundary folds over itself at s = " + format(v.s, 1) +
                       " m: the centreline's radius there (" + format(1 / inward, 2) + " m) is smaller than the " +
                       name + " width (" + format(w, 2) + " m), a corner tighter than the track is wide");
    }
  }
}

void Track::Impl::build_edges(const std::vector<double>& breaks) {
  PolylineSampler sampler;
  left = sampler.sample([this](double s) { return edge(Side::kLeft, s); }, breaks, curve.length());
  right = sampler.sample([this](double s) { return edge(Side::kRight, s); }, breaks, curve.length());
  tolerance = sampler.deviation();
  left_normals = vertex_normals(left);
  right_normals = vertex_normals(right);
}

namespace {

// The chords of closed polylines, one after another, and their median length.
struct Chords {
  std::vector<Vec2> from, to;
  double median_length = 0;

  explicit Chords(std::initializer_list<const std::vector<PolylineVertex>*> polylines) {
    std::vector<double> lengths;
    for (const auto* poly : polylines)
      for (std::size_t k = 0; k < poly->size(); ++k) {
        const PolylineVertex &a = (*poly)[k], &b = (*poly)[(k + 1) % poly->size()];
        from.push_back({a.x, a.y});
        to.push_back({b.x, b.y});
        lengths.push_back(std::hypot(b.x - a.x, b.y - a.y));
      }
    median_length = median(lengths);
  }
};

}  // namespace

void Track::Impl::check_crossings() const {
  const int n_left = static_cast<int>(left.size()), n_right = static_cast<int>(right.size());
  const auto neighbours = [n_left, n_right](int i, int j) {  // i < j
    const bool same = (i < n_left) == (j < n_left);
    if (!same) return false;
    const int m = i < n_left ? n_left : n_right;
    return j - i == 1 || j - i == m - 1;
  };
  const Chords chords{&left, &right};
  const auto pairs = segment_crossings(chords.from, chords.to, kCellChords * chords.median_length, neighbours, 1);
  if (pairs.empty()) return;
  const auto [i, j] = pairs.front();
  const auto vertex = [&](int id) -> const PolylineVertex& { return id < n_left ? left[id] : right[id - n_left]; };
  const double si = vertex(i).s, sj = vertex(j).s;
  const std::string at = "between s = " + format(si, 1) + " m (" + label(row_at(si)) + ") and s = " + format(sj, 1) +
                         " m (" + label(row_at(sj)) + ")";
  if ((i < n_left) != (j < n_left))
    throw TrackError(source + ": the left and right boundaries cross " + at +
                     ": two parts of the track overlap, or the centreline doubles back");
  const double apart = std::min(std::abs(si - sj), curve.length() - std::abs(si - sj));
  const double wide = width(Side::kLeft, si) + width(Side::kRight, si);
  const char* name = i < n_left ? "left" : "right";
  throw TrackError(source + ": the " + name + " boundary crosses itself " + at + ": " +
                   (apart < 4 * wide ? "a corner tighter than the track is wide" : "two parts of the track overlap"));
}

void Track::Impl::build_indexes() {
  const Chords edges{&left, &right};
  boundary_index = SegmentIndex(edges.from, edges.to, kCellChords * edges.median_length,
                                {static_cast<int>(left.size()), static_cast<int>(right.size())});
  const Chords middle{&centre};
  centre_index = SegmentIndex(middle.from, middle.to, kCellChords * middle.median_length,
                              {static_cast<int>(centre.size())});
}

Track Track::from_points(const std::vector<TrackPoint>& points, const std::string& source,
                         const std::vector<int>& lines) {
  if (!lines.empty() && lines.size() != points.size())
    throw std::invalid_argument("Track::from_points: one line number per point, or none");
  auto impl = std::make_shared<Impl>();
  impl->source = source;
  impl->points = points;
  impl->lines = lines;
  impl->check_rows();
  impl->check_spacing();
  std::vector<double> breaks;
  impl->build_centreline(&breaks);
  impl->check_folds();
  impl->build_edges(breaks);
  impl->check_crossings();
  impl->build_indexes();
  Track track;
  track.impl_ = std::move(impl);
  return track;
}

Track Track::from_csv(const std::string& path) {
  TrackRows rows = read_track_csv(path);
  return from_points(rows.points, path, rows.lines);
}

double Track::length() const { return impl_->curve.length(); }
bool Track::clockwise() const { return impl_->clockwise; }

void Track::position(double s, double* x, double* y) const {
  const CurveSample c = impl_->curve.at_t(impl_->curve.t_of_s(s));
  *x = c.x;
  *y = c.y;
}

double Track::heading(double s) const { return impl_->curve.at_t(impl_->curve.t_of_s(s)).heading(); }
double Track::curvature(double s) const { return impl_->curve.at_t(impl_->curve.t_of_s(s)).curvature(); }
double Track::width_left(double s) const { return impl_->width(Side::kLeft, impl_->curve.wrap_s(s)); }
double Track::width_right(double s) const { return impl_->width(Side::kRight, impl_->curve.wrap_s(s)); }

TrackProjection Track::project(double x, double y) const {
  const Impl& m = *impl_;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const SegmentIndex::Hit hit = m.centre_index.nearest(x, y);
  if (hit.segment < 0) return {nan, nan, nan};
  // The foot of the perpendicular is a root of g(t) = r'(t) . (r(t) - p), the derivative of half the
  // squared distance, near the nearest polyline point. Newton from there, kept inside the bracket
  // of the polyline's neighbouring chords; bisection takes over where Newton would leave it (near
  // the centre of curvature, where g is flat). The nearest point evaluated is the answer.
  const std::size_t n = m.centre.size(), k = static_cast<std::size_t>(hit.segment);
  const double period = m.curve.knots().period();
  const auto gap = [&](std::size_t a) {  // parameter step from vertex a to the next one
    const double d = m.centre_t[(a + 1) % n] - m.centre_t[a];
    return d > 0 ? d : d + period;
  };
  const double t0 = m.centre_t[k];
  double lo = t0 - gap((k + n - 1) % n), hi = t0 + gap(k) + gap((k + 1) % n);
  double t = t0 + hit.u * gap(k), best_t = t, best_d2 = std::numeric_limits<double>::infinity();
  CurveSample best{};
  bool bracket_checked = false;
  const auto slope_at = [&](double at) {
    const CurveSample c = m.curve.at_t(at);
    return c.dx * (c.x - x) + c.dy * (c.y - y);
  };
  for (int iter = 0; iter < 60; ++iter) {
    const CurveSample c = m.curve.at_t(t);
    const double ex = c.x - x, ey = c.y - y, d2 = ex * ex + ey * ey;
    if (d2 < best_d2) {
      best_d2 = d2;
      best_t = t;
      best = c;
    }
    const double v2 = c.dx * c.dx + c.dy * c.dy, g = c.dx * ex + c.dy * ey;
    if (g * g <= 1e-20 * v2 || hi - lo <= 1e-13 * period) break;  // within 1e-10 m along the tangent
    (g < 0 ? lo : hi) = t;
    const double bend = v2 + c.ddx * ex + c.ddy * ey;
    double next = bend > 0 ? t - g / bend : nan;
    if (!(next > lo && next < hi)) {
      if (!bracket_checked) {  // bisection needs g < 0 at lo and g > 0 at hi
        bracket_checked = true;
        if (!(slope_at(lo) < 0 && slope_at(hi) > 0)) break;
      }
      next = 0.5 * (lo + hi);
    }
    t = next;
  }
  const double cross = best.dx * (y - best.y) - best.dy * (x - best.x);
  return {m.curve.s_of_t(best_t), std::copysign(std::sqrt(best_d2), cross), best.heading()};
}

double Track::signed_distance(double x, double y) const {
  const Impl& m = *impl_;
  const SegmentIndex::Hit hit = m.boundary_index.nearest(x, y);
  if (hit.segment < 0) return std::numeric_limits<double>::quiet_NaN();
  const int n_left = static_cast<int>(m.left.size());
  const bool is_left = hit.segment < n_left;
  const auto& poly = is_left ? m.left : m.right;
  const auto& normals = is_left ? m.left_normals : m.right_normals;
  const std::size_t k = static_cast<std::size_t>(is_left ? hit.segment : hit.segment - n_left);
  const std::size_t k1 = (k + 1) % poly.size();
  const PolylineVertex &a = poly[k], &b = poly[k1];
  const double qx = a.x + hit.u * (b.x - a.x), qy = a.y + hit.u * (b.y - a.y);
  // Which side of the edge: the chord's left normal inside a chord, at a vertex the sum of both
  // chords' normals (the pseudo-normal, which decides correctly for a simple polyline).
  double nx = -(b.y - a.y), ny = b.x - a.x;
  if (hit.u <= 0 || hit.u >= 1) {
    const Vec2& pseudo = normals[hit.u <= 0 ? k : k1];
    nx = pseudo.x;
    ny = pseudo.y;
  }
  const double towards_left = (x - qx) * nx + (y - qy) * ny;
  const bool on_track = is_left ? towards_left < 0 : towards_left > 0;
  const double distance = std::sqrt(hit.distance2);
  return on_track ? distance : -distance;
}

void Track::signed_distance(const double* xy, std::size_t n, double* out) const {
  const auto count = static_cast<std::ptrdiff_t>(n);
#pragma omp parallel for schedule(static) if (count > 4096)
  for (std::ptrdiff_t i = 0; i < count; ++i) out[i] = signed_distance(xy[2 * i], xy[2 * i + 1]);
}

void Track::project(const double* xy, std::size_t n, TrackProjection* out) const {
  const auto count = static_cast<std::ptrdiff_t>(n);
#pragma omp parallel for schedule(static) if (count > 4096)
  for (std::ptrdiff_t i = 0; i < count; ++i) out[i] = project(xy[2 * i], xy[2 * i + 1]);
}

const std::vector<TrackPoint>& Track::points() const { return impl_->points; }
const std::string& Track::source() const { return impl_->source; }
const std::vector<PolylineVertex>& Track::centreline() const { return impl_->centre; }
const std::vector<PolylineVertex>& Track::boundary(Side side) const {
  return side == Side::kLeft ? impl_->left : impl_->right;
}
double Track::distance_tolerance() const { return impl_->tolerance; }

}  // namespace hjspar
