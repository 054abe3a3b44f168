// The simulated car: one interface, two models chosen by a constructor argument.
//
//  - CarModel::kKinematic: exactly the HJ nominal model (KinematicCar in dynamics.hpp, the SPAR
//    paper's Eq. 7) with the shared constants of vehicle.hpp and the speed clamped at 0; the
//    command reaches the wheels instantly. A shield computed on that model is exact for it.
//  - CarModel::kDynamic (the default): a dynamic single-track model with Pacejka lateral tyre
//    forces, load-dependent grip, a friction ellipse, load transfer, drag and downforce, power and
//    grip limits on drive and brakes, and a lagged, rate-limited steering actuator (CarParams).
//
// Both take the normalised L2R action [steer, accel] in [-1, 1]^2 once per control period
// (vehicle::kControlPeriod) and integrate it with fixed RK4 sub-steps: deterministic.
//
// Frames: world x, y with heading psi counter-clockwise from +x, wrapped to (-pi, pi]; body frame
// x forward, y left, z up. The reported position is the model's reference point: the point the
// nominal model moves (kinematic) or the centre of gravity (dynamic); the footprint is centred
// on it.
#pragma once

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "hjspar/car_params.hpp"

namespace hjspar {

enum class CarModel { kKinematic, kDynamic };

// "kinematic" or "dynamic"; anything else throws std::invalid_argument.
CarModel car_model_from_string(const std::string& name);
const char* to_string(CarModel model);

// A bad action: not finite or outside [-1, 1].
class ActionError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// Everything the car reports. Wheels are ordered front-left, front-right, rear-left, rear-right.
struct CarState {
  double x = 0, y = 0, psi = 0;     // m, m, rad
  double vx = 0, vy = 0;            // m/s, body-frame velocity of the reference point
  double yaw_rate = 0;              // rad/s
  double steer = 0;                 // rad, actual front wheel angle (after the actuator)
  double longitudinal_force = 0;    // N, delivered drive (+) or brake (-) force request
  double ax = 0, ay = 0;            // m/s^2, body-frame acceleration (without gravity)
  std::array<double, 4> wheel_speed{};   // rad/s, free rolling
  std::array<double, 4> wheel_brake{};   // N m brake torque
  std::array<double, 4> wheel_torque{};  // N m drive torque
  double time = 0;                  // s of simulated time since reset

  double speed() const;  // |v|
};

class Car {
 public:
  static constexpr int kL2RStateSize = 30;

  explicit Car(CarModel model = CarModel::kDynamic, const CarParams& params = {});

  // Places the car on (x, y) with heading psi, rolling straight ahead at `speed` (>= 0 m/s),
  // wheels straight, actuators settled.
  void reset(double x, double y, double psi, double speed = 0.0);
  // One control period with the normalised action; throws ActionError on NaN or |value| > 1.
  void step(double steer, double accel);
  // Steps through n actions (row i: actions[2i] steer, actions[2i + 1] accel) and writes the
  // state after each step to states[4i .. 4i + 3] as (x, y, speed, psi). Every row is checked
  // before the first step: a bad one throws ActionError naming its row and leaves the car as it was.
  void rollout(const double* actions, std::int64_t n, double* states);

  const CarState& state() const { return state_; }
  CarModel model() const { return model_; }
  const CarParams& params() const { return params_; }

  // L2R's 30-value vehicle state, in L2R's order:
  //  [0] steering: actual front wheel angle, normalised by the full lock (-1..1, +1 left)
  //  [1] gear: 1 (a single forward gear, as on an electric race car)
  //  [2] track id (given by the caller)
  //  [3:6] velocity, world frame (vx, vy, 0) m/s
  //  [6:9] acceleration incl. gravity, world frame: (ax, ay, +9.81) m/s^2, what an IMU at rest
  //        on flat ground reads as +g
  //  [9:12] angular velocity (roll rate, pitch rate, yaw rate): (0, 0, r) rad/s, the model is planar
  //  [12] yaw psi, [13] pitch, [14] roll (rad): quasi-static body attitude from the suspension
  //        gradients of CarParams (pitch > 0 nose down under braking, roll > 0 leaning right)
  //  [15:18] position (x, y, 0) m
  //  [18:22] wheel speeds rad/s, [22:26] brake torques N m, [26:30] drive torques N m (FL FR RL RR)
  // The kinematic model has no mass: its torques use CarParams::mass times its acceleration.
  void l2r_state(double track_id, float* out) const;

 private:
  CarModel model_;
  CarParams params_;
  CarState state_;
  long long steps_ = 0;  // since reset: time = steps * control period, without round-off drift
};

// Throws ActionError unless steer and accel are finite and in [-1, 1].
void validate_action(double steer, double accel);

}  // namespace hjspar
