// Race tracks: a smooth closed centreline with left/right widths, its boundary curves, the
// projection of points onto it, and the exact signed distance to the track's edges.
//
// Construction: a periodic C2 cubic spline through the rows (chord-length knots; the cyclic system
// solved with Eigen), re-parameterised by arc length exactly (Gauss-Legendre arc lengths, Newton
// inversion); widths interpolated along s by a periodic monotone cubic (never overshooting);
// both edges, c(s) +- w(s) n(s), sampled adaptively into polylines within 1 mm of the true curves;
// uniform bucket grids over those polylines answer nearest-segment queries exactly. The rows are
// validated first, with errors naming the file and line (see TrackError).
//
// Conventions (shared/L2R_TASK.md): SI units; heading counter-clockwise from +x in (-pi, pi];
// rows of a track file in race direction; "left"/"right" relative to the race direction.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace hjspar {

// Bad track data. what() names the source (file and line where known) and the reason.
class TrackError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// One row of the TUM racetrack-database format: x_m, y_m, w_tr_right_m, w_tr_left_m.
struct TrackPoint {
  double x, y, w_right, w_left;
};

// Which edge of the track, relative to the race direction.
enum class Side { kLeft, kRight };

// A vertex of a dense polyline along the track: the arc length s of the centreline point it
// belongs to, and its position.
struct PolylineVertex {
  double s, x, y;
};

// A point expressed in the track's frame.
struct TrackProjection {
  double s;        // arc length of the nearest centreline point, in [0, length)
  double lateral;  // signed offset from the centreline, positive to the left
  double heading;  // centreline heading at s
};

// Immutable once built: copies share the geometry, and every method is safe to call from many
// threads at once. Build one with from_points or from_csv (a default-constructed Track is empty
// and must not be queried).
class Track {
 public:
  // Validates and builds a track; `source` names the data in error messages. `lines[i]` is the
  // line number of points[i] in that source (empty when the points did not come from a file).
  static Track from_points(const std::vector<TrackPoint>& points, const std::string& source = "<points>",
                           const std::vector<int>& lines = {});
  // Reads a TUM racetrack-database CSV (a '#' header line, the loop closed implicitly).
  static Track from_csv(const std::string& path);

  double length() const;
  bool clockwise() const;  // lapped clockwise seen from above (+z up)

  // Centreline geometry at arc length s (wrapped into [0, length)).
  void position(double s, double* x, double* y) const;
  double heading(double s) const;
  double curvature(double s) const;  // positive turning left
  double width_left(double s) const;
  double width_right(double s) const;

  // The nearest centreline point (exact on the spline: a Newton refinement of the nearest point of
  // a dense polyline). Far from the track, where several centreline points are almost equally
  // near, it is one of them. NaNs for NaN input.
  TrackProjection project(double x, double y) const;
  // Euclidean distance to the nearest boundary curve, positive on the drivable area. Measured
  // against dense polylines that stay within distance_tolerance() of the true boundary curves, so
  // it is exact to that tolerance (under 1 mm by construction). NaN for NaN input.
  double signed_distance(double x, double y) const;

  // Batched forms: xy holds n interleaved (x, y) pairs; OpenMP-parallel for large n.
  void signed_distance(const double* xy, std::size_t n, double* out) const;
  void project(const double* xy, std::size_t n, TrackProjection* out) const;

  // The input rows as read (after validation), and where they came from.
  const std::vector<TrackPoint>& points() const;
  const std::string& source() const;

  // Closed polylines in race direction (the last vertex joins the first): the dense centreline
  // samples, and the boundary curves that signed_distance measures against.
  const std::vector<PolylineVertex>& centreline() const;
  const std::vector<PolylineVertex>& boundary(Side side) const;
  // The largest distance between the boundary polylines and the true curves, measured at build
  // time at seven points along every chord; refinement keeps it near 0.5 mm, under 1 mm.
  double distance_tolerance() const;

 private:
  struct Impl;
  std::shared_ptr<const Impl> impl_;
};

}  // namespace hjspar
