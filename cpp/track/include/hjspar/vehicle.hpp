// The one place for the car constants that the HJ nominal model and the simulator share
// (shared/L2R_TASK.md, "hjspar's choices" and "Car, actions, control rate"). It sits in the track
// layer, the lowest that uses it: the circuit value lookup (track_value.hpp) answers its safe
// control in the simulator's normalised action units.
#pragma once

namespace hjspar::vehicle {

constexpr double kWheelbase = 3.0;          // m (the SPAR paper's L)
constexpr double kMaxSteer = 0.35;          // rad front-wheel angle at full lock; +1 steer = left
constexpr double kAccelMin = -16.0;         // m/s^2, normalised accel -1 (full braking)
constexpr double kAccelMax = 6.0;           // m/s^2, normalised accel +1 (full throttle)
constexpr double kFootprintLength = 3.0;    // m, footprint rectangle along the heading
constexpr double kFootprintWidth = 1.68;    // m
constexpr double kControlPeriod = 0.1;      // s between actions

// L2R's piecewise action scaling: positive values times the max, negative times |min|.
inline double scale_accel(double normalised) {
  return normalised >= 0 ? normalised * kAccelMax : -normalised * kAccelMin;
}
inline double scale_steer(double normalised) { return normalised * kMaxSteer; }
inline double normalise_accel(double accel) { return accel >= 0 ? accel / kAccelMax : -accel / kAccelMin; }
inline double normalise_steer(double steer) { return steer / kMaxSteer; }

}  // namespace hjspar::vehicle
