// Car: the model-independent part (action checks, reset, dispatch, rollouts, L2R telemetry).
#include "hjspar/car.hpp"

#include <cmath>
#include <sstream>

#include "car_models.hpp"
#include "hjspar/vehicle.hpp"

namespace hjspar {

namespace {
constexpr double kGravity = 9.81;

void check_component(double value, const char* name) {
  if (!std::isfinite(value) || value < -1.0 || value > 1.0) {
    std::ostringstream msg;
    msg << "action: " << name << " must be a finite number in [-1, 1], got " << value;
    throw ActionError(msg.str());
  }
}
}  // namespace

CarModel car_model_from_string(const std::string& name) {
  if (name == "kinematic") return CarModel::kKinematic;
  if (name == "dynamic") return CarModel::kDynamic;
  throw std::invalid_argument("dynamics: expected \"dynamic\" or \"kinematic\", got \"" + name + "\"");
}

const char* to_string(CarModel model) { return model == CarModel::kKinematic ? "kinematic" : "dynamic"; }

double CarState::speed() const { return std::hypot(vx, vy); }

void validate_action(double steer, double accel) {
  check_component(steer, "steer (index 0)");
  check_component(accel, "accel (index 1)");
}

Car::Car(CarModel model, const CarParams& params) : model_(model), params_(params) {
  params_.validate();
  reset(0, 0, 0, 0);
}

void Car::reset(double x, double y, double psi, double speed) {
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(psi))
    throw std::invalid_argument("Car.reset: x, y and psi must be finite");
  if (!(speed >= 0) || !std::isfinite(speed))
    throw std::invalid_argument("Car.reset: speed must be finite and >= 0, got " + std::to_string(speed));
  state_ = CarState{};
  steps_ = 0;
  state_.x = x;
  state_.y = y;
  state_.psi = detail::wrap_angle(psi);
  state_.vx = speed;
  detail::fill_wheel_speeds(params_, state_);
}

void Car::step(double steer, double accel) {
  validate_action(steer, accel);
  const double wheel_angle = vehicle::scale_steer(steer);
  const double acceleration = vehicle::scale_accel(accel);
  if (model_ == CarModel::kKinematic)
    detail::step_kinematic(params_, wheel_angle, acceleration, state_);
  else
    detail::step_dynamic(params_, wheel_angle, acceleration, state_);
  ++steps_;
  state_.time = static_cast<double>(steps_) * vehicle::kControlPeriod;
}

void Car::rollout(const double* actions, std::int64_t n, double* states) {
  for (std::int64_t i = 0; i < n; ++i) {
    try {
      validate_action(actions[2 * i], actions[2 * i + 1]);
    } catch (const ActionError& e) {
      throw ActionError("actions row " + std::to_string(i) + ": " + e.what());
    }
  }
  for (std::int64_t i = 0; i < n; ++i) {
    step(actions[2 * i], actions[2 * i + 1]);
    states[4 * i] = state_.x;
    states[4 * i + 1] = state_.y;
    states[4 * i + 2] = state_.speed();
    states[4 * i + 3] = state_.psi;
  }
}

void Car::l2r_state(double track_id, float* out) const {
  const CarState& s = state_;
  const double c = std::cos(s.psi), sn = std::sin(s.psi);
  const double values[kL2RStateSize] = {
      vehicle::normalise_steer(s.steer),
      1.0,
      track_id,
      s.vx * c - s.vy * sn,
      s.vx * sn + s.vy * c,
      0.0,
      s.ax * c - s.ay * sn,
      s.ax * sn + s.ay * c,
      kGravity,
      0.0,
      0.0,
      s.yaw_rate,
      s.psi,
      -s.ax / kGravity * params_.pitch_gradient,
      s.ay / kGravity * params_.roll_gradient,
      s.x,
      s.y,
      0.0,
      s.wheel_speed[0], s.wheel_speed[1], s.wheel_speed[2], s.wheel_speed[3],
      s.wheel_brake[0], s.wheel_brake[1], s.wheel_brake[2], s.wheel_brake[3],
      s.wheel_torque[0], s.wheel_torque[1], s.wheel_torque[2], s.wheel_torque[3],
  };
  for (int i = 0; i < kL2RStateSize; ++i) out[i] = static_cast<float>(values[i]);
}

namespace detail {

void fill_wheel_speeds(const CarParams& p, CarState& s) {
  const double lf = p.cg_to_front, half = 0.5 * p.track_width;
  const double cd = std::cos(s.steer), sd = std::sin(s.steer);
  const double lat_front = s.vy + lf * s.yaw_rate;
  const double left = s.vx - half * s.yaw_rate, right = s.vx + half * s.yaw_rate;
  s.wheel_speed = {(left * cd + lat_front * sd) / p.wheel_radius, (right * cd + lat_front * sd) / p.wheel_radius,
                   left / p.wheel_radius, right / p.wheel_radius};
}

}  // namespace detail
}  // namespace hjspar
