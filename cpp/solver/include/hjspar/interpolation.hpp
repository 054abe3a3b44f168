// Multilinear interpolation of node values and of their central-difference gradient.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>

#include "hjspar/grid.hpp"

namespace hjspar {

// The cell that holds a point along every axis: lower corner index and fraction in [0, 1].
// False when the point lies outside a non-periodic axis (or is NaN).
template <int D>
struct CellLocation {
  int64_t lower[D];
  int64_t upper[D];
  double frac[D];
};

template <int D>
inline bool locate(const Grid& g, const double* x, CellLocation<D>& loc) {
  for (int k = 0; k < D; ++k) {
    const int64_t n = g.shape()[k];
    double u = (x[k] - g.lo()[k]) / g.spacing()[k];
    if (!std::isfinite(u)) return false;
    if (g.periodic()[k]) {
      u = std::fmod(u, double(n));
      if (u < 0) u += double(n);
      int64_t i = static_cast<int64_t>(std::floor(u));
      if (i >= n) i = n - 1;  // u rounded up to n
      loc.lower[k] = i;
      loc.upper[k] = (i + 1) % n;
      loc.frac[k] = u - double(i);
    } else {
      const double tol = 1e-9 * double(n);
      if (u < -tol || u > double(n - 1) + tol) return false;
      u = std::fmin(std::fmax(u, 0.0), double(n - 1));
      int64_t i = static_cast<int64_t>(std::floor(u));
      if (i > n - 2) i = n - 2;
      loc.lower[k] = i;
      loc.upper[k] = i + 1;
      loc.frac[k] = u - double(i);
    }
  }
  return true;
}

// Central difference of the node values along an axis (one-sided at non-periodic edges).
template <class T>
inline double node_derivative(const Grid& g, const T* values, int64_t offset, int axis, int64_t i) {
  const int64_t n = g.shape()[axis], s = g.strides()[axis];
  const double h = g.spacing()[axis];
  const T* v = values + offset;  // the node itself
  if (g.periodic()[axis]) {
    const int64_t ip = (i + 1) % n, im = (i + n - 1) % n;
    return (double(v[(ip - i) * s]) - double(v[(im - i) * s])) / (2 * h);
  }
  if (i == 0) return (double(v[s]) - double(v[0])) / h;
  if (i == n - 1) return (double(v[0]) - double(v[-s])) / h;
  return (double(v[s]) - double(v[-s])) / (2 * h);
}

// Value (and, if grad != nullptr, gradient) at x; NaN everywhere outside the grid.
template <int D, class T>
inline double interpolate(const Grid& g, const T* values, const double* x, double* grad = nullptr) {
  CellLocation<D> loc;
  if (!locate<D>(g, x, loc)) {
    if (grad)
      for (int k = 0; k < D; ++k) grad[k] = std::numeric_limits<double>::quiet_NaN();
    return std::numeric_limits<double>::quiet_NaN();
  }
  double value = 0, g_acc[D] = {};
  for (int corner = 0; corner < (1 << D); ++corner) {
    double w = 1;
    int64_t offset = 0, idx[D];
    for (int k = 0; k < D; ++k) {
      const bool up = (corner >> k) & 1;
      idx[k] = up ? loc.upper[k] : loc.lower[k];
      w *= up ? loc.frac[k] : 1 - loc.frac[k];
      offset += idx[k] * g.strides()[k];
    }
    if (w == 0) continue;
    value += w * double(values[offset]);
    if (grad)
      for (int k = 0; k < D; ++k) g_acc[k] += w * node_derivative(g, values, offset, k, idx[k]);
  }
  if (grad)
    for (int k = 0; k < D; ++k) grad[k] = g_acc[k];
  return value;
}

}  // namespace hjspar
