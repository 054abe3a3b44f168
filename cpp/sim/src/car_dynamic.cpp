// The dynamic single-track car (CarParams documents every constant).
//
// State: world position and yaw of the centre of gravity, body velocity (vx, vy), yaw rate, the
// actual front wheel angle and the delivered longitudinal force. Per derivative evaluation:
//  1. actuators: the wheel angle follows the command with a first-order lag and a rate limit,
//     the longitudinal force follows mass * accel command with a first-order lag;
//  2. loads: static weight, aero downforce (split by the aero balance), and quasi-static
//     longitudinal and lateral load transfer from the last sub-step's accelerations;
//  3. longitudinal forces: drive on the rear axle up to the power limit, brakes split by the
//     bias, each axle held by ABS/traction control below a share of its friction limit;
//  4. lateral forces: Pacejka per wheel with load-sensitive friction, summed per axle, and
//     shrunk by the friction ellipse for the longitudinal force the axle carries;
//  5. below blend_speed_hi the derivatives blend into a kinematic single-track model, which
//     alone acts below blend_speed_lo, so nothing is singular at v ~ 0.
// RK4 with CarParams::substeps fixed steps per control period; vx never goes below 0.
#include <algorithm>
#include <cmath>

#include "car_models.hpp"
#include "hjspar/vehicle.hpp"

namespace hjspar::detail {

namespace {
constexpr double kGravity = 9.81;
constexpr int kDim = 8;
enum Index { kX, kY, kPsi, kVx, kVy, kR, kSteer, kForce };

struct Command {
  double steer, force;
};

// Forces of one evaluation, kept for the telemetry and the next sub-step's load transfer.
struct Forces {
  double front_x = 0, rear_x = 0;  // N along each wheel's own axis
  double ax = 0, ay = 0;           // body-frame acceleration
};

double smoothstep(double lo, double hi, double v) {
  const double t = std::clamp((v - lo) / (hi - lo), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

double pacejka(const CarParams& p, double slip, double load) {
  const double mu = p.friction * std::max(0.2, 1 - p.load_sensitivity * (load - p.nominal_wheel_load) /
                                                     p.nominal_wheel_load);
  const double bx = p.tyre_b * slip;
  return mu * load * std::sin(p.tyre_c * std::atan(bx - p.tyre_e * (bx - std::atan(bx))));
}

double friction_limit(const CarParams& p, double load) {
  return p.friction * std::max(0.2, 1 - p.load_sensitivity * (load - p.nominal_wheel_load) / p.nominal_wheel_load) *
         load;
}

class Model {
 public:
  Model(const CarParams& p, Command command, double ax_prev, double ay_prev)
      : p_(p), cmd_(command), ax_prev_(ax_prev), ay_prev_(ay_prev) {
    lf_ = p.cg_to_front;
    lr_ = vehicle::kWheelbase - lf_;
  }

  void derivative(const double* s, double* ds, Forces* out) const {
    const double vx = std::max(s[kVx], 0.0), vy = s[kVy], r = s[kR], delta = s[kSteer], force = s[kForce];
    const double m = p_.mass, L = vehicle::kWheelbase;

    ds[kSteer] = std::clamp((cmd_.steer - delta) / p_.steer_time_constant, -p_.steer_rate_limit, p_.steer_rate_limit);
    ds[kForce] = (cmd_.force - force) / p_.longitudinal_time_constant;

    const double q = 0.5 * p_.air_density * vx * vx;
    const double drag = q * p_.drag_area, down = q * p_.downforce_area;
    const double transfer_x = m * ax_prev_ * p_.cg_height / L;
    const double front_load = std::max(0.0, m * kGravity * lr_ / L + down * p_.aero_balance_front - transfer_x);
    const double rear_load = std::max(0.0, m * kGravity * lf_ / L + down * (1 - p_.aero_balance_front) + transfer_x);
    const double transfer_y = m * ay_prev_ * p_.cg_height / p_.track_width;  // moves load to the right in a left turn
    const double df = p_.front_roll_share * transfer_y, dr = (1 - p_.front_roll_share) * transfer_y;
    const double fl = std::max(0.0, 0.5 * front_load - df), fr = std::max(0.0, 0.5 * front_load + df);
    const double rl = std::max(0.0, 0.5 * rear_load - dr), rr = std::max(0.0, 0.5 * rear_load + dr);
    const double front_cap = friction_limit(p_, fl) + friction_limit(p_, fr);
    const double rear_cap = friction_limit(p_, rl) + friction_limit(p_, rr);

    double fx_front = 0, fx_rear = 0;
    if (force >= 0) {
      fx_rear = std::min(force, p_.max_power / std::max(vx, 1.0));
    } else {
      fx_front = p_.brake_bias_front * force;
      fx_rear = (1 - p_.brake_bias_front) * force;
    }
    const double share = p_.max_longitudinal_grip_share;
    fx_front = std::clamp(fx_front, -share * front_cap, share * front_cap);
    fx_rear = std::clamp(fx_rear, -share * rear_cap, share * rear_cap);

    const double vx_safe = std::max(vx, 0.1);
    const double slip_front = delta - std::atan2(vy + lf_ * r, vx_safe);
    const double slip_rear = -std::atan2(vy - lr_ * r, vx_safe);
    const double ellipse_front = std::sqrt(std::max(0.0, 1 - sq(fx_front / std::max(front_cap, 1.0))));
    const double ellipse_rear = std::sqrt(std::max(0.0, 1 - sq(fx_rear / std::max(rear_cap, 1.0))));
    const double fy_front = ellipse_front * (pacejka(p_, slip_front, fl) + pacejka(p_, slip_front, fr));
    const double fy_rear = ellipse_rear * (pacejka(p_, slip_rear, rl) + pacejka(p_, slip_rear, rr));

    const double roll = p_.rolling_resistance * (front_load + rear_load) * std::min(1.0, vx / 0.5);
    const double cd = std::cos(delta), sd = std::sin(delta);
    const double front_lat_body = fy_front * cd + fx_front * sd;
    const double dvx_dyn = (fx_rear + fx_front * cd - fy_front * sd - drag - roll) / m + vy * r;
    const double dvy_dyn = (fy_rear + front_lat_body) / m - vx * r;
    const double dr_dyn = (lf_ * front_lat_body - lr_ * fy_rear) / p_.yaw_inertia;

    // Kinematic single-track at the CG: the body follows the wheels without slip.
    const double yaw_kin = vx * std::tan(delta) / L;
    const double dvx_kin = (fx_rear + fx_front - drag - roll) / m;
    const double dvy_kin = (yaw_kin * lr_ - vy) / p_.kinematic_relaxation;
    const double dr_kin = (yaw_kin - r) / p_.kinematic_relaxation;

    const double w = smoothstep(p_.blend_speed_lo, p_.blend_speed_hi, vx);
    ds[kVx] = w * dvx_dyn + (1 - w) * dvx_kin;
    if (s[kVx] <= 0 && ds[kVx] < 0) ds[kVx] = 0;  // at rest, brakes and drag hold; they never push back
    ds[kVy] = w * dvy_dyn + (1 - w) * dvy_kin;
    ds[kR] = w * dr_dyn + (1 - w) * dr_kin;
    const double c = std::cos(s[kPsi]), sn = std::sin(s[kPsi]);
    ds[kX] = vx * c - vy * sn;
    ds[kY] = vx * sn + vy * c;
    ds[kPsi] = r;
    if (out) {
      out->front_x = fx_front;
      out->rear_x = fx_rear;
      out->ax = ds[kVx] - vy * r;
      out->ay = ds[kVy] + vx * r;
    }
  }

 private:
  static double sq(double v) { return v * v; }
  const CarParams& p_;
  Command cmd_;
  double ax_prev_, ay_prev_;
  double lf_, lr_;
};
}  // namespace

void step_dynamic(const CarParams& p, double steer, double accel, CarState& st) {
  const Command command{steer, p.mass * accel};
  double s[kDim] = {st.x, st.y, st.psi, st.vx, st.vy, st.yaw_rate, st.steer, st.longitudinal_force};
  const double h = vehicle::kControlPeriod / p.substeps;
  Forces forces;
  double ax = st.ax, ay = st.ay;
  for (int k = 0; k < p.substeps; ++k) {
    const Model model(p, command, ax, ay);
    double k1[kDim], k2[kDim], k3[kDim], k4[kDim], tmp[kDim];
    model.derivative(s, k1, &forces);
    for (int i = 0; i < kDim; ++i) tmp[i] = s[i] + 0.5 * h * k1[i];
    model.derivative(tmp, k2, nullptr);
    for (int i = 0; i < kDim; ++i) tmp[i] = s[i] + 0.5 * h * k2[i];
    model.derivative(tmp, k3, nullptr);
    for (int i = 0; i < kDim; ++i) tmp[i] = s[i] + h * k3[i];
    model.derivative(tmp, k4, nullptr);
    for (int i = 0; i < kDim; ++i) s[i] += h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    if (s[kVx] <= 0) {  // a car brakes to a stop; it does not reverse
      s[kVx] = 0;
      s[kVy] = 0;
      s[kR] = 0;
    }
    s[kPsi] = wrap_angle(s[kPsi]);
    ax = forces.ax;  // the next sub-step's load transfer lags by one sub-step (10 ms)
    ay = forces.ay;
  }
  {  // telemetry at the end of the period
    double rate[kDim];
    Model(p, command, ax, ay).derivative(s, rate, &forces);
    ax = forces.ax;
    ay = forces.ay;
  }
  st.x = s[kX];
  st.y = s[kY];
  st.psi = s[kPsi];
  st.vx = s[kVx];
  st.vy = s[kVy];
  st.yaw_rate = s[kR];
  st.steer = s[kSteer];
  st.longitudinal_force = s[kForce];
  st.ax = ax;
  st.ay = ay;
  const double r = p.wheel_radius;
  const double drive = std::max(forces.rear_x, 0.0);
  st.wheel_torque = {0.0, 0.0, 0.5 * drive * r, 0.5 * drive * r};
  const double front_brake = 0.5 * std::max(-forces.front_x, 0.0) * r;
  const double rear_brake = 0.5 * std::max(-forces.rear_x, 0.0) * r;
  st.wheel_brake = {front_brake, front_brake, rear_brake, rear_brake};
  fill_wheel_speeds(p, st);
}

}  // namespace hjspar::detail
