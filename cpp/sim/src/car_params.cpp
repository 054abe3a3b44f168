// CarParams::validate: every field within its physical range, with the field named on failure.
#include <cmath>
#include <stdexcept>
#include <string>

#include "hjspar/car_params.hpp"
#include "hjspar/vehicle.hpp"

namespace hjspar {

namespace {
void require(bool ok, const char* field, const char* expected, double value) {
  if (!ok)
    throw std::invalid_argument(std::string("CarParams.") + field + ": expected " + expected + ", got " +
                                std::to_string(value));
}
void positive(double v, const char* field) { require(std::isfinite(v) && v > 0, field, "a positive number", v); }
void non_negative(double v, const char* field) {
  require(std::isfinite(v) && v >= 0, field, "a number >= 0", v);
}
void fraction(double v, const char* field) {
  require(std::isfinite(v) && v >= 0 && v <= 1, field, "a number in [0, 1]", v);
}
}  // namespace

void CarParams::validate() const {
  positive(mass, "mass");
  positive(yaw_inertia, "yaw_inertia");
  require(cg_to_front > 0 && cg_to_front < vehicle::kWheelbase, "cg_to_front", "a number in (0, wheelbase)",
          cg_to_front);
  non_negative(cg_height, "cg_height");
  positive(track_width, "track_width");
  positive(wheel_radius, "wheel_radius");
  fraction(front_roll_share, "front_roll_share");
  positive(tyre_b, "tyre_b");
  positive(tyre_c, "tyre_c");
  require(std::isfinite(tyre_e) && tyre_e <= 1, "tyre_e", "a number <= 1", tyre_e);
  positive(friction, "friction");
  require(std::isfinite(load_sensitivity) && load_sensitivity >= 0 && load_sensitivity < 0.5, "load_sensitivity",
          "a number in [0, 0.5)", load_sensitivity);
  positive(nominal_wheel_load, "nominal_wheel_load");
  require(std::isfinite(max_longitudinal_grip_share) && max_longitudinal_grip_share > 0 &&
              max_longitudinal_grip_share <= 1,
          "max_longitudinal_grip_share", "a number in (0, 1]", max_longitudinal_grip_share);
  non_negative(air_density, "air_density");
  non_negative(drag_area, "drag_area");
  non_negative(downforce_area, "downforce_area");
  fraction(aero_balance_front, "aero_balance_front");
  non_negative(rolling_resistance, "rolling_resistance");
  positive(max_power, "max_power");
  fraction(brake_bias_front, "brake_bias_front");
  positive(steer_time_constant, "steer_time_constant");
  positive(steer_rate_limit, "steer_rate_limit");
  positive(longitudinal_time_constant, "longitudinal_time_constant");
  require(std::isfinite(blend_speed_lo) && blend_speed_lo > 0, "blend_speed_lo", "a positive number",
          blend_speed_lo);
  require(std::isfinite(blend_speed_hi) && blend_speed_hi > blend_speed_lo, "blend_speed_hi",
          "a number above blend_speed_lo", blend_speed_hi);
  positive(kinematic_relaxation, "kinematic_relaxation");
  non_negative(roll_gradient, "roll_gradient");
  non_negative(pitch_gradient, "pitch_gradient");
  require(substeps >= 1 && substeps <= 1000, "substeps", "an integer in [1, 1000]", substeps);
}

}  // namespace hjspar
