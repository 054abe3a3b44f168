// Race and VectorRace: the L2R episode logic (race.hpp).
#include "hjspar/race.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "hjspar/vehicle.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace hjspar {

namespace {
void require(bool ok, const char* field, const char* expected, double value) {
  if (!ok) {
    std::ostringstream msg;
    msg << "RaceConfig." << field << ": expected " << expected << ", got " << value;
    throw std::invalid_argument(msg.str());
  }
}

// A double in [0, 1) from the top 53 bits: the same on every platform (unlike the standard
// distributions, whose algorithms are implementation-defined).
double unit_interval(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

// The signed difference a - b of two values on a circle of circumference n, in (-n/2, n/2].
double circular_difference(double a, double b, double n) {
  double d = std::fmod(a - b, n);
  if (d > 0.5 * n) d -= n;
  if (d <= -0.5 * n) d += n;
  return d;
}
}  // namespace

const char* to_string(Termination reason) {
  switch (reason) {
    case Termination::kNone: return "none";
    case Termination::kSuccess: return "success";
    case Termination::kOutOfBounds: return "out_of_bounds";
    case Termination::kStuck: return "stuck";
    case Termination::kNotProgressing: return "not_progressing";
  }
  return "none";
}

void RaceConfig::validate() const {
  car.validate();
  require(laps >= 1, "laps", "an integer >= 1", laps);
  require(max_steps >= 1, "max_steps", "an integer >= 1", max_steps);
  require(std::isfinite(index_spacing) && index_spacing > 0.01, "index_spacing", "a spacing above 0.01 m",
          index_spacing);
  require(std::isfinite(centreline_bonus), "centreline_bonus", "a finite number", centreline_bonus);
  require(std::isfinite(bonus_distance) && bonus_distance >= 0, "bonus_distance", "a distance >= 0", bonus_distance);
  require(std::isfinite(out_of_bounds_speed_gain), "out_of_bounds_speed_gain", "a finite number",
          out_of_bounds_speed_gain);
  require(std::isfinite(out_of_bounds_penalty_min), "out_of_bounds_penalty_min", "a finite number",
          out_of_bounds_penalty_min);
  require(std::isfinite(out_of_bounds_penalty_max) && out_of_bounds_penalty_max >= out_of_bounds_penalty_min,
          "out_of_bounds_penalty_max", "a number >= out_of_bounds_penalty_min", out_of_bounds_penalty_max);
  require(out_of_bounds_corners >= 1 && out_of_bounds_corners <= 4, "out_of_bounds_corners", "an integer in [1, 4]",
          out_of_bounds_corners);
  require(stuck_steps >= 1, "stuck_steps", "an integer >= 1", stuck_steps);
  require(progress_check_step >= 0, "progress_check_step", "an integer >= 0", progress_check_step);
  require(min_progress_indices >= 0, "min_progress_indices", "an integer >= 0", min_progress_indices);
  require(start_line_probability >= 0 && start_line_probability <= 1, "start_line_probability",
          "a probability in [0, 1]", start_line_probability);
  require(spawn_poses >= 0, "spawn_poses", "an integer >= 0", spawn_poses);
  require(spawn_poses > 0 || start_line_probability == 1 || !training, "spawn_poses",
          "at least 1 when training spawns away from the start line", spawn_poses);
  require(std::isfinite(spawn_speed) && spawn_speed >= 0, "spawn_speed", "a speed >= 0", spawn_speed);
  require(std::isfinite(track_id), "track_id", "a finite number", track_id);
}

Race::Race(const Track& track, std::shared_ptr<const TrackScene> scene, const RaceConfig& config,
           const CameraOptions& camera)
    : track_(track), scene_(std::move(scene)), config_(config), camera_(camera), car_(config.dynamics, config.car) {
  config_.validate();
  if (!scene_) throw std::invalid_argument("Race: scene must not be null");
  index_count_ = std::max(1, static_cast<int>(std::lround(track_.length() / config_.index_spacing)));
  std::mt19937_64 poses(config_.spawn_seed);
  for (int i = 0; i < config_.spawn_poses; ++i) spawn_s_.push_back(unit_interval(poses) * track_.length());
  recent_progress_.assign(config_.stuck_steps, 0);
  reset_at(0.0, config_.spawn_speed);
}

int Race::index_of(double s) const {
  const double u = s / track_.length() * index_count_;
  return std::clamp(static_cast<int>(std::floor(u)), 0, index_count_ - 1);
}

StepResult Race::reset(std::uint64_t seed) {
  rng_.seed(seed);
  return respawn();
}

StepResult Race::respawn() {
  double s = 0.0;
  if (config_.training) {
    const bool start_line = unit_interval(rng_) < config_.start_line_probability;
    if (!start_line) {
      const int pick = std::min(config_.spawn_poses - 1, static_cast<int>(unit_interval(rng_) * config_.spawn_poses));
      s = spawn_s_[pick];
    }
  }
  return reset_at(s, config_.spawn_speed);
}

StepResult Race::reset_at(double s, double speed) {
  if (!std::isfinite(s)) throw std::invalid_argument("Race.reset_at: s must be finite");
  double x, y;
  track_.position(s, &x, &y);
  car_.reset(x, y, track_.heading(s), speed);
  const TrackProjection p = track_.project(x, y);
  last_s_ = p.s;
  last_index_ = index_of(p.s);
  covered_indices_ = 0;
  lap_start_time_ = 0;
  lap_times_.clear();
  std::fill(recent_progress_.begin(), recent_progress_.end(), 0);
  recent_sum_ = 0;
  last_ = StepResult{};
  measure(last_);
  return last_;
}

std::array<std::array<double, 2>, 4> Race::footprint() const {
  const CarState& st = car_.state();
  const double c = std::cos(st.psi), s = std::sin(st.psi);
  const double a = 0.5 * vehicle::kFootprintLength, b = 0.5 * vehicle::kFootprintWidth;
  auto corner = [&](double along, double left) {
    return std::array<double, 2>{st.x + along * c - left * s, st.y + along * s + left * c};
  };
  return {corner(a, b), corner(a, -b), corner(-a, b), corner(-a, -b)};
}

void Race::measure(StepResult& r) const {
  const CarState& st = car_.state();
  r.lx = track_.signed_distance(st.x, st.y);
  r.corners_off = 0;
  for (const auto& c : footprint())
    if (!(track_.signed_distance(c[0], c[1]) >= 0)) ++r.corners_off;
  r.cost = r.corners_off > 0 ? 1.0 : 0.0;
  const TrackProjection p = track_.project(st.x, st.y);
  r.s = p.s;
  r.lateral = p.lateral;
  r.track_heading = p.heading;
}

StepResult Race::step(double steer, double accel) {
  car_.step(steer, accel);  // validates first: a bad action changes nothing
  StepResult r;
  r.steps = last_.steps + 1;
  measure(r);
  const double length = track_.length();
  r.progress_m = last_.progress_m + circular_difference(r.s, last_s_, length);
  const int index = index_of(r.s);
  r.progress_indices = static_cast<int>(circular_difference(index, last_index_, index_count_));
  last_s_ = r.s;
  last_index_ = index;
  covered_indices_ += r.progress_indices;
  const int slot = (r.steps - 1) % config_.stuck_steps;
  recent_sum_ += r.progress_indices - recent_progress_[slot];
  recent_progress_[slot] = r.progress_indices;

  // Laps: each time the distance covered passes another lap length.
  r.laps_completed = last_.laps_completed;
  const double time = car_.state().time;
  while (r.progress_m >= (r.laps_completed + 1) * length) {
    ++r.laps_completed;
    lap_times_.push_back(time - lap_start_time_);
    lap_start_time_ = time;
  }

  // L2R's "custom" reward.
  r.reward = r.progress_indices;
  if (r.progress_indices > 0 && std::abs(r.lateral) < config_.bonus_distance) r.reward += config_.centreline_bonus;

  if (r.corners_off >= config_.out_of_bounds_corners) {
    r.reason = Termination::kOutOfBounds;
    r.violation = true;
    r.reward -= std::clamp(config_.out_of_bounds_speed_gain * car_.state().speed(), config_.out_of_bounds_penalty_min,
                           config_.out_of_bounds_penalty_max);
  } else if (r.laps_completed >= config_.laps) {
    r.reason = Termination::kSuccess;
  } else if (r.steps >= config_.stuck_steps && recent_sum_ <= 0) {
    r.reason = Termination::kStuck;
  } else if (r.steps == config_.progress_check_step + 1 && covered_indices_ < config_.min_progress_indices) {
    r.reason = Termination::kNotProgressing;
  }
  r.terminated = r.reason != Termination::kNone;
  r.truncated = !r.terminated && r.steps >= config_.max_steps;
  last_ = r;
  return r;
}

void Race::observe(std::uint8_t* image, float* speed, float* l2r_state, std::uint8_t* segmentation) const {
  const CarState& st = car_.state();
  if (image || segmentation) {
    if (image) {
      camera_.render(*scene_, st.x, st.y, st.psi, image, segmentation);
    } else {
      std::vector<std::uint8_t> scratch(static_cast<std::size_t>(camera_.options().width) *
                                        camera_.options().height * 3);
      camera_.render(*scene_, st.x, st.y, st.psi, scratch.data(), segmentation);
    }
  }
  if (speed) *speed = static_cast<float>(st.speed());
  if (l2r_state) car_.l2r_state(config_.track_id, l2r_state);
}

VectorRace::VectorRace(const Track& track, std::shared_ptr<const TrackScene> scene, const RaceConfig& config,
                       const CameraOptions& camera, int count) {
  if (count < 1) throw std::invalid_argument("VectorRace: count must be >= 1, got " + std::to_string(count));
  races_.reserve(count);
  for (int i = 0; i < count; ++i) races_.emplace_back(track, scene, config, camera);
  needs_reset_.assign(count, 0);
  set_threads(0);
}

void VectorRace::set_threads(int threads) {
  if (threads < 0) throw std::invalid_argument("VectorRace: threads must be >= 0, got " + std::to_string(threads));
#ifdef _OPENMP
  threads_ = threads == 0 ? omp_get_max_threads() : threads;
#else
  threads_ = 1;
#endif
}

void VectorRace::reset(const std::uint64_t* seeds, StepResult* results) {
  const int n = size();
#pragma omp parallel for schedule(static) num_threads(threads_) if (n > 1 && threads_ > 1)
  for (int i = 0; i < n; ++i) {
    results[i] = races_[i].reset(seeds[i]);
    needs_reset_[i] = 0;
  }
}

void VectorRace::step(const double* actions, StepResult* results, bool* autoreset) {
  const int n = size();
  for (int i = 0; i < n; ++i) {
    try {
      validate_action(actions[2 * i], actions[2 * i + 1]);
    } catch (const ActionError& e) {
      throw ActionError("env " + std::to_string(i) + ": " + e.what());
    }
  }
#pragma omp parallel for schedule(static) num_threads(threads_) if (n > 1 && threads_ > 1)
  for (int i = 0; i < n; ++i) {
    autoreset[i] = needs_reset_[i] != 0;
    results[i] = autoreset[i] ? races_[i].respawn() : races_[i].step(actions[2 * i], actions[2 * i + 1]);
    needs_reset_[i] = results[i].terminated || results[i].truncated;
  }
}

void VectorRace::observe(std::uint8_t* images, float* speeds, float* states) const {
  const int n = size();
  const CameraOptions& cam = races_[0].camera().options();
  const std::size_t frame = static_cast<std::size_t>(cam.width) * cam.height * 3;
#pragma omp parallel for schedule(static) num_threads(threads_) if (n > 1 && threads_ > 1)
  for (int i = 0; i < n; ++i)
    races_[i].observe(images ? images + i * frame : nullptr, speeds ? speeds + i : nullptr,
                      states ? states + static_cast<std::size_t>(i) * Car::kL2RStateSize : nullptr);
}

}  // namespace hjspar
