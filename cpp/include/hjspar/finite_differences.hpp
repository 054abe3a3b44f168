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
  static constexpr double kC = 13.0 / 12.0;

  // Candidate third-order approximations on three consecutive differences.
  template <class T>
  static T poly_left(T a, T b, T c) { return a * T(1.0 / 3.0) - b * T(7.0 / 6.0) + c * T(11.0 / 6.0); }
  template <class T>
  static T poly_mid(T a, T b, T c) { return -a * T(1.0 / 6.0) + b * T(5.0 / 6.0) + c * T(1.0 / 3.0); }
  template <class T>
  static T poly_right(T a, T b, T c) { return a * T(1.0 / 3.0) + b * T(5.0 / 6.0) - c * T(1.0 / 6.0); }
  template <class T>
  static T sq(T x) { return x * x; }

  // Combines three candidates p_k with smoothness s_k using ideal weights (0.1, 0.6, 0.3) and
  // Osher & Fedkiw's relative epsilon. The weights c_k / (s_k + eps)^2 are normalised, so scaling
  // s and eps together leaves them unchanged: scale into [0, 1] (keeping the products below in
  // float range) and multiply the fractions through by their denominators (two divisions, not four).
  template <class T>
  static T combine(T p1, T p2, T p3, T s1, T s2, T s3, T max_sq_diff) {
    const T eps = T(1e-6) * max_sq_diff + T(1e-20);
    const T scale = T(1) / (s1 + s2 + s3 + eps);
    const T r1 = sq((s1 + eps) * scale), r2 = sq((s2 + eps) * scale), r3 = sq((s3 + eps) * scale);
    const T a1 = T(0.1) * r2 * r3, a2 = T(0.6) * r1 * r3, a3 = T(0.3) * r1 * r2;
    return (a1 * p1 + a2 * p2 + a3 * p3) / (a1 + a2 + a3);
  }

  // D- reads the differences d0..d4 and D+ the mirrored d5..d1; they share two candidates and
  // two curvature terms, computed once here.
  template <class T, class At>
  static OneSided::Pair<T> derivatives(const At& at, T inv_dx) {
    T d[6];  // d[k] = (v[k-2] - v[k-3]) / dx: the differences across the stencil
    for (int k = 0; k < 6; ++k) d[k] = (at(k - 2) - at(k - 3)) * inv_dx;
    const T c = T(kC);
    const T curv_012 = sq(d[0] - T(2) * d[1] + d[2]), curv_123 = sq(d[1] - T(2) * d[2] + d[3]);
    const T curv_234 = sq(d[2] - T(2) * d[3] + d[4]), curv_345 = sq(d[3] - T(2) * d[4] + d[5]);
    const T shared_mid = poly_mid(d[1], d[2], d[3]);    // D-'s second candidate, D+'s third
    const T shared_right = poly_right(d[2], d[3], d[4]);  // D-'s third candidate, D+'s second
    const T inner_max = std::max(std::max(sq(d[1]), sq(d[2])), std::max(sq(d[3]), sq(d[4])));

    const T minus = combine(poly_left(d[0], d[1], d[2]), shared_mid, shared_right,
                            c * curv_012 + T(0.25) * sq(d[0] - T(4) * d[1] + T(3) * d[2]),
                            c * curv_123 + T(0.25) * sq(d[1] - d[3]),
                            c * curv_234 + T(0.25) * sq(T(3) * d[2] - T(4) * d[3] + d[4]),
                            std::max(inner_max, sq(d[0])));
    const T plus = combine(poly_left(d[5], d[4], d[3]), shared_right, shared_mid,
                           c * curv_345 + T(0.25) * sq(d[5] - T(4) * d[4] + T(3) * d[3]),
                           c * curv_234 + T(0.25) * sq(d[4] - d[2]),
                           c * curv_123 + T(0.25) * sq(T(3) * d[3] - T(4) * d[2] + d[1]),
                           std::max(inner_max, sq(d[5])));
    return {minus, plus};
  }
};

}  // namespace hjspar
