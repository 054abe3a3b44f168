// Upwind one-sided derivative approximations (Osher & Fedkiw, "Level Set Methods", ch. 3).
//
// Each scheme reads a stencil v[-W..W] around a node (through `at(j)`, j in [-W, W]) and returns
// the left-biased derivative D- and the right-biased D+. Schemes are types, so the solver's
// sweep is compiled once per scheme with no branch in the inner loop.
#pragma once

#include <algorithm>
#include <cmath>

namespace hjspar {

enum class UpwindScheme { FirstOrder, ENO2, WENO3, WENO5 };

struct OneSided {
  template <class T>
  struct Pair {
    T minus, plus;
  };
};

struct FirstOrderScheme {
  static constexpr int kWidth = 1;
  template <class T, class At>
  static OneSided::Pair<T> derivatives(const At& at, T inv_dx) {
    const T v0 = at(0);
    return {(v0 - at(-1)) * inv_dx, (at(1) - v0) * inv_dx};
  }
};

struct ENO2Scheme {
  static constexpr int kWidth = 2;
  template <class T>
  static T min_abs(T a, T b) { return std::abs(a) <= std::abs(b) ? a : b; }
  template <class T, class At>
  static OneSided::Pair<T> derivatives(const At& at, T inv_dx) {
    const T vm2 = at(-2), vm1 = at(-1), v0 = at(0), v1 = at(1), v2 = at(2);
    const T curv_m = vm2 - T(2) * vm1 + v0;  // second differences centred at -1, 0, +1
    const T curv_0 = vm1 - T(2) * v0 + v1;
    const T curv_p = v0 - T(2) * v1 + v2;
    const T half = T(0.5);
    return {(v0 - vm1 + half * min_abs(curv_m, curv_0)) * inv_dx,
            (v1 - v0 - half * min_abs(curv_0, curv_p)) * inv_dx};
  }
};

// Third-order WENO on first differences d1..d3 (d2 the one-sided difference itself).
struct WENO3Scheme {
  static constexpr int kWidth = 2;
  template <class T>
  static T weno3(T d1, T d2, T d3) {
    const T eps = T(1e-6) * std::max({d1 * d1, d2 * d2, d3 * d3}) + T(1e-18);
    const T s0 = (d2 - d1) * (d2 - d1), s1 = (d3 - d2) * (d3 - d2);
    const T a0 = T(1.0 / 3.0) / ((s0 + eps) * (s0 + eps));
    const T a1 = T(2.0 / 3.0) / ((s1 + eps) * (s1 + eps));
    const T p0 = T(-0.5) * d1 + T(1.5) * d2, p1 = T(0.5) * (d2 + d3);
    return (a0 * p0 + a1 * p1) / (a0 + a1);
  }
  template <class T, class At>
  static OneSided::Pair<T> derivatives(const At& at, T inv_dx) {
    const T vm2 = at(-2), vm1 = at(-1), v0 = at(0), v1 = at(1), v2 = at(2);
    const T dm1 = (vm1 - vm2) * inv_dx, d0 = (v0 - vm1) * inv_dx, d1 = (v1 - v0) * inv_dx,
            d2 = (v2 - v1) * inv_dx;
    return {weno3(dm1, d0, d1), weno3(d2, d1, d0)};
  }
};

// Fifth-order WENO (Jiang & Peng), Osher & Fedkiw eqs. 3.28-3.35, on first differences.
struct WENO5Scheme {
  static constexpr int kWidth = 3;
  template <class T>
  static T weno5(T v1, T v2, T v3, T v4, T v5) {
    const T p1 = v1 * T(1.0 / 3.0) - v2 * T(7.0 / 6.0) + v3 * T(11.0 / 6.0);
    const T p2 = -v2 * T(1.0 / 6.0) + v3 * T(5.0 / 6.0) + v4 * T(1.0 / 3.0);
    const T p3 = v3 * T(1.0 / 3.0) + v4 * T(5.0 / 6.0) - v5 * T(1.0 / 6.0);
    const T c = T(13.0 / 12.0);
    const T a = v1 - T(2) * v2 + v3, b = v1 - T(4) * v2 + T(3) * v3;
    const T s1 = c * a * a + T(0.25) * b * b;
    const T e = v2 - T(2) * v3 + v4, f = v2 - v4;
    const T s2 = c * e * e + T(0.25) * f * f;
    const T g = v3 - T(2) * v4 + v5, h = T(3) * v3 - T(4) * v4 + v5;
    const T s3 = c * g * g + T(0.25) * h * h;
    // Relative epsilon, floored so that (s + eps)^2 never underflows in float32.
    const T eps = T(1e-6) * std::max({v1 * v1, v2 * v2, v3 * v3, v4 * v4, v5 * v5}) + T(1e-18);
    const T a1 = T(0.1) / ((s1 + eps) * (s1 + eps));
    const T a2 = T(0.6) / ((s2 + eps) * (s2 + eps));
    const T a3 = T(0.3) / ((s3 + eps) * (s3 + eps));
    return (a1 * p1 + a2 * p2 + a3 * p3) / (a1 + a2 + a3);
  }
  template <class T, class At>
  static OneSided::Pair<T> derivatives(const At& at, T inv_dx) {
    T d[6];  // d[k] = (v[k-2] - v[k-3]) / dx, k = 0..5: the differences across the stencil
    for (int k = 0; k < 6; ++k) d[k] = (at(k - 2) - at(k - 3)) * inv_dx;
    return {weno5(d[0], d[1], d[2], d[3], d[4]), weno5(d[5], d[4], d[3], d[2], d[1])};
  }
};

}  // namespace hjspar
