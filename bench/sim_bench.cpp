// Physics-only and camera benchmarks in C++: steps per second of each car model, and frames per
// second of the front camera (no Python), in CPU time of one thread.
// Usage: sim_bench [track.csv] [steps]
#include <time.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "hjspar/camera.hpp"
#include "hjspar/car.hpp"
#include "hjspar/race.hpp"
#include "hjspar/scene.hpp"
#include "hjspar/track.hpp"

namespace {
// CPU time of this thread: the machine is shared, and wall time would count other processes.
struct Clock {
  using time_point = double;
  static double now() {
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
  }
};
double seconds_since(double t0) { return Clock::now() - t0; }

// Random but smooth actions, the same for every model.
std::vector<double> action_sequence(int steps) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> a(2 * steps);
  double steer = 0, accel = 0;
  for (int i = 0; i < steps; ++i) {
    steer = 0.9 * steer + 0.1 * u(rng);
    accel = 0.9 * accel + 0.1 * u(rng);
    a[2 * i] = steer;
    a[2 * i + 1] = accel;
  }
  return a;
}

void bench_physics(hjspar::CarModel model, int steps) {
  const std::vector<double> actions = action_sequence(steps);
  hjspar::Car car(model);
  car.reset(0, 0, 0, 10.0);
  const auto t0 = Clock::now();
  double checksum = 0;
  for (int i = 0; i < steps; ++i) {
    if (i % 500 == 0) car.reset(0, 0, 0, 10.0);
    car.step(actions[2 * i], actions[2 * i + 1]);
    checksum += car.state().x;
  }
  const double dt = seconds_since(t0);
  std::printf("physics %-9s %9d steps  %10.0f steps/s  (%.2f us/step, checksum %.3g)\n", hjspar::to_string(model),
              steps, steps / dt, 1e6 * dt / steps, checksum);
}

void bench_camera(const hjspar::Track& track, int frames) {
  const auto t_scene = Clock::now();
  const hjspar::TrackScene scene(track);
  std::printf("scene build %.3f s, %zu stored cells (%.1f MB)\n", seconds_since(t_scene), scene.stored_cells(),
              2.0 * scene.stored_cells() / 1e6);
  const hjspar::Camera camera;
  std::vector<std::uint8_t> rgb(3 * camera.options().width * camera.options().height);
  const auto t0 = Clock::now();
  for (int i = 0; i < frames; ++i) {
    const double s = track.length() * i / frames;
    double x, y;
    track.position(s, &x, &y);
    camera.render(scene, x, y, track.heading(s), rgb.data());
  }
  const double dt = seconds_since(t0);
  std::printf("camera %dx%d  %d frames  %10.0f frames/s  (%.1f us/frame)\n", camera.options().width,
              camera.options().height, frames, frames / dt, 1e6 * dt / frames);
}

void bench_race(const hjspar::Track& track, int steps) {
  auto scene = std::make_shared<const hjspar::TrackScene>(track);
  hjspar::RaceConfig config;
  hjspar::Race race(track, scene, config);
  race.reset(1);
  const std::vector<double> actions = action_sequence(steps);
  std::vector<std::uint8_t> rgb(3 * race.camera().options().width * race.camera().options().height);
  float speed, state[hjspar::Car::kL2RStateSize];
  const auto t0 = Clock::now();
  for (int i = 0; i < steps; ++i) {
    const hjspar::StepResult r = race.step(actions[2 * i], 0.5 + 0.5 * actions[2 * i + 1]);
    race.observe(rgb.data(), &speed, state);
    if (r.terminated || r.truncated) race.respawn();
  }
  const double dt = seconds_since(t0);
  std::printf("race step + camera  %d steps  %10.0f steps/s  (%.1f us/step)\n", steps, steps / dt, 1e6 * dt / steps);
}
}  // namespace

int main(int argc, char** argv) {
  const int steps = argc > 2 ? std::atoi(argv[2]) : 200000;
  bench_physics(hjspar::CarModel::kKinematic, steps);
  bench_physics(hjspar::CarModel::kDynamic, steps);
  if (argc > 1) {
    const hjspar::Track track = hjspar::Track::from_csv(argv[1]);
    bench_camera(track, 5000);
    bench_race(track, 20000);
  } else {
    std::printf("(pass a track CSV for the camera and race benchmarks)\n");
  }
  return 0;
}
