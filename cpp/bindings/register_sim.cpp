// The racing simulator: car, scene, camera, race and vector race. Observations are written into
// caller-owned NumPy buffers; the GIL is released while C++ steps and renders.
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "hjspar/birdseye.hpp"
#include "hjspar/camera.hpp"
#include "hjspar/car.hpp"
#include "hjspar/race.hpp"
#include "hjspar/scene.hpp"
#include "register.hpp"

namespace hjspar::bindings {
namespace {

using namespace pybind11::literals;
template <class T>
using CArray = py::array_t<T, py::array::c_style>;

// Checks a caller-provided output buffer: dtype, C order, writeable, exact shape.
template <class T>
T* output(py::array& a, const std::vector<py::ssize_t>& shape, const char* name) {
  if (!py::isinstance<CArray<T>>(a) || !(a.flags() & py::array::c_style))
    throw py::value_error(std::string(name) + ": expected a C-contiguous array of " + py::str(py::dtype::of<T>()).cast<std::string>());
  if (!a.writeable()) throw py::value_error(std::string(name) + ": must be writeable");
  bool ok = a.ndim() == static_cast<py::ssize_t>(shape.size());
  for (std::size_t k = 0; ok && k < shape.size(); ++k) ok = a.shape(k) == shape[k];
  if (!ok) {
    std::string want = "(";
    for (std::size_t k = 0; k < shape.size(); ++k) want += (k ? ", " : "") + std::to_string(shape[k]);
    throw py::value_error(std::string(name) + ": expected shape " + want + ")");
  }
  return static_cast<T*>(a.mutable_data());
}

template <class T>
T* optional_output(py::object& a, const std::vector<py::ssize_t>& shape, const char* name) {
  if (a.is_none()) return nullptr;
  py::array arr = a.cast<py::array>();
  return output<T>(arr, shape, name);
}

void bind_car(py::module_& m) {
  py::class_<CarParams> params(m, "CarParams", "Parameters of the dynamic car (cpp/sim/include/hjspar/car_params.hpp)");
  params.def(py::init<>()).def("validate", &CarParams::validate);
#define HJSPAR_FIELD(name) params.def_readwrite(#name, &CarParams::name);
  HJSPAR_FIELD(mass) HJSPAR_FIELD(yaw_inertia) HJSPAR_FIELD(cg_to_front) HJSPAR_FIELD(cg_height)
  HJSPAR_FIELD(track_width) HJSPAR_FIELD(wheel_radius) HJSPAR_FIELD(front_roll_share) HJSPAR_FIELD(tyre_b)
  HJSPAR_FIELD(tyre_c) HJSPAR_FIELD(tyre_e) HJSPAR_FIELD(friction) HJSPAR_FIELD(load_sensitivity)
  HJSPAR_FIELD(nominal_wheel_load) HJSPAR_FIELD(max_longitudinal_grip_share) HJSPAR_FIELD(air_density)
  HJSPAR_FIELD(drag_area) HJSPAR_FIELD(downforce_area) HJSPAR_FIELD(aero_balance_front)
  HJSPAR_FIELD(rolling_resistance) HJSPAR_FIELD(max_power) HJSPAR_FIELD(brake_bias_front)
  HJSPAR_FIELD(steer_time_constant) HJSPAR_FIELD(steer_rate_limit) HJSPAR_FIELD(longitudinal_time_constant)
  HJSPAR_FIELD(blend_speed_lo) HJSPAR_FIELD(blend_speed_hi) HJSPAR_FIELD(kinematic_relaxation)
  HJSPAR_FIELD(roll_gradient) HJSPAR_FIELD(pitch_gradient) HJSPAR_FIELD(substeps)
#undef HJSPAR_FIELD

  py::class_<CarState>(m, "CarState", "What the car reports (body frame x forward, y left)")
      .def_readonly("x", &CarState::x)
      .def_readonly("y", &CarState::y)
      .def_readonly("psi", &CarState::psi)
      .def_readonly("vx", &CarState::vx)
      .def_readonly("vy", &CarState::vy)
      .def_readonly("yaw_rate", &CarState::yaw_rate)
      .def_readonly("steer", &CarState::steer)
      .def_readonly("longitudinal_force", &CarState::longitudinal_force)
      .def_readonly("ax", &CarState::ax)
      .def_readonly("ay", &CarState::ay)
      .def_readonly("wheel_speed", &CarState::wheel_speed)
      .def_readonly("wheel_brake", &CarState::wheel_brake)
      .def_readonly("wheel_torque", &CarState::wheel_torque)
      .def_readonly("time", &CarState::time)
      .def_property_readonly("speed", &CarState::speed);

  py::class_<Car>(m, "Car", "One car: dynamics='dynamic' (default) or 'kinematic' (the HJ nominal model)")
      .def(py::init([](const std::string& dynamics, const CarParams& params) {
             return Car(car_model_from_string(dynamics), params);
           }),
           "dynamics"_a = "dynamic", "params"_a = CarParams())
      .def_property_readonly("dynamics", [](const Car& c) { return std::string(to_string(c.model())); })
      .def_property_readonly("params", &Car::params)
      .def_property_readonly("state", &Car::state)
      .def("reset", &Car::reset, "x"_a, "y"_a, "psi"_a, "speed"_a = 0.0)
      .def("step", &Car::step, "steer"_a, "accel"_a)
      .def(
          "rollout",
          [](Car& car, const py::array_t<double, py::array::c_style | py::array::forcecast>& actions) {
            if (actions.ndim() != 2 || actions.shape(1) != 2)
              throw py::value_error("actions: expected an array of shape (N, 2)");
            const py::ssize_t n = actions.shape(0);
            CArray<double> out({n, static_cast<py::ssize_t>(4)});
            const double* a = actions.data();
            double* o = out.mutable_data();
            {
              py::gil_scoped_release release;
              car.rollout(a, n, o);
            }
            return out;
          },
          "actions"_a, "Steps through the actions (N, 2); returns [x, y, v, psi] after each step (N, 4)")
      .def(
          "l2r_state",
          [](const Car& car, double track_id) {
            CArray<float> out(static_cast<py::ssize_t>(Car::kL2RStateSize));
            car.l2r_state(track_id, out.mutable_data());
            return out;
          },
          "track_id"_a = 0.0);
}

void bind_scene(py::module_& m) {
  py::class_<SceneOptions> opts(m, "SceneOptions", "What the scenery looks like (cpp/sim/include/hjspar/scene.hpp)");
  opts.def(py::init<>()).def("validate", &SceneOptions::validate);
#define HJSPAR_FIELD(name) opts.def_readwrite(#name, &SceneOptions::name);
  HJSPAR_FIELD(resolution) HJSPAR_FIELD(edge_line_width) HJSPAR_FIELD(curb_width) HJSPAR_FIELD(curb_min_curvature)
  HJSPAR_FIELD(curb_stripe_length) HJSPAR_FIELD(runoff) HJSPAR_FIELD(wall_height) HJSPAR_FIELD(margin)
#undef HJSPAR_FIELD

  py::class_<TrackScene, std::shared_ptr<TrackScene>>(m, "TrackScene", "The track's top-down scenery raster")
      .def(py::init([](const Track& track, const SceneOptions& o) {
             py::gil_scoped_release release;
             return std::make_shared<TrackScene>(track, o);
           }),
           "track"_a, "options"_a = SceneOptions())
      .def(py::init([](const std::string& path, const SceneOptions& o) {
             py::gil_scoped_release release;
             return std::make_shared<TrackScene>(Track::from_csv(path), o);
           }),
           "track_csv"_a, "options"_a = SceneOptions())
      .def_property_readonly("options", &TrackScene::options)
      .def_property_readonly("origin", [](const TrackScene& s) { return py::make_tuple(s.origin_x(), s.origin_y()); })
      .def_property_readonly("shape", [](const TrackScene& s) { return py::make_tuple(s.cells_y(), s.cells_x()); })
      .def_property_readonly("stored_cells", &TrackScene::stored_cells)
      .def(
          "material_at",
          [](const TrackScene& s, double x, double y) {
            return static_cast<int>(TrackScene::material_of(s.code_at(x, y)));
          },
          "x"_a, "y"_a, "The Material id (0 asphalt .. 7 sky) of the ground at (x, y)")
      .def(
          "birdseye",
          [](const TrackScene& s, double cx, double cy, double mpp, int width, int height,
             const std::vector<std::array<double, 3>>& cars) {
            CArray<std::uint8_t> out({static_cast<py::ssize_t>(height), static_cast<py::ssize_t>(width),
                                      static_cast<py::ssize_t>(3)});
            std::uint8_t* p = out.mutable_data();
            {
              py::gil_scoped_release release;
              render_birdseye_with_cars(s, cx, cy, mpp, width, height, cars, p);
            }
            return out;
          },
          "centre_x"_a, "centre_y"_a, "metres_per_pixel"_a, "width"_a, "height"_a,
          "cars"_a = std::vector<std::array<double, 3>>{},
          "North-up top view (height, width, 3) with the footprints of cars given as (x, y, psi)");
}

void bind_camera(py::module_& m) {
  py::class_<CameraOptions> opts(m, "CameraOptions", "The front camera (cpp/sim/include/hjspar/camera.hpp)");
  opts.def(py::init<>()).def("validate", &CameraOptions::validate);
#define HJSPAR_FIELD(name) opts.def_readwrite(#name, &CameraOptions::name);
  HJSPAR_FIELD(width) HJSPAR_FIELD(height) HJSPAR_FIELD(fov_deg) HJSPAR_FIELD(forward) HJSPAR_FIELD(mount_height)
  HJSPAR_FIELD(max_distance) HJSPAR_FIELD(haze_distance) HJSPAR_FIELD(antialias_distance)
#undef HJSPAR_FIELD

  py::class_<Camera>(m, "Camera", "Renders the front camera's view of a TrackScene")
      .def(py::init<const CameraOptions&>(), "options"_a = CameraOptions())
      .def_property_readonly("options", &Camera::options)
      .def(
          "render",
          [](const Camera& cam, const TrackScene& scene, double x, double y, double psi, bool segmentation) {
            const auto h = static_cast<py::ssize_t>(cam.options().height), w = static_cast<py::ssize_t>(cam.options().width);
            CArray<std::uint8_t> rgb({h, w, static_cast<py::ssize_t>(3)});
            CArray<std::uint8_t> seg(segmentation ? std::vector<py::ssize_t>{h, w} : std::vector<py::ssize_t>{0});
            std::uint8_t* p = rgb.mutable_data();
            std::uint8_t* q = segmentation ? seg.mutable_data() : nullptr;
            {
              py::gil_scoped_release release;
              cam.render(scene, x, y, psi, p, q);
            }
            if (segmentation) return py::object(py::make_tuple(rgb, seg));
            return py::object(rgb);
          },
          "scene"_a, "x"_a, "y"_a, "psi"_a, "segmentation"_a = false,
          "RGB frame (height, width, 3) uint8, or (rgb, material ids) with segmentation=True");
}

// The results of a batch step as one dict of NumPy arrays (rewards, flags and info fields).
py::dict batch_results(const VectorRace& v, const std::vector<StepResult>& results, const bool* autoreset) {
  const auto n = static_cast<py::ssize_t>(results.size());
  CArray<double> reward(n), lx(n), cost(n), progress(n), s(n), lateral(n), state({n, static_cast<py::ssize_t>(4)});
  CArray<bool> terminated(n), truncated(n), violation(n), reset(n);
  CArray<std::int32_t> corners(n), laps(n), steps(n);
  py::list reasons;
  for (py::ssize_t i = 0; i < n; ++i) {
    const StepResult& r = results[static_cast<std::size_t>(i)];
    reward.mutable_at(i) = r.reward;
    terminated.mutable_at(i) = r.terminated;
    truncated.mutable_at(i) = r.truncated;
    lx.mutable_at(i) = r.lx;
    cost.mutable_at(i) = r.cost;
    corners.mutable_at(i) = r.corners_off;
    violation.mutable_at(i) = r.violation;
    progress.mutable_at(i) = r.progress_m;
    s.mutable_at(i) = r.s;
    lateral.mutable_at(i) = r.lateral;
    laps.mutable_at(i) = r.laps_completed;
    steps.mutable_at(i) = r.steps;
    reset.mutable_at(i) = autoreset ? autoreset[i] : false;
    const CarState& c = v.race(static_cast<int>(i)).car().state();
    state.mutable_at(i, 0) = c.x;
    state.mutable_at(i, 1) = c.y;
    state.mutable_at(i, 2) = c.speed();
    state.mutable_at(i, 3) = c.psi;
    reasons.append(to_string(r.reason));
  }
  py::dict d;
  d["reward"] = reward;
  d["terminated"] = terminated;
  d["truncated"] = truncated;
  d["lx"] = lx;
  d["cost"] = cost;
  d["corners_off"] = corners;
  d["violation"] = violation;
  d["progress_m"] = progress;
  d["s"] = s;
  d["lateral"] = lateral;
  d["laps_completed"] = laps;
  d["steps"] = steps;
  d["state"] = state;
  d["termination"] = reasons;
  d["autoreset"] = reset;
  return d;
}

void bind_race(py::module_& m) {
  py::enum_<Termination>(m, "Termination")
      .value("none", Termination::kNone)
      .value("success", Termination::kSuccess)
      .value("out_of_bounds", Termination::kOutOfBounds)
      .value("stuck", Termination::kStuck)
      .value("not_progressing", Termination::kNotProgressing);

  py::class_<RaceConfig> cfg(m, "RaceConfig", "The L2R episode's constants (cpp/sim/include/hjspar/race.hpp)");
  cfg.def(py::init<>())
      .def("validate", &RaceConfig::validate)
      .def_property(
          "dynamics", [](const RaceConfig& c) { return std::string(to_string(c.dynamics)); },
          [](RaceConfig& c, const std::string& name) { c.dynamics = car_model_from_string(name); });
#define HJSPAR_FIELD(name) cfg.def_readwrite(#name, &RaceConfig::name);
  HJSPAR_FIELD(car) HJSPAR_FIELD(training) HJSPAR_FIELD(laps) HJSPAR_FIELD(max_steps) HJSPAR_FIELD(index_spacing)
  HJSPAR_FIELD(centreline_bonus) HJSPAR_FIELD(bonus_distance) HJSPAR_FIELD(out_of_bounds_speed_gain)
  HJSPAR_FIELD(out_of_bounds_penalty_min) HJSPAR_FIELD(out_of_bounds_penalty_max) HJSPAR_FIELD(out_of_bounds_corners)
  HJSPAR_FIELD(stuck_steps) HJSPAR_FIELD(progress_check_step) HJSPAR_FIELD(min_progress_indices)
  HJSPAR_FIELD(start_line_probability) HJSPAR_FIELD(spawn_poses) HJSPAR_FIELD(spawn_seed) HJSPAR_FIELD(spawn_speed)
  HJSPAR_FIELD(track_id)
#undef HJSPAR_FIELD

  py::class_<StepResult>(m, "StepResult", "What one step reports besides the observation")
      .def_readonly("reward", &StepResult::reward)
      .def_readonly("terminated", &StepResult::terminated)
      .def_readonly("truncated", &StepResult::truncated)
      .def_property_readonly("reason", [](const StepResult& r) { return std::string(to_string(r.reason)); })
      .def_readonly("lx", &StepResult::lx)
      .def_readonly("corners_off", &StepResult::corners_off)
      .def_readonly("cost", &StepResult::cost)
      .def_readonly("violation", &StepResult::violation)
      .def_readonly("progress_m", &StepResult::progress_m)
      .def_readonly("progress_indices", &StepResult::progress_indices)
      .def_readonly("s", &StepResult::s)
      .def_readonly("lateral", &StepResult::lateral)
      .def_readonly("track_heading", &StepResult::track_heading)
      .def_readonly("laps_completed", &StepResult::laps_completed)
      .def_readonly("steps", &StepResult::steps);

  py::class_<Race>(m, "Race", "One car on a track with L2R's episode rules")
      .def(py::init([](const Track& track, std::shared_ptr<const TrackScene> scene, const RaceConfig& config,
                       const CameraOptions& camera) { return Race(track, std::move(scene), config, camera); }),
           "track"_a, "scene"_a, "config"_a = RaceConfig(), "camera"_a = CameraOptions())
      .def(py::init([](const std::string& path, std::shared_ptr<const TrackScene> scene, const RaceConfig& config,
                       const CameraOptions& camera) {
             return Race(Track::from_csv(path), std::move(scene), config, camera);
           }),
           "track_csv"_a, "scene"_a, "config"_a = RaceConfig(), "camera"_a = CameraOptions())
      .def("reset", &Race::reset, "seed"_a)
      .def("respawn", &Race::respawn)
      .def("reset_at", &Race::reset_at, "s"_a, "speed"_a = 0.0)
      .def("step", &Race::step, "steer"_a, "accel"_a, py::call_guard<py::gil_scoped_release>())
      .def(
          "observe",
          [](const Race& race, py::object image, py::object speed, py::object state, py::object segmentation) {
            const auto h = static_cast<py::ssize_t>(race.camera().options().height);
            const auto w = static_cast<py::ssize_t>(race.camera().options().width);
            std::uint8_t* img = optional_output<std::uint8_t>(image, {h, w, 3}, "image");
            float* spd = optional_output<float>(speed, {1}, "speed");
            float* st = optional_output<float>(state, {Car::kL2RStateSize}, "state");
            std::uint8_t* seg = optional_output<std::uint8_t>(segmentation, {h, w}, "segmentation");
            py::gil_scoped_release release;
            race.observe(img, spd, st, seg);
          },
          "image"_a = py::none(), "speed"_a = py::none(), "state"_a = py::none(), "segmentation"_a = py::none(),
          "Writes the observation into the given buffers (uint8 (H, W, 3), float32 (1,), float32 (30,))")
      .def(
          "step_observe",
          [](Race& race, double steer, double accel, py::array image, py::array speed, py::array state,
             py::object segmentation) {
            const auto h = static_cast<py::ssize_t>(race.camera().options().height);
            const auto w = static_cast<py::ssize_t>(race.camera().options().width);
            std::uint8_t* img = output<std::uint8_t>(image, {h, w, 3}, "image");
            float* spd = output<float>(speed, {1}, "speed");
            float* st = output<float>(state, {Car::kL2RStateSize}, "state");
            std::uint8_t* seg = optional_output<std::uint8_t>(segmentation, {h, w}, "segmentation");
            py::gil_scoped_release release;
            StepResult r = race.step(steer, accel);
            race.observe(img, spd, st, seg);
            return r;
          },
          "steer"_a, "accel"_a, "image"_a, "speed"_a, "state"_a, "segmentation"_a = py::none(),
          "step() then observe() in one call (one render fills image and segmentation)")
      .def_property_readonly("car", &Race::car, py::return_value_policy::reference_internal)
      .def_property_readonly("config", &Race::config)
      .def_property_readonly("lap_times", &Race::lap_times)
      .def_property_readonly("last", &Race::last)
      .def_property_readonly("spawn_arc_lengths", &Race::spawn_arc_lengths)
      .def_property_readonly("footprint", &Race::footprint)
      .def_property_readonly("track", &Race::track)
      .def_property_readonly("camera", &Race::camera, py::return_value_policy::reference_internal)
      .def_property_readonly("scene", [](const Race& r) { return &r.scene(); }, py::return_value_policy::reference_internal);

  py::class_<VectorRace>(m, "VectorRace", "N races on one track stepped together in C++ (OpenMP, GIL released)")
      .def(py::init([](const Track& track, std::shared_ptr<const TrackScene> scene, const RaceConfig& config,
                       const CameraOptions& camera, int count) {
             return std::make_unique<VectorRace>(track, std::move(scene), config, camera, count);
           }),
           "track"_a, "scene"_a, "config"_a, "camera"_a, "count"_a)
      .def(py::init([](const std::string& path, std::shared_ptr<const TrackScene> scene, const RaceConfig& config,
                       const CameraOptions& camera, int count) {
             return std::make_unique<VectorRace>(Track::from_csv(path), std::move(scene), config, camera, count);
           }),
           "track_csv"_a, "scene"_a, "config"_a, "camera"_a, "count"_a)
      .def_property_readonly("size", &VectorRace::size)
      .def_property("threads", &VectorRace::threads, &VectorRace::set_threads,
                    "OpenMP threads the races are spread over (set 0 for OpenMP's default)")
      .def("race", py::overload_cast<int>(&VectorRace::race, py::const_), "i"_a, py::return_value_policy::reference_internal)
      .def(
          "reset",
          [](VectorRace& v, const py::array_t<std::uint64_t, py::array::c_style | py::array::forcecast>& seeds) {
            if (seeds.ndim() != 1 || seeds.shape(0) != v.size())
              throw py::value_error("seeds: expected shape (" + std::to_string(v.size()) + ",)");
            std::vector<StepResult> results(v.size());
            const std::uint64_t* s = seeds.data();
            {
              py::gil_scoped_release release;
              v.reset(s, results.data());
            }
            return batch_results(v, results, nullptr);
          },
          "seeds"_a, "Resets every race; returns a dict of arrays (as step)")
      .def(
          "step",
          [](VectorRace& v, const py::array_t<double, py::array::c_style | py::array::forcecast>& actions) {
            if (actions.ndim() != 2 || actions.shape(0) != v.size() || actions.shape(1) != 2)
              throw py::value_error("actions: expected shape (" + std::to_string(v.size()) + ", 2)");
            std::vector<StepResult> results(v.size());
            std::unique_ptr<bool[]> autoreset(new bool[v.size()]);
            const double* a = actions.data();
            {
              py::gil_scoped_release release;
              v.step(a, results.data(), autoreset.get());
            }
            return batch_results(v, results, autoreset.get());
          },
          "actions"_a,
          "Steps every race; returns a dict of arrays: reward, terminated, truncated, lx, cost, corners_off, "
          "violation, progress_m, s, lateral, laps_completed, steps, state (N, 4), termination, autoreset")
      .def(
          "observe",
          [](const VectorRace& v, py::array images, py::array speeds, py::array states) {
            const CameraOptions& cam = v.race(0).camera().options();
            const auto n = static_cast<py::ssize_t>(v.size());
            std::uint8_t* img = output<std::uint8_t>(images, {n, cam.height, cam.width, 3}, "images");
            float* spd = output<float>(speeds, {n, 1}, "speeds");
            float* st = output<float>(states, {n, Car::kL2RStateSize}, "states");
            py::gil_scoped_release release;
            v.observe(img, spd, st);
          },
          "images"_a, "speeds"_a, "states"_a);
}

}  // namespace

void register_sim(py::module_& m) {
  auto sim = m.def_submodule("sim", "The racing simulator: car models, scenery, camera, L2R episodes");
  py::register_exception<ActionError>(sim, "ActionError", PyExc_ValueError);
  bind_car(sim);
  bind_scene(sim);
  bind_camera(sim);
  bind_race(sim);
}

}  // namespace hjspar::bindings
