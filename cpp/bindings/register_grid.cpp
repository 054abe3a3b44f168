#include <pybind11/stl.h>

#include "hjspar/grid.hpp"
#include "register.hpp"

namespace hjspar::bindings {

void register_grid(py::module_& m) {
  py::class_<Grid>(m, "Grid")
      .def(py::init<std::vector<double>, std::vector<double>, std::vector<int64_t>, std::vector<bool>>(),
           py::arg("lo"), py::arg("hi"), py::arg("shape"), py::arg("periodic"))
      .def_property_readonly("ndim", &Grid::ndim)
      .def_property_readonly("size", &Grid::size)
      .def_property_readonly("lo", &Grid::lo)
      .def_property_readonly("hi", &Grid::hi)
      .def_property_readonly("shape", &Grid::shape)
      .def_property_readonly("periodic", &Grid::periodic)
      .def_property_readonly("spacing", &Grid::spacing);
}

}  // namespace hjspar::bindings
