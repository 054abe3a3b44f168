// hjspar._core.Track: the C++ Track with batched NumPy queries ((N, 2) points, (N,) arc lengths).
// Inputs are taken without copies where already float64 and C-contiguous; the GIL is released
// while C++ runs. Bad track data raises _core.TrackError, a ValueError.
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <string>

#include "hjspar/track.hpp"
#include "register.hpp"

namespace hjspar::bindings {
namespace {

using Doubles = py::array_t<double, py::array::c_style | py::array::forcecast>;

py::ssize_t rows_of(const Doubles& a, py::ssize_t columns, const char* name) {
  if (a.ndim() != 2 || a.shape(1) != columns)
    throw py::value_error(std::string(name) + ": expected an array of shape (N, " + std::to_string(columns) +
                          "), got " + std::to_string(a.ndim()) + " axes");
  return a.shape(0);
}

py::ssize_t length_of(const Doubles& a, const char* name) {
  if (a.ndim() != 1) throw py::value_error(std::string(name) + ": expected a 1-D array of arc lengths");
  return a.shape(0);
}

// out[i] = fn(s[i]) for a batch of arc lengths.
template <class Fn>
Doubles map_arc_lengths(const Doubles& s, Fn fn) {
  const py::ssize_t n = length_of(s, "s");
  Doubles out(n);
  const double* in = s.data();
  double* o = out.mutable_data();
  {
    py::gil_scoped_release release;
#pragma omp parallel for schedule(static) if (n > 4096)
    for (py::ssize_t i = 0; i < n; ++i) o[i] = fn(in[i]);
  }
  return out;
}

Doubles polyline_array(const std::vector<PolylineVertex>& poly) {
  Doubles out({static_cast<py::ssize_t>(poly.size()), py::ssize_t{3}});
  auto o = out.mutable_unchecked<2>();
  for (py::ssize_t k = 0; k < o.shape(0); ++k) {
    const PolylineVertex& v = poly[static_cast<std::size_t>(k)];
    o(k, 0) = v.s;
    o(k, 1) = v.x;
    o(k, 2) = v.y;
  }
  return out;
}

Side side_from(const std::string& name) {
  if (name == "left") return Side::kLeft;
  if (name == "right") return Side::kRight;
  throw py::value_error("side: expected 'left' or 'right', got '" + name + "'");
}

}  // namespace

void register_track(py::module_& m) {
  py::register_exception<TrackError>(m, "TrackError", PyExc_ValueError);

  py::class_<Track>(m, "Track")
      .def_static("from_csv", &Track::from_csv, py::arg("path"), py::call_guard<py::gil_scoped_release>())
      .def_static(
          "from_points",
          [](const Doubles& points, const std::string& source) {
            const py::ssize_t n = rows_of(points, 4, "points");
            std::vector<TrackPoint> rows(static_cast<std::size_t>(n));
            auto p = points.unchecked<2>();
            for (py::ssize_t i = 0; i < n; ++i) rows[static_cast<std::size_t>(i)] = {p(i, 0), p(i, 1), p(i, 2), p(i, 3)};
            py::gil_scoped_release release;
            return Track::from_points(rows, source);
          },
          py::arg("points"), py::arg("source") = "<points>")
      .def_property_readonly("length", &Track::length)
      .def_property_readonly("clockwise", &Track::clockwise)
      .def_property_readonly("source", &Track::source)
      .def_property_readonly("distance_tolerance", &Track::distance_tolerance)
      .def_property_readonly("points",
                             [](const Track& t) {
                               const auto& rows = t.points();
                               Doubles out({static_cast<py::ssize_t>(rows.size()), py::ssize_t{4}});
                               auto o = out.mutable_unchecked<2>();
                               for (py::ssize_t i = 0; i < o.shape(0); ++i) {
                                 const TrackPoint& p = rows[static_cast<std::size_t>(i)];
                                 o(i, 0) = p.x;
                                 o(i, 1) = p.y;
                                 o(i, 2) = p.w_right;
                                 o(i, 3) = p.w_left;
                               }
                               return out;
                             })
      .def(
          "signed_distance",
          [](const Track& t, const Doubles& xy) {
            const py::ssize_t n = rows_of(xy, 2, "xy");
            Doubles out(n);
            const double* in = xy.data();
            double* o = out.mutable_data();
            py::gil_scoped_release release;
            t.signed_distance(in, static_cast<std::size_t>(n), o);
            return out;
          },
          py::arg("xy"))
      .def(
          "project",
          [](const Track& t, const Doubles& xy) {
            const py::ssize_t n = rows_of(xy, 2, "xy");
            Doubles s(n), lateral(n), heading(n);
            const double* in = xy.data();
            double *os = s.mutable_data(), *ol = lateral.mutable_data(), *oh = heading.mutable_data();
            {
              py::gil_scoped_release release;
#pragma omp parallel for schedule(static) if (n > 4096)
              for (py::ssize_t i = 0; i < n; ++i) {
                const TrackProjection p = t.project(in[2 * i], in[2 * i + 1]);
                os[i] = p.s;
                ol[i] = p.lateral;
                oh[i] = p.heading;
              }
            }
            return py::make_tuple(s, lateral, heading);
          },
          py::arg("xy"))
      .def(
          "position",
          [](const Track& t, const Doubles& s) {
            const py::ssize_t n = length_of(s, "s");
            Doubles out({n, py::ssize_t{2}});
            const double* in = s.data();
            double* o = out.mutable_data();
            {
              py::gil_scoped_release release;
#pragma omp parallel for schedule(static) if (n > 4096)
              for (py::ssize_t i = 0; i < n; ++i) t.position(in[i], &o[2 * i], &o[2 * i + 1]);
            }
            return out;
          },
          py::arg("s"))
      .def("heading", [](const Track& t, const Doubles& s) { return map_arc_lengths(s, [&t](double v) { return t.heading(v); }); },
           py::arg("s"))
      .def("curvature",
           [](const Track& t, const Doubles& s) { return map_arc_lengths(s, [&t](double v) { return t.curvature(v); }); },
           py::arg("s"))
      .def("width_left",
           [](const Track& t, const Doubles& s) { return map_arc_lengths(s, [&t](double v) { return t.width_left(v); }); },
           py::arg("s"))
      .def("width_right",
           [](const Track& t, const Doubles& s) { return map_arc_lengths(s, [&t](double v) { return t.width_right(v); }); },
           py::arg("s"))
      .def("centreline", [](const Track& t) { return polyline_array(t.centreline()); },
           "The dense centreline polyline as (M, 3) rows (s, x, y)")
      .def("boundary", [](const Track& t, const std::string& side) { return polyline_array(t.boundary(side_from(side))); },
           py::arg("side"), "The boundary polyline signed_distance measures against, as (M, 3) rows (s, x, y)");
}

}  // namespace hjspar::bindings
