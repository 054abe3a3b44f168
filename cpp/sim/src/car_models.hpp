// Internal: the two car models' control-period updates, called by Car::step (car.cpp).
#pragma once

#include <cmath>

#include "hjspar/car.hpp"

namespace hjspar::detail {

// Both take the command in physical units: front wheel angle (rad) and acceleration (m/s^2),
// advance `state` by one control period and refresh its telemetry fields.
void step_kinematic(const CarParams& params, double steer, double accel, CarState& state);
void step_dynamic(const CarParams& params, double steer, double accel, CarState& state);

// Wheel speeds of free-rolling wheels from the body motion (both models).
void fill_wheel_speeds(const CarParams& params, CarState& state);

inline double wrap_angle(double a) {
  constexpr double kPi = 3.14159265358979323846;
  a = std::remainder(a, 2 * kPi);
  return a <= -kPi ? a + 2 * kPi : a;
}

}  // namespace hjspar::detail
