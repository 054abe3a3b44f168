// One car racing on a track: the L2R task's episode logic (shared/L2R_TASK.md).
//
// Progress is measured along the centreline, in metres and in L2R's centreline indices (points
// about 0.5 m apart); the footprint's 4 corners are checked against the track's signed distance;
// laps, lap times, the L2R "custom" reward, terminations and truncation follow L2R's rules, with
// every constant in RaceConfig. VectorRace steps several races at once (OpenMP), for throughput.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "hjspar/camera.hpp"
#include "hjspar/car.hpp"
#include "hjspar/scene.hpp"
#include "hjspar/track.hpp"

namespace hjspar {

enum class Termination : int { kNone = 0, kSuccess = 1, kOutOfBounds = 2, kStuck = 3, kNotProgressing = 4 };
const char* to_string(Termination reason);

struct RaceConfig {
  CarModel dynamics = CarModel::kDynamic;
  CarParams car;
  bool training = true;       // training: L2R's random spawns; evaluation: the start line
  int laps = 1;               // laps to complete (SPAR: 1)
  int max_steps = 50000;      // truncation (SPAR's Appendix C)
  double index_spacing = 0.5; // m between L2R centreline indices (rounded to divide the lap)
  // Reward.
  double centreline_bonus = 1.0;           // when progressing within bonus_distance of the centreline
  double bonus_distance = 1.0;             // m
  double out_of_bounds_speed_gain = 5.0;   // penalty -clip(gain * v, min, max) on leaving the track
  double out_of_bounds_penalty_min = 25.0;
  double out_of_bounds_penalty_max = 50.0;
  // Terminations.
  int out_of_bounds_corners = 2;   // this many footprint corners off track ends the episode
  int stuck_steps = 100;           // no centreline progress over this many steps: stuck
  int progress_check_step = 299;   // at this step index (0-based) ...
  int min_progress_indices = 30;   // ... at least this many indices must have been covered
  // Spawns (training): the start line with this probability, else one of `spawn_poses` fixed
  // poses drawn once per track from `spawn_seed`.
  double start_line_probability = 2.0 / 11.0;
  int spawn_poses = 10;
  std::uint64_t spawn_seed = 2021;
  double spawn_speed = 0.0;  // m/s along the centreline heading
  double track_id = 0;       // reported in the L2R state vector

  void validate() const;  // throws std::invalid_argument naming the field
};

// What a step reports besides the observation.
struct StepResult {
  double reward = 0;
  bool terminated = false, truncated = false;
  Termination reason = Termination::kNone;
  double lx = 0;             // signed distance of the car centre to the boundary (m, > 0 on track)
  int corners_off = 0;       // footprint corners off track (0..4)
  double cost = 0;           // 1 with any corner off track, else 0
  bool violation = false;    // the episode ended out of bounds on this step
  double progress_m = 0;     // centreline distance covered since the spawn (m, signed)
  int progress_indices = 0;  // centreline indices advanced this step
  double s = 0, lateral = 0; // the car centre in the track frame
  double track_heading = 0;  // centreline heading at s
  int laps_completed = 0;
  int steps = 0;             // steps taken in this episode
};

class Race {
 public:
  Race(const Track& track, std::shared_ptr<const TrackScene> scene, const RaceConfig& config,
       const CameraOptions& camera = {});

  // Seeds the spawn generator and places the car (training: L2R's random spawn; evaluation: the
  // start line). Returns the first report (reward 0).
  StepResult reset(std::uint64_t seed);
  // A new episode from the spawn generator's current state (no reseeding).
  StepResult respawn();
  // Places the car at arc length s on the centreline, heading along it, and starts an episode.
  StepResult reset_at(double s, double speed = 0.0);
  // One control period; throws ActionError on NaN or out-of-range actions (state unchanged).
  StepResult step(double steer, double accel);

  // The observation of the current state: camera frame (H x W x 3), speed (1) and the L2R state
  // (30). Any pointer may be null to skip that part.
  void observe(std::uint8_t* image, float* speed, float* l2r_state, std::uint8_t* segmentation = nullptr) const;

  const Car& car() const { return car_; }
  const Track& track() const { return track_; }
  const TrackScene& scene() const { return *scene_; }
  const Camera& camera() const { return camera_; }
  const RaceConfig& config() const { return config_; }
  const std::vector<double>& lap_times() const { return lap_times_; }
  const StepResult& last() const { return last_; }
  const std::vector<double>& spawn_arc_lengths() const { return spawn_s_; }
  // The footprint's corners (x, y): front-left, front-right, rear-left, rear-right.
  std::array<std::array<double, 2>, 4> footprint() const;

 private:
  void measure(StepResult& r) const;
  int index_of(double s) const;

  Track track_;
  std::shared_ptr<const TrackScene> scene_;
  RaceConfig config_;
  Camera camera_;
  Car car_;
  std::mt19937_64 rng_;
  std::vector<double> spawn_s_;
  int index_count_ = 1;
  // Episode.
  StepResult last_;
  int last_index_ = 0;
  double last_s_ = 0;
  int covered_indices_ = 0;
  double lap_start_time_ = 0;
  std::vector<double> lap_times_;
  std::vector<int> recent_progress_;  // ring buffer over stuck_steps
  int recent_sum_ = 0;
};

// N independent races on one track, stepped together. Finished races reset on their next step
// (Gymnasium's "next step" autoreset): that step ignores the action and reports the new episode's
// first observation with reward 0.
class VectorRace {
 public:
  VectorRace(const Track& track, std::shared_ptr<const TrackScene> scene, const RaceConfig& config,
             const CameraOptions& camera, int count);

  int size() const { return static_cast<int>(races_.size()); }
  // OpenMP threads the races are spread over (0: OpenMP's default; 1: serial).
  void set_threads(int threads);
  int threads() const { return threads_; }
  Race& race(int i) { return races_.at(i); }
  const Race& race(int i) const { return races_.at(i); }

  // Resets every race (seeds[i] for race i).
  void reset(const std::uint64_t* seeds, StepResult* results);
  // actions: count x 2 normalised [steer, accel]; all validated before any car moves.
  // `autoreset[i]` is set where race i was reset instead of stepped.
  void step(const double* actions, StepResult* results, bool* autoreset);
  // Observations of every race into count-major buffers (any may be null).
  void observe(std::uint8_t* images, float* speeds, float* states) const;

 private:
  std::vector<Race> races_;
  std::vector<char> needs_reset_;
  int threads_ = 1;
};

}  // namespace hjspar
