// Race tracks: a smooth closed centreline with left/right widths, its boundary curves, the
// projection of points onto it, and the exact signed distance to the track's edges.
//
// Conventions (shared/L2R_TASK.md): SI units; heading counter-clockwise from +x in (-pi, pi];
// rows of a track file in race direction; "left"/"right" relative to the race direction.
#pragma once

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

// A point expressed in the track's frame.
struct TrackProjection {
  double s;        // arc length of the nearest centreline point, in [0, length)
  double lateral;  // signed offset from the centreline, positive to the left
  double heading;  // centreline heading at s
};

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

  TrackProjection project(double x, double y) const;
  // Euclidean distance to the nearest boundary curve, positive on the drivable area.
  double signed_distance(double x, double y) const;

  // The input rows as read (after validation), and the resampled centreline.
  const std::vector<TrackPoint>& points() const;

 private:
  struct Impl;
  std::shared_ptr<const Impl> impl_;
};

}  // namespace hjspar
