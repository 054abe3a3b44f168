// The kinematic car: exactly the HJ nominal model (KinematicCar::dynamics, the SPAR paper's
// Eq. 7) with the shared constants of vehicle.hpp and speed_min = 0, integrated with RK4.
#include <algorithm>
#include <cmath>
#include <limits>

#include "car_models.hpp"
#include "hjspar/dynamics.hpp"
#include "hjspar/state.hpp"
#include "hjspar/vehicle.hpp"

namespace hjspar::detail {

namespace {
const KinematicCar& nominal_model() {
  static const KinematicCar model(vehicle::kWheelbase, vehicle::kAccelMin, vehicle::kAccelMax, -vehicle::kMaxSteer,
                                  vehicle::kMaxSteer, 0.0, std::numeric_limits<double>::infinity());
  return model;
}

void derivative(const double* x, const double* u, double* dxdt) {
  nominal_model().dynamics(PointState<double>{x}, u, dxdt);
}
}  // namespace

void step_kinematic(const CarParams& p, double steer, double accel, CarState& s) {
  const double u[2] = {accel, steer};
  double x[4] = {s.x, s.y, s.vx, s.psi};
  const double h = vehicle::kControlPeriod / p.substeps;
  for (int k = 0; k < p.substeps; ++k) {
    double k1[4], k2[4], k3[4], k4[4], tmp[4];
    derivative(x, u, k1);
    for (int i = 0; i < 4; ++i) tmp[i] = x[i] + 0.5 * h * k1[i];
    derivative(tmp, u, k2);
    for (int i = 0; i < 4; ++i) tmp[i] = x[i] + 0.5 * h * k2[i];
    derivative(tmp, u, k3);
    for (int i = 0; i < 4; ++i) tmp[i] = x[i] + h * k3[i];
    derivative(tmp, u, k4);
    for (int i = 0; i < 4; ++i) x[i] += h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    // The exact flow stops at v = 0 (braking is cut there); RK4's stages straddle the kink.
    x[2] = std::max(x[2], 0.0);
  }
  double end_rate[4];
  derivative(x, u, end_rate);
  s.x = x[0];
  s.y = x[1];
  s.vx = x[2];
  s.vy = 0;
  s.psi = wrap_angle(x[3]);
  s.steer = steer;
  s.yaw_rate = end_rate[3];
  s.ax = end_rate[2];
  s.ay = s.vx * s.yaw_rate;
  s.longitudinal_force = p.mass * s.ax;
  // Telemetry only: the drive goes to the rear wheels, braking splits by the brake bias.
  const double force = s.longitudinal_force, r = p.wheel_radius;
  const double drive = std::max(force, 0.0), brake = std::max(-force, 0.0);
  s.wheel_torque = {0.0, 0.0, 0.5 * drive * r, 0.5 * drive * r};
  const double front = 0.5 * brake * p.brake_bias_front * r, rear = 0.5 * brake * (1 - p.brake_bias_front) * r;
  s.wheel_brake = {front, front, rear, rear};
  fill_wheel_speeds(p, s);
}

}  // namespace hjspar::detail
