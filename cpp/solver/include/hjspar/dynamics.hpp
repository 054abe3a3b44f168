// Dynamics models for the level-set solver.
//
// A model is a plain struct with:
//   static constexpr int kStateDim, kControlDim, kDisturbanceDim;  static constexpr const char* kName;
//   template <class S, class P> value_t<S> hamiltonian(const S& x, const P& p) const;
//        H(x, p) = max_u min_d <f(x, u, d), p>: the controls maximise the safety value, the
//        disturbance (in a box; kDisturbanceDim may be 0) minimises it.
//   template <class S, class PL, class PH, class A>
//   void max_abs_partials(const S& x, const PL& p_lo, const PH& p_hi, A&& alpha) const;
//        alpha[i] >= |dH/dp_i| at x for every costate p in the box [p_lo, p_hi] (which may be
//        unbounded), the disturbance's share included: the Lax-Friedrichs dissipation and, over
//        all costates, the CFL step.
//   template <class T, class S> void optimal_control(const S& x, const T* p, T* u) const;
//        the argmax of the Hamiltonian, in the model's own control order and units.
//   template <class T, class S> void worst_disturbance(const S& x, const T* p, T* d) const;
//        the disturbance's argmin (nothing to write when kDisturbanceDim is 0).
//   template <class T, class S> void dynamics(const S& x, const T* u, T* dxdt) const;  // f(x, u, 0)
//   template <class T, class S> void dynamics(const S& x, const T* u, const T* d, T* dxdt) const;
//   static constexpr int kFirstStateAxis (optional): hamiltonian and max_abs_partials read the
//        state only on axes >= it. Where those are the grid's last two axes, the solver computes
//        the global Lax-Friedrichs coefficients once per solve and sweeps first order by planes.
//   static constexpr bool kHighOrderByPlanes (optional, default true): with kFirstStateAxis as
//        above, the higher-order schemes sweep by planes too.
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
// min over d in [lo, hi] of d * switching: the disturbance's share of the Hamiltonian.
template <class T>
inline T worst_case(T switching, T lo, T hi) {
  return std::min(lo * switching, hi * switching);
}
// The worst disturbance for a switching function (lo where it is positive).
template <class T>
inline T worst_case_argmin(T switching, T lo, T hi) {
  return switching >= 0 ? lo : hi;
}
inline void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}
}  // namespace detail

// x' = v, v' = a with |a| <= max_accel. State (x, v), control (a).
struct DoubleIntegrator {
  static constexpr int kStateDim = 2;
  static constexpr int kControlDim = 1;
  static constexpr int kDisturbanceDim = 0;
  static constexpr const char* kName = "DoubleIntegrator";
  static constexpr int kFirstStateAxis = 1;  // H reads v only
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
  void worst_disturbance(const S&, const T*, T*) const {}
  template <class T, class S>
  void dynamics(const S& x, const T* u, T* dxdt) const {
    dxdt[0] = x.x(1);
    dxdt[1] = u[0];
  }
  template <class T, class S>
  void dynamics(const S& x, const T* u, const T*, T* dxdt) const { dynamics(x, u, dxdt); }
};

// Constant-speed Dubins car: x' = s cos(theta), y' = s sin(theta), theta' = w, |w| <= max_turn_rate.
struct DubinsCar {
  static constexpr int kStateDim = 3;
  static constexpr int kControlDim = 1;
  static constexpr int kDisturbanceDim = 0;
  static constexpr const char* kName = "DubinsCar";
  static constexpr int kFirstStateAxis = 2;  // H reads theta only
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
  void worst_disturbance(const S&, const T*, T*) const {}
  template <class T, class S>
  void dynamics(const S& x, const T* u, T* dxdt) const {
    dxdt[0] = T(speed) * x.cos(2);
    dxdt[1] = T(speed) * x.sin(2);
    dxdt[2] = u[0];
  }
  template <class T, class S>
  void dynamics(const S& x, const T* u, const T*, T* dxdt) const { dynamics(x, u, dxdt); }
};

// The kinematic car of the SPAR paper (Eq. 7): state (x, y, v, psi), control (a, delta),
//   x' = v cos(psi) - w sin(psi), y' = v sin(psi) + w cos(psi), v' = a + d_a, psi' = v tan(delta) / L + d_psi,
// with a disturbance (d_a, d_psi, w) in a box: additive errors of v' and psi' and a lateral
// velocity w (all zero by default, the nominal model). Each bound may grow with speed: the box at
// speed v is [lo + |v| lo_per_speed, hi + |v| hi_per_speed] (a yaw-rate error per m/s is a
// curvature error, a lateral velocity per m/s a sideslip angle). With speed bounds, braking is cut at
// v_min and throttle at v_max, and so is the disturbance's push past them, so v stays in range
// (a car brakes to a stop; it does not reverse); at v_min d_a is also at most max(0, its lo): an
// error of the acceleration does not set a braked car at rest rolling. Without them (+-inf)
// v' = a + d_a everywhere.
//
// kDisturbed = false is the same car with the disturbance terms compiled out: the solver runs it
// when the box is zero (see with_solver_model), so nominal values are bit for bit what they were
// before the model had a disturbance.
namespace detail {
// The growth of the kinematic car's disturbance box per m/s of |v| (1/s, rad/m, rad). The
// nominal car (kDisturbed = false) has none as static zeros, so its layout, and the code the
// solver's sweeps compile to, stay what they were before the box could grow with speed.
template <bool kWithSlopes>
struct DisturbanceSlopes {
  double accel_dist_min_per_speed = 0, accel_dist_max_per_speed = 0;
  double yaw_dist_min_per_speed = 0, yaw_dist_max_per_speed = 0;
  double lateral_dist_min_per_speed = 0, lateral_dist_max_per_speed = 0;
};
template <>
struct DisturbanceSlopes<false> {
  static constexpr double accel_dist_min_per_speed = 0, accel_dist_max_per_speed = 0;
  static constexpr double yaw_dist_min_per_speed = 0, yaw_dist_max_per_speed = 0;
  static constexpr double lateral_dist_min_per_speed = 0, lateral_dist_max_per_speed = 0;
};
}  // namespace detail

template <bool kDisturbed>
struct BasicKinematicCar : detail::DisturbanceSlopes<kDisturbed> {
  static constexpr int kStateDim = 4;
  static constexpr int kControlDim = 2;
  static constexpr int kDisturbanceDim = 3;
  static constexpr const char* kName = "KinematicCar";
  static constexpr int kFirstStateAxis = 2;  // H reads (v, psi) only
  // The disturbance bounds branch on v, which varies across a (v, psi) plane: the plane sweep's
  // update loop would stay scalar, where the line sweep's (one v per line) vectorises.
  static constexpr bool kHighOrderByPlanes = !kDisturbed;
  double wheelbase = 3.0;
  double accel_min = -16.0, accel_max = 6.0;
  double steer_min = -0.35, steer_max = 0.35;
  double speed_min = -INFINITY, speed_max = INFINITY;
  double tan_steer_min = std::tan(-0.35), tan_steer_max = std::tan(0.35);
  // The disturbance box: [lo, hi] of d_a (m/s^2), d_psi (rad/s) and w (m/s).
  double accel_dist_min = 0, accel_dist_max = 0;
  double yaw_dist_min = 0, yaw_dist_max = 0;
  double lateral_dist_min = 0, lateral_dist_max = 0;
  // Their growth per m/s of |v| (detail::DisturbanceSlopes).
  using Slopes = detail::DisturbanceSlopes<kDisturbed>;
  using Slopes::accel_dist_max_per_speed;
  using Slopes::accel_dist_min_per_speed;
  using Slopes::lateral_dist_max_per_speed;
  using Slopes::lateral_dist_min_per_speed;
  using Slopes::yaw_dist_max_per_speed;
  using Slopes::yaw_dist_min_per_speed;

  BasicKinematicCar(double wheelbase_, double accel_min_, double accel_max_, double steer_min_, double steer_max_,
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
  template <bool kOther>
  explicit BasicKinematicCar(const BasicKinematicCar<kOther>& other)
      : wheelbase(other.wheelbase), accel_min(other.accel_min), accel_max(other.accel_max),
        steer_min(other.steer_min), steer_max(other.steer_max), speed_min(other.speed_min),
        speed_max(other.speed_max), tan_steer_min(other.tan_steer_min), tan_steer_max(other.tan_steer_max),
        accel_dist_min(other.accel_dist_min), accel_dist_max(other.accel_dist_max),
        yaw_dist_min(other.yaw_dist_min), yaw_dist_max(other.yaw_dist_max),
        lateral_dist_min(other.lateral_dist_min), lateral_dist_max(other.lateral_dist_max) {
    if constexpr (kDisturbed) {
      this->accel_dist_min_per_speed = other.accel_dist_min_per_speed;
      this->accel_dist_max_per_speed = other.accel_dist_max_per_speed;
      this->yaw_dist_min_per_speed = other.yaw_dist_min_per_speed;
      this->yaw_dist_max_per_speed = other.yaw_dist_max_per_speed;
      this->lateral_dist_min_per_speed = other.lateral_dist_min_per_speed;
      this->lateral_dist_max_per_speed = other.lateral_dist_max_per_speed;
    }
  }

  // The same car with the disturbance box [lo, hi] of (d_a, d_psi, w), growing by
  // [lo_per_speed, hi_per_speed] per m/s of |v| (null: constant boxes).
  BasicKinematicCar with_disturbance(const double* lo, const double* hi, const double* lo_per_speed = nullptr,
                                     const double* hi_per_speed = nullptr) const {
    const char* names[3] = {"accel_disturbance", "yaw_rate_disturbance", "lateral_velocity_disturbance"};
    const double zero[3] = {0, 0, 0};
    const double* slo = lo_per_speed ? lo_per_speed : zero;
    const double* shi = hi_per_speed ? hi_per_speed : zero;
    for (int i = 0; i < 3; ++i) {
      detail::require(std::isfinite(lo[i]) && std::isfinite(hi[i]) && lo[i] <= hi[i],
                      std::string("KinematicCar: ") + names[i] + " must be finite with lo <= hi");
      detail::require(std::isfinite(slo[i]) && std::isfinite(shi[i]) && slo[i] <= shi[i],
                      std::string("KinematicCar: ") + names[i] + "_per_speed must be finite with lo <= hi");
    }
    BasicKinematicCar car = *this;
    car.accel_dist_min = lo[0], car.accel_dist_max = hi[0];
    car.yaw_dist_min = lo[1], car.yaw_dist_max = hi[1];
    car.lateral_dist_min = lo[2], car.lateral_dist_max = hi[2];
    if constexpr (kDisturbed) {
      car.accel_dist_min_per_speed = slo[0], car.accel_dist_max_per_speed = shi[0];
      car.yaw_dist_min_per_speed = slo[1], car.yaw_dist_max_per_speed = shi[1];
      car.lateral_dist_min_per_speed = slo[2], car.lateral_dist_max_per_speed = shi[2];
    } else {
      for (int i = 0; i < 3; ++i)
        detail::require(slo[i] == 0 && shi[i] == 0, "KinematicCar: the nominal car has no disturbance");
    }
    return car;
  }
  bool has_disturbance() const {
    return accel_dist_min != 0 || accel_dist_max != 0 || yaw_dist_min != 0 || yaw_dist_max != 0 ||
           lateral_dist_min != 0 || lateral_dist_max != 0 || accel_dist_min_per_speed != 0 ||
           accel_dist_max_per_speed != 0 || yaw_dist_min_per_speed != 0 || yaw_dist_max_per_speed != 0 ||
           lateral_dist_min_per_speed != 0 || lateral_dist_max_per_speed != 0;
  }
  // The acceleration bounds at speed v (cut at the speed limits), and the same for d_a.
  template <class T>
  T accel_lo(T v) const { return v <= T(speed_min) ? std::max(T(0), T(accel_min)) : T(accel_min); }
  template <class T>
  T accel_hi(T v) const { return v >= T(speed_max) ? std::min(T(0), T(accel_max)) : T(accel_max); }
  template <class T>
  T accel_dist_lo(T v) const {
    const T lo = T(accel_dist_min) + std::abs(v) * T(accel_dist_min_per_speed);
    return v <= T(speed_min) ? std::max(T(0), lo) : lo;
  }
  template <class T>
  T accel_dist_hi(T v) const {
    const T hi = T(accel_dist_max) + std::abs(v) * T(accel_dist_max_per_speed);
    if (v <= T(speed_min)) return std::max(T(0), T(accel_dist_min));  // at rest: no push forward either
    return v >= T(speed_max) ? std::min(T(0), hi) : hi;
  }
  // The yaw-rate and lateral-velocity boxes at speed v.
  template <class T>
  T yaw_dist_lo(T v) const { return T(yaw_dist_min) + std::abs(v) * T(yaw_dist_min_per_speed); }
  template <class T>
  T yaw_dist_hi(T v) const { return T(yaw_dist_max) + std::abs(v) * T(yaw_dist_max_per_speed); }
  template <class T>
  T lateral_dist_lo(T v) const { return T(lateral_dist_min) + std::abs(v) * T(lateral_dist_min_per_speed); }
  template <class T>
  T lateral_dist_hi(T v) const { return T(lateral_dist_max) + std::abs(v) * T(lateral_dist_max_per_speed); }

  template <class S, class P>
  value_t<S> hamiltonian(const S& x, const P& p) const {
    using T = value_t<S>;
    const T v = x.x(2);
    const T yaw_gain = v * p[3] / T(wheelbase);
    const T nominal = v * (x.cos(3) * p[0] + x.sin(3) * p[1]) + detail::bang_bang(p[2], accel_lo(v), accel_hi(v)) +
                      detail::bang_bang(yaw_gain, T(tan_steer_min), T(tan_steer_max));
    if constexpr (!kDisturbed) {
      return nominal;
    } else {
      const T lateral = x.cos(3) * p[1] - x.sin(3) * p[0];
      return nominal + detail::worst_case(p[2], accel_dist_lo(v), accel_dist_hi(v)) +
             detail::worst_case(p[3], yaw_dist_lo(v), yaw_dist_hi(v)) +
             detail::worst_case(lateral, lateral_dist_lo(v), lateral_dist_hi(v));
    }
  }
  // dH/dp_v is the optimal acceleration plus the worst d_a and dH/dp_psi the optimal yaw gain
  // plus the worst d_psi: where the costate box fixes their sign, only that side's bound applies
  // (the disturbance takes the side opposite the control's). w enters x' and y' through the
  // heading, bounded by its largest magnitude.
  template <class S, class PL, class PH, class A>
  void max_abs_partials(const S& x, const PL& p_lo, const PH& p_hi, A&& alpha) const {
    using T = value_t<S>;
    const T v = x.x(2);
    alpha[0] = std::abs(v * x.cos(3));
    alpha[1] = std::abs(v * x.sin(3));
    alpha[2] = detail::max_abs_bang_bang(p_lo[2], p_hi[2], accel_lo(v), accel_hi(v));
    const T q_lo = std::min(v * p_lo[3], v * p_hi[3]), q_hi = std::max(v * p_lo[3], v * p_hi[3]);
    alpha[3] = std::abs(v) / T(wheelbase) * detail::max_abs_bang_bang(q_lo, q_hi, T(tan_steer_min), T(tan_steer_max));
    if constexpr (kDisturbed) {
      const T lateral = std::max(std::abs(lateral_dist_lo(v)), std::abs(lateral_dist_hi(v)));
      alpha[0] += lateral * std::abs(x.sin(3));
      alpha[1] += lateral * std::abs(x.cos(3));
      alpha[2] += detail::max_abs_bang_bang(p_lo[2], p_hi[2], accel_dist_hi(v), accel_dist_lo(v));
      alpha[3] += detail::max_abs_bang_bang(p_lo[3], p_hi[3], yaw_dist_hi(v), yaw_dist_lo(v));
    }
  }
  // Eq. 7: brake when dV/dv <= 0, else full throttle; steer to the side that raises V.
  template <class T, class S>
  void optimal_control(const S& x, const T* p, T* u) const {
    const T v = x.x(2);
    u[0] = p[2] <= 0 ? T(accel_min) : T(accel_max);
    u[1] = v * p[3] >= 0 ? T(steer_max) : T(steer_min);
  }
  // The disturbance pushes against the costate: (d_a, d_psi, w) at the side that lowers V.
  template <class T, class S>
  void worst_disturbance(const S& x, const T* p, T* d) const {
    const T v = x.x(2);
    d[0] = detail::worst_case_argmin(p[2], accel_dist_lo(v), accel_dist_hi(v));
    d[1] = detail::worst_case_argmin(p[3], yaw_dist_lo(v), yaw_dist_hi(v));
    d[2] = detail::worst_case_argmin(x.cos(3) * p[1] - x.sin(3) * p[0], lateral_dist_lo(v), lateral_dist_hi(v));
  }
  template <class T, class S>
  void dynamics(const S& x, const T* u, T* dxdt) const {
    const T v = x.x(2);
    dxdt[0] = v * x.cos(3);
    dxdt[1] = v * x.sin(3);
    dxdt[2] = std::clamp(u[0], accel_lo(v), accel_hi(v));
    dxdt[3] = v * std::tan(u[1]) / T(wheelbase);
  }
  template <class T, class S>
  void dynamics(const S& x, const T* u, const T* d, T* dxdt) const {
    dynamics(x, u, dxdt);
    const T v = x.x(2);
    T d_a = d[0];  // cut at the speed limits, like the throttle and brake
    if (v <= T(speed_min)) d_a = std::clamp(d_a, T(0), accel_dist_hi(v));
    if (v >= T(speed_max)) d_a = std::min(d_a, T(0));
    dxdt[0] -= d[2] * x.sin(3);
    dxdt[1] += d[2] * x.cos(3);
    dxdt[2] += d_a;
    dxdt[3] += d[1];
  }
};
using KinematicCar = BasicKinematicCar<true>;

// The model a solve sweeps with: the model itself, or for a car with a zero disturbance box the
// car with the disturbance compiled out. fn(model) runs the solve.
template <class Model, class Fn>
auto with_solver_model(const Model& model, Fn&& fn) {
  return fn(model);
}
template <class Fn>
auto with_solver_model(const KinematicCar& car, Fn&& fn) {
  return car.has_disturbance() ? fn(car) : fn(BasicKinematicCar<false>(car));
}

// Every model the solver is instantiated for: X(Type).
#define HJSPAR_FOR_EACH_DYNAMICS(X) X(DoubleIntegrator) X(DubinsCar) X(KinematicCar)

}  // namespace hjspar
