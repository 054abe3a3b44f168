// One registration function per area; module.cpp calls them in order.
#pragma once

#include <pybind11/pybind11.h>

namespace hjspar::bindings {
namespace py = pybind11;

void register_grid(py::module_& m);
void register_vehicle(py::module_& m);
void register_dynamics(py::module_& m);
void register_solver(py::module_& m);
void register_track(py::module_& m);
void register_sim(py::module_& m);
void register_track_value(py::module_& m);

}  // namespace hjspar::bindings
