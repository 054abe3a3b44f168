// Dynamics models for the level-set solver.
//
// A model is a plain struct with:
//   static constexpr int kStateDim, kControlDim;  static constexpr const char* kName;
//   template <class S, class P> value_t<S> hamiltonian(const S& x, const P& p) const;
//        H(x, p) = max_u <f(x, u), p>: the controls maximise the safety value.
//   template <class S, class PL, class PH, class A>
//   void max_abs_partials(const S& x, const PL& p_lo, const PH& p_hi, A&& alpha) const;
//        alpha[i] >= |dH/dp_i| at x for every costate p in the box [p_lo, p_hi] (which may be
//        unbounded): the Lax-Friedrichs dissipation and, over all costates, the CFL step.
//   template <class T, class S> void optimal_control(const S& x, const T* p, T* u) const;
//        the argmax of the Hamiltonian, in the model's own control order and units.
//   template <class T, class S> void dynamics(const S& x, const T* u, T* dxdt) const;  // f(x, u)
// S is a state accessor (x(i), cos(i), sin(i), value_type); see state.hpp. Costates p and the
// alpha output are indexable (p[i]): plain pointers for point queries, strided views into the
// solver's scratch in grid sweeps (so the sweep's inner loop stays vectorisable). To add a model: write such a
// struct here, list it in HJSPAR_FOR_EACH_DYNAMICS below, and bind its constructor in
// cpp/bindings/register_dynamics.cpp.
#pragma once

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace hjspar {

template <class S>
using value_t = typename S::value_type;

namespace detail {
template <class T>
inline T bang_bang(T switching, T lo, T hi) {  // max over u in [lo, hi] of u * switching
  return std::max(lo * switching, hi * switching);
}
// max |u*(p)| over p in [p_lo, p_hi] for the bang-bang law u* = hi if p > 0, lo if p < 0.
template <class T>
inline T max_abs_bang_bang(T p_lo, T p_hi, T lo, T hi) {
  const T up = std::abs(hi), down = std::abs(lo);
  return p_lo > 0 ? up : (p_hi < 0 ? down : std::max(up, down));
}
inline void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}
}  // namespace detail

// x' = v, v' = a with |a| <= max_accel. State (x, v), control (a).
struct DoubleIntegrator {
  static constexpr int kStateDim = 2;
  static constexpr int kControlDim = 1;
  static constexpr const char* kName = "DoubleIntegrator";
  double max_accel = 1.0;

  explicit DoubleIntegrator(double max_accel_ = 1.0) : max_accel(max_accel_) {
    detail::require(max_accel > 0 && std::isfinite(max_accel), "DoubleIntegrator: max_accel must be positive");
  }
  template <class S, class P>
  value_t<S> hamiltonian(const S& x, const P& p) const {
    using T = value_t<S>;
    return x.x(1) * p[0] + T(max_accel) * std::abs(p[1]);
  }
  template <class S, class PL, class PH, class A>
  void max_abs_partials(const S& x, const PL&, const PH&, A&& alpha) const {
    using T = value_t<S>;
    alpha[0] = std::abs(x.x(1));
    alpha[1] = T(max_accel);
  }
  template <class T, class S>
  void optimal_control(const S&, const T* p, T* u) const {
    u[0] = p[1] >= 0 ? T(max_accel) : T(-max_accel);
  }
  template <class T, class S>
  void dynamics(const S& x, const T* u, T* dxdt) const {
    dxdt[0] = x.x(1);
    dxdt[1] = u[0];
  }
};

// Constant-speed Dubins car: x' = s cos(theta), y' = s sin(theta), theta' = w, |w| <= max_turn_rate.
struct DubinsCar {
  static constexpr int kStateDim = 3;
  static constexpr int kControlDim = 1;
  static constexpr const char* kName = "DubinsCar";
  double speed = 1.0;
  double max_turn_rate = 1.0;

  DubinsCar(double speed_ = 1.0, double max_turn_rate_ = 1.0) : speed(speed_), max_turn_rate(max_turn_rate_) {
    detail::require(std::isfinite(speed), "DubinsCar: speed must be finite");
    detail::require(max_turn_rate > 0 && std::isfinite(max_turn_rate), "DubinsCar: max_turn_rate must be positive");
  }
  template <class S, class P>
  value_t<S> hamiltonian(const S& x, const P& p) const {
    using T = value_t<S>;
    return T(speed) * (x.cos(2) * p[0] + x.sin(2) * p[1]) + T(max_turn_rate) * std::abs(p[2]);
  }
  template <class S, class PL, class PH, class A>
  void max_abs_partials(const S& x, const PL&, const PH&, A&& alpha) const {
    using T = value_t<S>;
    alpha[0] = std::abs(T(speed) * x.cos(2));
    alpha[1] = std::abs(T(speed) * x.sin(2));
    alpha[2] = T(max_turn_rate);
  }
  template <class T, class S>
  void optimal_control(const S&, const T* p, T* u) const {
    u[0] = p[2] >= 0 ? T(max_turn_rate) : T(-max_turn_rate);
  }
  template <class T, class S>
  void dynamics(const S& x, const T* u, T* dxdt) const {
    dxdt[0] = T(speed) * x.cos(2);
    dxdt[1] = T(speed) * x.sin(2);
    dxdt[2] = u[0];
  }
};

// The kinematic car of the SPAR paper (Eq. 7): state (x, y, v, psi), control (a, delta),
//   x' = v cos(psi), y' = v sin(psi), v' = a, psi' = v tan(delta) / L.
// With speed bounds, braking is cut at v_min and throttle at v_max, so v stays in range
// (a car brakes to a stop; it does not reverse). Without them (+-inf) v' = a everywhere.
struct KinematicCar {
  static constexpr int kStateDim = 4;
  static constexpr int kControlDim = 2;
  static constexpr const char* kName = "KinematicCar";
  double wheelbase = 3.0;
  double accel_min = -16.0, accel_max = 6.0;
  double steer_min = -0.35, steer_max = 0.35;
  double speed_min = -INFINITY, speed_max = INFINITY;
  double tan_steer_min = std::tan(-0.35), tan_steer_max = std::tan(0.35);

  KinematicCar(double wheelbase_, double accel_min_, double accel_max_, double steer_min_, double steer_max_,
               double speed_min_ = -INFINITY, double speed_max_ = INFINITY)
      : wheelbase(wheelbase_), accel_min(accel_min_), accel_max(accel_max_), steer_min(steer_min_),
        steer_max(steer_max_), speed_min(speed_min_), speed_max(speed_max_) {
    detail::require(wheelbase > 0 && std::isfinite(wheelbase), "KinematicCar: wheelbase must be positive");
    detail::require(std::isfinite(accel_min) && std::isfinite(accel_max) && accel_min <= accel_max,
                    "KinematicCar: accel_bounds must be finite with lo <= hi");
    detail::require(steer_min <= steer_max && steer_min > -M_PI / 2 && steer_max < M_PI / 2,
                    "KinematicCar: steer_bounds must lie in (-pi/2, pi/2) with lo <= hi");
    detail::require(!(speed_min > speed_max), "KinematicCar: speed_bounds must have lo <= hi");
    tan_steer_min = std::tan(steer_min);
    tan_steer_max = std::tan(steer_max);
  }
  // The acceleration bounds at speed v (cut at the speed limits).
  template <class T>
  T accel_lo(T v) const { return v <= T(speed_min) ? std::max(T(0), T(accel_min)) : T(accel_min); }
  template <class T>
  T accel_hi(T v) const { return v >= T(speed_max) ? std::min(T(0), T(accel_max)) : T(accel_max); }

  template <class S, class P>
  value_t<S> hamiltonian(const S& x, const P& p) const {
    using T = value_t<S>;
    const T v = x.x(2);
    const T yaw_gain = v * p[3] / T(wheelbase);
    return v * (x.cos(3) * p[0] + x.sin(3) * p[1]) + detail::bang_bang(p[2], accel_lo(v), accel_hi(v)) +
           detail::bang_bang(yaw_gain, T(tan_steer_min), T(tan_steer_max));
  }
  // dH/dp_v is the optimal acceleration and dH/dp_psi the optimal yaw gain: where the costate
  // box fixes their sign, only that side's bound applies.
  template <class S, class PL, class PH, class A>
  void max_abs_partials(const S& x, const PL& p_lo, const PH& p_hi, A&& alpha) const {
    using T = value_t<S>;
    const T v = x.x(2);
    alpha[0] = std::abs(v * x.cos(3));
    alpha[1] = std::abs(v * x.sin(3));
    alpha[2] = detail::max_abs_bang_bang(p_lo[2], p_hi[2], accel_lo(v), accel_hi(v));
    const T q_lo = std::min(v * p_lo[3], v * p_hi[3]), q_hi = std::max(v * p_lo[3], v * p_hi[3]);
    alpha[3] = std::abs(v) / T(wheelbase) * detail::max_abs_bang_bang(q_lo, q_hi, T(tan_steer_min), T(tan_steer_max));
  }
  // Eq. 7: brake when dV/dv <= 0, else full throttle; steer to the side that raises V.
  template <class T, class S>
  void optimal_control(const S& x, const T* p, T* u) const {
    const T v = x.x(2);
    u[0] = p[2] <= 0 ? T(accel_min) : T(accel_max);
    u[1] = v * p[3] >= 0 ? T(steer_max) : T(steer_min);
  }
  template <class T, class S>
  void dynamics(const S& x, const T* u, T* dxdt) const {
    const T v = x.x(2);
    dxdt[0] = v * x.cos(3);
    dxdt[1] = v * x.sin(3);
    dxdt[2] = std::clamp(u[0], accel_lo(v), accel_hi(v));
    dxdt[3] = v * std::tan(u[1]) / T(wheelbase);
  }
};

// Every model the solver is instantiated for: X(Type).
#define HJSPAR_FOR_EACH_DYNAMICS(X) X(DoubleIntegrator) X(DubinsCar) X(KinematicCar)

}  // namespace hjspar
