// hjspar._core.TrackValue: the circuit value lookup over segment arrays that stay owned by NumPy.
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <memory>
#include <string>

#include "hjspar/track_value.hpp"
#include "register.hpp"

namespace hjspar::bindings {
namespace {

using FloatArray = py::array_t<float, py::array::c_style>;
using States = py::array_t<double, py::array::c_style | py::array::forcecast>;

// Keeps the segment arrays alive for as long as the lookup that points into them.
struct OwnedTrackValue {
  std::vector<FloatArray> arrays;
  std::unique_ptr<TrackValue> value;
};

std::shared_ptr<OwnedTrackValue> make(const Track& track, const py::list& segments, double accel_min,
                                      double accel_max, double steer_max, double backward_speed_max,
                                      const std::string& lookup) {
  LookupPolicy policy;
  if (lookup == "off_grid_unsafe")
    policy = LookupPolicy::kOffGridUnsafe;
  else if (lookup == "clip")
    policy = LookupPolicy::kClipToGrid;
  else
    throw py::value_error("lookup: expected 'off_grid_unsafe' or 'clip', got '" + lookup + "'");
  auto owned = std::make_shared<OwnedTrackValue>();
  std::vector<ValueSegment> parts;
  for (size_t i = 0; i < segments.size(); ++i) {
    auto t = segments[i].cast<py::tuple>();
    if (t.size() != 7)
      throw py::value_error("segment " + std::to_string(i) +
                            ": expected (grid, origin_x, origin_y, angle, s_begin, s_end, values)");
    Grid grid = t[0].cast<Grid>();
    py::array raw = t[6].cast<py::array>();
    if (!py::isinstance<FloatArray>(raw))
      throw py::value_error("segment " + std::to_string(i) + ": values must be a C-contiguous float32 array");
    FloatArray values = raw.cast<FloatArray>();
    if (values.size() != grid.size())
      throw py::value_error("segment " + std::to_string(i) + ": values do not match the grid's size");
    owned->arrays.push_back(values);
    parts.push_back({grid, t[1].cast<double>(), t[2].cast<double>(), t[3].cast<double>(), t[4].cast<double>(),
                     t[5].cast<double>(), values.data()});
  }
  owned->value =
      std::make_unique<TrackValue>(track, std::move(parts), accel_min, accel_max, steer_max, backward_speed_max, policy);
  return owned;
}

States check_states(const States& states) {
  if (states.ndim() != 2 || states.shape(1) != 4)
    throw py::value_error("states: expected an array of shape (N, 4): x, y, v, psi");
  return states;
}

}  // namespace

void register_track_value(py::module_& m) {
  py::class_<OwnedTrackValue, std::shared_ptr<OwnedTrackValue>>(m, "TrackValue")
      .def(py::init(&make), py::arg("track"), py::arg("segments"), py::arg("accel_min"), py::arg("accel_max"),
           py::arg("steer_max"), py::arg("backward_speed_max"), py::arg("lookup") = "off_grid_unsafe")
      .def(
          "query",
          [](const OwnedTrackValue& self, const States& states) {
            check_states(states);
            const py::ssize_t n = states.shape(0);
            py::array_t<double> value(n), gradient({n, py::ssize_t(4)}), control({n, py::ssize_t(2)});
            {
              py::gil_scoped_release release;
              self.value->query(states.data(), n, value.mutable_data(), gradient.mutable_data(),
                                control.mutable_data());
            }
            return py::make_tuple(value, gradient, control);
          },
          py::arg("states"), "(value (N,), gradient (N, 4), normalised control (N, 2)) at world states")
      .def(
          "value",
          [](const OwnedTrackValue& self, const States& states) {
            check_states(states);
            py::array_t<double> value(states.shape(0));
            {
              py::gil_scoped_release release;
              self.value->query(states.data(), states.shape(0), value.mutable_data(), nullptr, nullptr);
            }
            return value;
          },
          py::arg("states"))
      .def("segment_at", [](const OwnedTrackValue& self, double s) { return self.value->segment_at(s); })
      .def_property_readonly("num_segments",
                             [](const OwnedTrackValue& self) { return self.value->segments().size(); });
}

}  // namespace hjspar::bindings
