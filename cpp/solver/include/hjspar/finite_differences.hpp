// Upwind one-sided derivative approximations (Osher & Fedkiw, "Level Set Methods", ch. 3).
//
// Each scheme is written per interface, the half-node between nodes i and i+1: it reads the
// stencil v[i+1-W .. i+W] (through `at(j)`, j in [1 - W, W], at(0) = v[i]) and returns the
// right-biased derivative D+ at node i and the left-biased derivative D- at node i+1. The two
// read the same values, and their smoothness indicators are the same set (mirrored), so
// computing them together costs little more than one of them; a sweep evaluates every interface
// once and each node takes its D- and D+ from the interfaces on either side (kCarryInterfaces:
// whether it keeps an interface for the next line along an outer axis rather than computing it
// again, which is cheaper only for first order). Schemes are types,
// so the solver's sweep is compiled once per scheme with no branch in the inner loop.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>

namespace hjspar {

enum class UpwindScheme { kFirstOrder, kENO2, kWENO3, kWENO5 };

template <class T>
struct InterfaceDerivatives {
  T plus_left;    // D+ at node i
  T minus_right;  // D- at node i+1
};

namespace detail {

template <class T>
inline T sq(T x) { return x * x; }

// 2^-floor(log2 x) for a positive normal x, from its exponent bits. Multiplying by it rescales x
// into [1, 2) exactly (no rounding), so it changes no result, only keeps products in range.
template <class T>
inline T inverse_power_of_two(T x) {
  using Bits = std::conditional_t<sizeof(T) == 4, uint32_t, uint64_t>;
  constexpr int kMantissa = std::numeric_limits<T>::digits - 1;
  constexpr Bits kExponentMask = ((Bits(1) << (sizeof(T) * 8 - 1)) - 1) & ~((Bits(1) << kMantissa) - 1);
  constexpr Bits kTwiceBias = Bits(2 * std::numeric_limits<T>::max_exponent - 2) << kMantissa;
  Bits bits;
  std::memcpy(&bits, &x, sizeof(T));
  bits = kTwiceBias - (bits & kExponentMask);
  T out;
  std::memcpy(&out, &bits, sizeof(T));
  return out;
}

// f n1 / d1 and f n2 / d2 with one division (callers keep d1 * d2 well inside the float range).
template <class T>
inline InterfaceDerivatives<T> two_quotients(T n1, T d1, T n2, T d2, T f = T(1)) {
  const T inv = f / (d1 * d2);
  return {n1 * (d2 * inv), n2 * (d1 * inv)};
}

}  // namespace detail

struct FirstOrderScheme {
  static constexpr int kWidth = 1;
  static constexpr bool kCarryInterfaces = false;
  template <class T, class At>
  static InterfaceDerivatives<T> interface(const At& at, T inv_dx) {
    const T d = (at(1) - at(0)) * inv_dx;
    return {d, d};
  }
};

// Second-order ENO: the first difference corrected by the smaller of the two curvatures.
struct ENO2Scheme {
  static constexpr int kWidth = 2;
  static constexpr bool kCarryInterfaces = true;
  template <class T>
  static T min_abs(T a, T b) { return std::abs(a) <= std::abs(b) ? a : b; }
  template <class T, class At>
  static InterfaceDerivatives<T> interface(const At& at, T inv_dx) {
    const T vm1 = at(-1), v0 = at(0), v1 = at(1), v2 = at(2);
    const T curvature = min_abs(vm1 - T(2) * v0 + v1, v0 - T(2) * v1 + v2);
    const T half = T(0.5);
    return {(v1 - v0 - half * curvature) * inv_dx, (v1 - v0 + half * curvature) * inv_dx};
  }
};

// Third-order WENO on the first differences a, b, c across v[i-1..i+2] (b: across the
// interface). D-(i+1) weighs the candidates on (a, b) and (b, c) with ideal weights 1/3 and 2/3;
// D+(i) is its mirror image. Weights c_k / (s_k + eps)^2 are multiplied through by the product
// of both (s_k + eps)^2, after scaling into [1, 2) (see WENO5Scheme).
struct WENO3Scheme {
  static constexpr int kWidth = 2;
  static constexpr bool kCarryInterfaces = true;
  template <class T, class At>
  static InterfaceDerivatives<T> interface(const At& at, T inv_dx) {
    using detail::sq;
    const T a = (at(0) - at(-1)) * inv_dx, b = (at(1) - at(0)) * inv_dx, c = (at(2) - at(1)) * inv_dx;
    const T eps = T(1e-6) * std::max(std::max(sq(a), sq(b)), sq(c)) + T(1e-18);
    const T s0 = sq(b - a), s1 = sq(c - b);
    const T scale = detail::inverse_power_of_two(s0 + s1 + eps);
    const T r0 = sq((s0 + eps) * scale), r1 = sq((s1 + eps) * scale);
    const T half = T(0.5);
    const T minus_num = r1 * (T(1.5) * b - half * a) + T(2) * r0 * (half * (b + c));
    const T plus_num = r0 * (T(1.5) * b - half * c) + T(2) * r1 * (half * (b + a));
    return detail::two_quotients(plus_num, r0 + T(2) * r1, minus_num, r1 + T(2) * r0);
  }
};

// Fifth-order WENO (Jiang & Peng), Osher & Fedkiw eqs. 3.28-3.35, on the first differences
// a..e across v[i-2..i+3] (c: across the interface).
//
// D-(i+1) combines the candidates on (a, b, c), (b, c, d), (c, d, e) with ideal weights
// (0.1, 0.6, 0.3); D+(i) combines their mirror images on (e, d, c), (d, c, b), (c, b, a), whose
// smoothness indicators are the same three in reverse order. Written for few multiplications
// (they dominate the kernel's cost), with every constant factor that the normalisations cancel
// taken out: candidates are kept times 6, smoothness indicators times 4 (and eps with them), and
// the weights c_k / (s_k + eps)^2 are multiplied through by the product of all three
// (s_k + eps)^2, so none needs a division, after scaling s and eps by the power of two that
// brings the largest into [1, 2) (which keeps those degree-8 products in range). eps is Osher & Fedkiw's relative one.
struct WENO5Scheme {
  static constexpr int kWidth = 3;
  static constexpr bool kCarryInterfaces = true;

  template <class T, class At>
  static InterfaceDerivatives<T> interface(const At& at, T inv_dx) {
    using detail::sq;
    // First differences (value units) and their differences.
    const T a = at(-1) - at(-2), b = at(0) - at(-1), c = at(1) - at(0), d = at(2) - at(1), e = at(3) - at(2);
    const T ab = b - a, bc = c - b, cd = d - c, de = e - d;
    // 6 x the candidates: 2a - 7b + 11c, -b + 5c + 2d, 2c + 5d - e, and mirrored.
    const T left = T(11) * c + (T(-7) * b + (a + a)), mid = T(5) * c + ((d + d) - b), right = T(5) * d + ((c + c) - e);
    const T left_m = T(11) * c + (T(-7) * d + (e + e)), mid_m = T(5) * c + ((b + b) - d),
            right_m = T(5) * b + ((c + c) - a);
    // 4 x the smoothness indicators, 13/12 (x - 2y + z)^2 + 1/4 (...)^2 each.
    const T k = T(13.0 / 3.0);
    const T s0 = (k * (bc - ab)) * (bc - ab) + sq(T(3) * bc - ab);
    const T s1 = (k * (cd - bc)) * (cd - bc) + sq(cd + bc);
    const T s2 = (k * (de - cd)) * (de - cd) + sq(de - T(3) * cd);
    const T max_abs = std::max(std::max(std::max(std::abs(a), std::abs(b)), std::max(std::abs(d), std::abs(e))),
                               std::abs(c));
    // 4 x (1e-6 max diff^2 + 1e-20), the diffs in derivative units; the division is loop-invariant.
    const T eps = T(4e-6) * sq(max_abs) + T(4e-20) / sq(inv_dx);
    // The scale is a power of two, so it changes no rounding: any one near 1 / max(s + eps) gives
    // the same bits. Taken from the largest term (two maxes) rather than from their sum (three
    // additions), it comes 7 cycles sooner on the kernel's critical path.
    const T scale = detail::inverse_power_of_two(std::max(std::max(s0, s1), std::max(s2, eps)));
    const T r0 = sq((s0 + eps) * scale), r1 = sq((s1 + eps) * scale), r2 = sq((s2 + eps) * scale);
    // Stencil k's weight: its ideal weight times 10 (1, 6, 3) times the product of the other two r.
    const T w0 = r1 * r2, w1 = T(6) * (r0 * r2), w2 = r0 * r1;
    const T w0_3 = T(3) * w0, w2_3 = T(3) * w2;
    const T minus_num = w0 * left + w1 * mid + w2_3 * right, minus_den = w0 + w1 + w2_3;
    const T plus_num = w2 * left_m + w1 * mid_m + w0_3 * right_m, plus_den = w2 + w1 + w0_3;
    // Each denominator is at least r_max r_mid >= (1e-6 / 85)^2 (r_max >= 1), so their product stays normal.
    return detail::two_quotients(plus_num, plus_den, minus_num, minus_den, inv_dx * T(1.0 / 6.0));
  }
};

}  // namespace hjspar
