// Dynamics models, with batched f(x, u, d), Hamiltonian, optimal control and worst disturbance
// for NumPy states.
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <array>

#include "hjspar/dynamics.hpp"
#include "hjspar/state.hpp"
#include "register.hpp"

namespace hjspar::bindings {
namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

Array rows_of(const Array& a, int width, const char* name) {
  if (a.ndim() != 2 || a.shape(1) != width)
    throw py::value_error(std::string(name) + ": expected an array of shape (N, " + std::to_string(width) + ")");
  return a;
}

// Applies fn(state, other, out) row by row; `other` is (N, other_width), out (N, out_width).
template <class Fn>
Array rowwise(const Array& states, int state_dim, const Array& other, int other_width, const char* other_name,
              int out_width, Fn fn) {
  rows_of(states, state_dim, "states");
  rows_of(other, other_width, other_name);
  if (other.shape(0) != states.shape(0))
    throw py::value_error(std::string("states and ") + other_name + " must have the same number of rows");
  const py::ssize_t n = states.shape(0);
  Array out({n, static_cast<py::ssize_t>(out_width)});
  const double* x = states.data();
  const double* o = other.data();
  double* r = out.mutable_data();
  {
    py::gil_scoped_release release;
    for (py::ssize_t i = 0; i < n; ++i) fn(x + i * state_dim, o + i * other_width, r + i * out_width);
  }
  return out;
}

template <class Model>
void bind_common(py::class_<Model>& cls) {
  constexpr int D = Model::kStateDim, U = Model::kControlDim, W = Model::kDisturbanceDim;
  cls.def_property_readonly_static("state_dim", [](py::object) { return D; })
      .def_property_readonly_static("control_dim", [](py::object) { return U; })
      .def_property_readonly_static("disturbance_dim", [](py::object) { return W; })
      .def(
          "f",
          [](const Model& m, const Array& states, const Array& controls) {
            return rowwise(states, D, controls, U, "controls", D, [&](const double* x, const double* u, double* r) {
              m.dynamics(PointState<double>{x}, u, r);
            });
          },
          py::arg("states"), py::arg("controls"), "Time derivative f(x, u, 0) for (N, state_dim) states.")
      .def(
          "f",
          [](const Model& m, const Array& states, const Array& controls, const Array& disturbances) {
            rows_of(disturbances, W, "disturbances");
            if (disturbances.shape(0) != states.shape(0))
              throw py::value_error("states and disturbances must have the same number of rows");
            const double* d = disturbances.data();
            return rowwise(states, D, controls, U, "controls", D, [&](const double* x, const double* u, double* r) {
              m.dynamics(PointState<double>{x}, u, d + (x - states.data()) / D * W, r);
            });
          },
          py::arg("states"), py::arg("controls"), py::arg("disturbances"),
          "Time derivative f(x, u, d) for (N, state_dim) states.")
      .def(
          "hamiltonian",
          [](const Model& m, const Array& states, const Array& costates) {
            auto out = rowwise(states, D, costates, D, "costates", 1, [&](const double* x, const double* p, double* r) {
              r[0] = m.hamiltonian(PointState<double>{x}, p);
            });
            return out.reshape({states.shape(0)});
          },
          py::arg("states"), py::arg("costates"), "H(x, p) = max_u <f(x, u), p>.")
      .def(
          "optimal_control",
          [](const Model& m, const Array& states, const Array& costates) {
            return rowwise(states, D, costates, D, "costates", U, [&](const double* x, const double* p, double* r) {
              m.optimal_control(PointState<double>{x}, p, r);
            });
          },
          py::arg("states"), py::arg("costates"), "argmax_u min_d <f(x, u, d), p>.")
      .def(
          "worst_disturbance",
          [](const Model& m, const Array& states, const Array& costates) {
            return rowwise(states, D, costates, D, "costates", W, [&](const double* x, const double* p, double* r) {
              m.worst_disturbance(PointState<double>{x}, p, r);
            });
          },
          py::arg("states"), py::arg("costates"), "argmin_d <f(x, u, d), p>.");
}

}  // namespace

void register_dynamics(py::module_& m) {
  py::class_<DoubleIntegrator> di(m, "DoubleIntegrator");
  di.def(py::init<double>(), py::arg("max_accel")).def_readonly("max_accel", &DoubleIntegrator::max_accel);
  bind_common(di);

  py::class_<DubinsCar> dubins(m, "DubinsCar");
  dubins.def(py::init<double, double>(), py::arg("speed"), py::arg("max_turn_rate"))
      .def_readonly("speed", &DubinsCar::speed)
      .def_readonly("max_turn_rate", &DubinsCar::max_turn_rate);
  bind_common(dubins);

  py::class_<KinematicCar> car(m, "KinematicCar");
  car.def(py::init<double, double, double, double, double, double, double>(), py::arg("wheelbase"),
          py::arg("accel_min"), py::arg("accel_max"), py::arg("steer_min"), py::arg("steer_max"),
          py::arg("speed_min"), py::arg("speed_max"))
      .def(
          "with_disturbance",
          [](const KinematicCar& c, const std::array<double, 3>& lo, const std::array<double, 3>& hi,
             const std::array<double, 3>& lo_per_speed, const std::array<double, 3>& hi_per_speed) {
            return c.with_disturbance(lo.data(), hi.data(), lo_per_speed.data(), hi_per_speed.data());
          },
          py::arg("lo"), py::arg("hi"), py::arg("lo_per_speed") = std::array<double, 3>{0, 0, 0},
          py::arg("hi_per_speed") = std::array<double, 3>{0, 0, 0},
          "The same car with the disturbance box [lo + |v| lo_per_speed, hi + |v| hi_per_speed] of (d_a, d_psi, w).")
      .def_property_readonly("disturbance_lo",
                             [](const KinematicCar& c) {
                               return std::array<double, 3>{c.accel_dist_min, c.yaw_dist_min, c.lateral_dist_min};
                             })
      .def_property_readonly("disturbance_hi",
                             [](const KinematicCar& c) {
                               return std::array<double, 3>{c.accel_dist_max, c.yaw_dist_max, c.lateral_dist_max};
                             })
      .def_property_readonly("disturbance_lo_per_speed",
                             [](const KinematicCar& c) {
                               return std::array<double, 3>{c.accel_dist_min_per_speed, c.yaw_dist_min_per_speed,
                                                            c.lateral_dist_min_per_speed};
                             })
      .def_property_readonly("disturbance_hi_per_speed", [](const KinematicCar& c) {
        return std::array<double, 3>{c.accel_dist_max_per_speed, c.yaw_dist_max_per_speed,
                                     c.lateral_dist_max_per_speed};
      })
      .def_readonly("wheelbase", &KinematicCar::wheelbase)
      .def_readonly("accel_min", &KinematicCar::accel_min)
      .def_readonly("accel_max", &KinematicCar::accel_max)
      .def_readonly("steer_min", &KinematicCar::steer_min)
      .def_readonly("steer_max", &KinematicCar::steer_max)
      .def_readonly("speed_min", &KinematicCar::speed_min)
      .def_readonly("speed_max", &KinematicCar::speed_max);
  bind_common(car);
}

}  // namespace hjspar::bindings
