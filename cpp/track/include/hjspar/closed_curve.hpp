// A smooth closed plane curve through given points (periodic C2 cubic spline, chord-length knots),
// re-parameterised by arc length s through an exact inversion of its arc-length integral.
#pragma once

#include <vector>

#include "hjspar/spline.hpp"

namespace hjspar {

// The curve at one parameter value: position and the first two derivatives in the spline parameter.
struct CurveSample {
  double x, y, dx, dy, ddx, ddy;

  double speed() const;      // |dr/dt|
  double heading() const;    // direction of travel, counter-clockwise from +x, in (-pi, pi]
  double curvature() const;  // signed, positive turning left
};

class ClosedCurve {
 public:
  ClosedCurve() = default;
  // Points in order, the last joined back to the first; consecutive points must differ.
  ClosedCurve(const std::vector<double>& x, const std::vector<double>& y);

  double length() const { return knot_s_.back(); }
  int size() const { return knots_.size(); }  // number of points (= spline pieces)
  const PeriodicKnots& knots() const { return knots_; }
  double knot_s(int i) const { return knot_s_[static_cast<std::size_t>(i)]; }  // arc length at point i

  // Evaluation in the spline parameter t (wrapped into [0, period)).
  CurveSample at_t(double t) const;
  // Arc length from point 0 to parameter t, in [0, length).
  double s_of_t(double t) const;
  // The parameter at arc length s (wrapped into [0, length)): Newton on the arc-length integral.
  double t_of_s(double s) const;
  // Evaluation at arc length s; the first derivatives are then the unit tangent.
  CurveSample at_s(double s) const;
  // Wraps s into [0, length).
  double wrap_s(double s) const;
  // The piece holding arc length s (wrapped) and the arc length from its start.
  int locate_s(double s, double* offset) const;

 private:
  CurveSample piece_sample(int i, double u) const;
  double piece_speed(int i, double u) const;
  double piece_arc(int i, double u) const;  // arc length of piece i over [0, u]

  PeriodicKnots knots_;
  std::vector<CubicPiece> px_, py_;
  std::vector<double> knot_s_;  // n + 1 entries: arc length at each point and the total
};

}  // namespace hjspar
