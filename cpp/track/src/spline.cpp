#include "hjspar/spline.hpp"

#include <Eigen/Sparse>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hjspar {

PeriodicKnots::PeriodicKnots(std::vector<double> knots, double period) : knots_(std::move(knots)), period_(period) {
  if (knots_.size() < 3) throw std::invalid_argument("PeriodicKnots: at least 3 knots are needed");
  if (knots_.front() != 0.0) throw std::invalid_argument("PeriodicKnots: the first knot must be 0");
  for (int i = 0; i < size(); ++i)
    if (!(width(i) > 0)) throw std::invalid_argument("PeriodicKnots: knots must increase strictly below the period");
}

double PeriodicKnots::wrap(double t) const {
  double w = std::fmod(t, period_);
  if (w < 0) w += period_;
  return w < period_ ? w : 0.0;  // fmod of a value just below a multiple can round up to period_
}

int PeriodicKnots::locate(double t, double* u) const {
  const double w = wrap(t);
  const auto it = std::upper_bound(knots_.begin(), knots_.end(), w);
  const int i = static_cast<int>(it - knots_.begin()) - 1;  // knots_[0] == 0 <= w, so i >= 0
  *u = w - knots_[static_cast<std::size_t>(i)];
  return i;
}

std::vector<std::vector<CubicPiece>> periodic_cubic_splines(const PeriodicKnots& knots,
                                                            const std::vector<std::vector<double>>& values) {
  const int n = knots.size();
  const auto wrap = [n](int i) { return (i % n + n) % n; };
  // Second derivatives M_i solve h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} = 6 (d_i - d_{i-1}),
  // d_i the secant slope of piece i, indices cyclic: symmetric, strictly diagonally dominant, so SPD.
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(3 * static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double h_prev = knots.width(wrap(i - 1)), h = knots.width(i);
    entries.emplace_back(i, i, 2 * (h_prev + h));
    entries.emplace_back(i, wrap(i - 1), h_prev);
    entries.emplace_back(i, wrap(i + 1), h);
  }
  Eigen::SparseMatrix<double> system(n, n);
  system.setFromTriplets(entries.begin(), entries.end());  // sums duplicates (n == 3 wraps twice)
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> factor(system);
  if (factor.info() != Eigen::Success) throw std::runtime_error("periodic_cubic_splines: factorisation failed");

  const int columns = static_cast<int>(values.size());
  Eigen::MatrixXd rhs(n, columns);
  for (int k = 0; k < columns; ++k) {
    const auto& y = values[static_cast<std::size_t>(k)];
    if (static_cast<int>(y.size()) != n) throw std::invalid_argument("periodic_cubic_splines: one value per knot");
    for (int i = 0; i < n; ++i) {
      const double slope = (y[wrap(i + 1)] - y[i]) / knots.width(i);
      const double slope_prev = (y[i] - y[wrap(i - 1)]) / knots.width(wrap(i - 1));
      rhs(i, k) = 6 * (slope - slope_prev);
    }
  }
  const Eigen::MatrixXd second = factor.solve(rhs);

  std::vector<std::vector<CubicPiece>> splines(static_cast<std::size_t>(columns));
  for (int k = 0; k < columns; ++k) {
    const auto& y = values[static_cast<std::size_t>(k)];
    auto& pieces = splines[static_cast<std::size_t>(k)];
    pieces.resize(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
      const double h = knots.width(i), m0 = second(i, k), m1 = second(wrap(i + 1), k);
      const double slope = (y[wrap(i + 1)] - y[i]) / h;
      pieces[static_cast<std::size_t>(i)] = {y[i], slope - h * (2 * m0 + m1) / 6, m0 / 2, (m1 - m0) / (6 * h)};
    }
  }
  return splines;
}

std::vector<CubicPiece> periodic_monotone_cubic(const PeriodicKnots& knots, const std::vector<double>& values) {
  const int n = knots.size();
  if (static_cast<int>(values.size()) != n) throw std::invalid_argument("periodic_monotone_cubic: one value per knot");
  const auto wrap = [n](int i) { return (i % n + n) % n; };
  std::vector<double> secant(static_cast<std::size_t>(n)), slope(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) secant[i] = (values[wrap(i + 1)] - values[i]) / knots.width(i);
  for (int i = 0; i < n; ++i) {
    const double d0 = secant[wrap(i - 1)], d1 = secant[i];
    const double h0 = knots.width(wrap(i - 1)), h1 = knots.width(i);
    // Brodlie's weighted harmonic mean keeps 0 <= slope / secant <= 3, the monotonicity region.
    slope[i] = d0 * d1 > 0 ? 3 * (h0 + h1) / ((2 * h1 + h0) / d0 + (h1 + 2 * h0) / d1) : 0.0;
  }
  std::vector<CubicPiece> pieces(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double h = knots.width(i), m0 = slope[i], m1 = slope[wrap(i + 1)], d = secant[i];
    pieces[i] = {values[i], m0, (3 * d - 2 * m0 - m1) / h, (m0 + m1 - 2 * d) / (h * h)};
  }
  return pieces;
}

}  // namespace hjspar
