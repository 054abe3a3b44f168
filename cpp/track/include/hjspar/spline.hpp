// Periodic one-dimensional interpolants on a knot vector: the C2 interpolating cubic spline (for
// track centrelines) and a shape-preserving C1 cubic (for widths, which must never overshoot).
#pragma once

#include <vector>

namespace hjspar {

// One cubic piece p(u) = a + b u + c u^2 + d u^3, u measured from the piece's left knot.
struct CubicPiece {
  double a = 0, b = 0, c = 0, d = 0;

  double value(double u) const { return a + u * (b + u * (c + u * d)); }
  double slope(double u) const { return b + u * (2 * c + 3 * u * d); }
  double bend(double u) const { return 2 * c + 6 * u * d; }
};

// Knots 0 = t_0 < t_1 < ... < t_{n-1} < period; piece i spans [t_i, t_{i+1}] with t_n = period.
class PeriodicKnots {
 public:
  PeriodicKnots() = default;
  PeriodicKnots(std::vector<double> knots, double period);

  int size() const { return static_cast<int>(knots_.size()); }
  double period() const { return period_; }
  double knot(int i) const { return knots_[static_cast<std::size_t>(i)]; }
  double width(int i) const { return end(i) - knot(i); }
  double end(int i) const { return i + 1 < size() ? knot(i + 1) : period_; }
  // Wraps t into [0, period).
  double wrap(double t) const;
  // The piece holding t (wrapped first) and the offset u of t from its left knot.
  int locate(double t, double* u) const;

 private:
  std::vector<double> knots_;
  double period_ = 0;
};

// The periodic C2 cubic splines through each column of `values` (one value per knot), sharing one
// factorisation of the cyclic tridiagonal system for the second derivatives.
std::vector<std::vector<CubicPiece>> periodic_cubic_splines(const PeriodicKnots& knots,
                                                            const std::vector<std::vector<double>>& values);

// The periodic monotone cubic Hermite interpolant (knot slopes: the weighted harmonic mean of the
// neighbouring secants, zero at local extrema): C1, and each piece stays between its two knot
// values, so positive data stay positive.
std::vector<CubicPiece> periodic_monotone_cubic(const PeriodicKnots& knots, const std::vector<double>& values);

}  // namespace hjspar
