// solve() and queries on solved values. Arrays pass without copies; the GIL is released while
// C++ runs, and re-taken once per time step to check for signals (Ctrl-C) and call the Python
// progress callback.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <cmath>
#include <cstdio>
#include <string>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "hjspar/control_affine.hpp"
#include "hjspar/interpolation.hpp"
#include "hjspar/solver.hpp"
#include "hjspar/state.hpp"
#include "register.hpp"

namespace hjspar::bindings {
namespace {

template <class T>
using CArray = py::array_t<T, py::array::c_style>;
using States = py::array_t<double, py::array::c_style | py::array::forcecast>;

void check_values(const py::array& values, const Grid& grid, const char* name) {
  if (values.ndim() != grid.ndim())
    throw py::value_error(std::string(name) + ": expected " + std::to_string(grid.ndim()) + " axes, got " +
                          std::to_string(values.ndim()));
  for (int k = 0; k < grid.ndim(); ++k)
    if (values.shape(k) != grid.shape()[k])
      throw py::value_error(std::string(name) + ": shape does not match the grid along axis " + std::to_string(k));
  if (!(values.flags() & py::array::c_style)) throw py::value_error(std::string(name) + ": must be C-contiguous");
}

// A solve needing more time steps than this never ends in practice (1e9 steps of the smallest
// grid take hours): its model or grid is wrong (a wheelbase of 1e-300 gives a step of 1e-302 s).
constexpr double kMaxTimeSteps = 1e9;

// Watches the first time step that is not cut short by a horizon: it is the CFL step, and
// refuses a solve that could not finish with it (the C++ core would loop on it for ever).
class StepCheck {
 public:
  StepCheck(const std::vector<double>& horizons, double max_horizon) : horizons_(horizons) {
    const double last = horizons.empty() ? 0.0 : horizons.back();
    final_ = std::isinf(last) ? max_horizon : last;
    max_horizon_ = max_horizon;
  }

  void operator()(double tau) {
    if (checked_) return;
    const double target = next_target(previous_);
    const double dt = tau - previous_;
    if (!(tau >= target * (1 - 1e-12))) {  // a full CFL step, not the rest of a horizon
      checked_ = true;
      if (!(dt > 0) || final_ / dt > kMaxTimeSteps)
        throw py::value_error("solve: the time step came out at " + format(dt) + " s (the CFL limit of the model on " +
                              "this grid), so reaching " + format(final_) + " s would take more than 1e9 steps; " +
                              "check the model's parameters and the grid's spacing");
    }
    previous_ = tau;
  }

 private:
  double next_target(double tau) const {
    for (double h : horizons_)
      if (h > tau) return std::isinf(h) ? max_horizon_ : h;
    return max_horizon_;
  }
  static std::string format(double x) {
    char text[32];
    std::snprintf(text, sizeof text, "%.3g", x);
    return text;
  }

  const std::vector<double>& horizons_;
  double final_ = 0.0, max_horizon_ = 0.0, previous_ = 0.0;
  bool checked_ = false;
};

template <class Model, class T>
py::tuple solve_typed(const Model& model, const Grid& grid, const CArray<T>& l, const std::vector<double>& horizons,
                      const SolverConfig& config, const py::object& progress) {
  std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(horizons.size())};
  for (auto n : grid.shape()) shape.push_back(static_cast<py::ssize_t>(n));
  CArray<T> out(shape);
  // Always installed, with or without a Python callback: Ctrl-C (any signal with a Python
  // handler) ends the solve within one time step, and a step too small to finish is refused.
  // The C++ core knows nothing of Python; this hook costs a GIL round trip per time step.
  StepCheck step_check(horizons, config.max_horizon);
  const ProgressCallback callback = [&progress, &step_check](double tau, double rate) {
    py::gil_scoped_acquire acquire;
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();
    step_check(tau);
    if (progress.is_none()) return true;
    const py::object keep_going = progress(tau, rate);
    return keep_going.is_none() || keep_going.template cast<bool>();  // only False cancels
  };
  SolveReport report;
  {
    py::gil_scoped_release release;
    report = solve<Model, T>(model, grid, l.data(), horizons, config, out.mutable_data(), callback);
  }
  return py::make_tuple(out, report);
}

template <class Model>
void bind_solve(py::module_& m) {
  m.def(
      "solve",
      [](const Model& model, const Grid& grid, const py::array& l, const std::vector<double>& horizons,
         const SolverConfig& config, const py::object& progress) {
        check_values(l, grid, "l");
        if (py::isinstance<CArray<float>>(l))
          return solve_typed<Model, float>(model, grid, l.cast<CArray<float>>(), horizons, config, progress);
        if (py::isinstance<CArray<double>>(l))
          return solve_typed<Model, double>(model, grid, l.cast<CArray<double>>(), horizons, config, progress);
        throw py::value_error("l: dtype must be float32 or float64");
      },
      py::arg("dynamics"), py::arg("grid"), py::arg("l"), py::arg("horizons"), py::arg("config"),
      py::arg("progress") = py::none());
}

// solve_control_affine: a control-affine model from its samples on the grid. Each term is
// (kind, row, col, value) with kind 0, 1, 2 for f, G, H and value a float (the same at every
// node) or a 1-D array of l's dtype holding grid.size() + kSamplePadding samples.
template <int D, class T>
py::tuple solve_control_affine_typed(const Grid& grid, const CArray<T>& l, const std::vector<double>& horizons,
                                     const SolverConfig& config, const py::object& progress, const py::list& terms,
                                     const std::vector<double>& u_lo, const std::vector<double>& u_hi,
                                     const std::vector<double>& d_lo, const std::vector<double>& d_hi) {
  std::vector<AffineEntry<T>> entries[3];
  std::vector<CArray<T>> keep_alive;  // the samples the model points into
  for (const auto& item : terms) {
    const auto term = item.cast<py::tuple>();
    if (term.size() != 4) throw py::value_error("solve_control_affine: each term is (kind, row, col, value)");
    const int kind = term[0].cast<int>();
    if (kind < 0 || kind > 2) throw py::value_error("solve_control_affine: term kind must be 0 (f), 1 (G) or 2 (H)");
    AffineEntry<T> e;
    e.row = term[1].cast<int>();
    e.col = term[2].cast<int>();
    if (py::isinstance<py::array>(term[3])) {
      if (!py::isinstance<CArray<T>>(term[3]))
        throw py::value_error("solve_control_affine: samples must be C-contiguous arrays of l's dtype");
      auto samples = term[3].cast<CArray<T>>();
      if (samples.ndim() != 1 || samples.shape(0) != grid.size() + kSamplePadding)
        throw py::value_error("solve_control_affine: samples must hold grid.size + " +
                              std::to_string(kSamplePadding) + " values");
      e.samples = samples.data();
      keep_alive.push_back(samples);
    } else {
      e.constant = T(term[3].cast<double>());
    }
    entries[kind].push_back(e);
  }
  const SampledControlAffine<D, T> model(entries[0], entries[1], entries[2], u_lo, u_hi, d_lo, d_hi);
  return solve_typed<SampledControlAffine<D, T>, T>(model, grid, l, horizons, config, progress);
}

template <int D>
py::tuple solve_control_affine_dim(const Grid& grid, const py::array& l, const std::vector<double>& horizons,
                                   const SolverConfig& config, const py::object& progress, const py::list& terms,
                                   const std::vector<double>& u_lo, const std::vector<double>& u_hi,
                                   const std::vector<double>& d_lo, const std::vector<double>& d_hi) {
  if (py::isinstance<CArray<float>>(l))
    return solve_control_affine_typed<D, float>(grid, l.cast<CArray<float>>(), horizons, config, progress, terms,
                                                u_lo, u_hi, d_lo, d_hi);
  if (py::isinstance<CArray<double>>(l))
    return solve_control_affine_typed<D, double>(grid, l.cast<CArray<double>>(), horizons, config, progress, terms,
                                                 u_lo, u_hi, d_lo, d_hi);
  throw py::value_error("l: dtype must be float32 or float64");
}

void bind_solve_control_affine(py::module_& m) {
  m.attr("control_affine_padding") = kSamplePadding;
  m.attr("control_affine_max_states") = 5;
  m.def(
      "solve_control_affine",
      [](const Grid& grid, const py::array& l, const std::vector<double>& horizons, const SolverConfig& config,
         const py::object& progress, const py::list& terms, const std::vector<double>& u_lo,
         const std::vector<double>& u_hi, const std::vector<double>& d_lo, const std::vector<double>& d_hi) {
        check_values(l, grid, "l");
        switch (grid.ndim()) {
          case 1: return solve_control_affine_dim<1>(grid, l, horizons, config, progress, terms, u_lo, u_hi, d_lo, d_hi);
          case 2: return solve_control_affine_dim<2>(grid, l, horizons, config, progress, terms, u_lo, u_hi, d_lo, d_hi);
          case 3: return solve_control_affine_dim<3>(grid, l, horizons, config, progress, terms, u_lo, u_hi, d_lo, d_hi);
          case 4: return solve_control_affine_dim<4>(grid, l, horizons, config, progress, terms, u_lo, u_hi, d_lo, d_hi);
          case 5: return solve_control_affine_dim<5>(grid, l, horizons, config, progress, terms, u_lo, u_hi, d_lo, d_hi);
          default: throw py::value_error("ControlAffine: the solver is built for 1 to 5 states");
        }
      },
      py::arg("grid"), py::arg("l"), py::arg("horizons"), py::arg("config"), py::arg("progress"), py::arg("terms"),
      py::arg("control_lo"), py::arg("control_hi"), py::arg("disturbance_lo"), py::arg("disturbance_hi"));
}

// Runs fn(row index) over the states in parallel (queries are independent).
template <class Fn>
void for_each_state(py::ssize_t n, Fn fn) {
  py::gil_scoped_release release;
#pragma omp parallel for schedule(static) if (n > 4096)
  for (py::ssize_t i = 0; i < n; ++i) fn(i);
}

template <int D, class T>
py::array_t<double> interpolate_typed(const Grid& grid, const CArray<T>& values, const States& states, bool grad) {
  const py::ssize_t n = states.shape(0);
  py::array_t<double> out = grad ? py::array_t<double>({n, static_cast<py::ssize_t>(D)}) : py::array_t<double>(n);
  const double* x = states.data();
  const T* v = values.data();
  double* r = out.mutable_data();
  for_each_state(n, [&](py::ssize_t i) {
    if (grad)
      interpolate<D, T>(grid, v, x + i * D, r + i * D);
    else
      r[i] = interpolate<D, T>(grid, v, x + i * D);
  });
  return out;
}

template <int D>
py::array_t<double> interpolate_dim(const Grid& grid, const py::array& values, const States& states, bool grad) {
  if (py::isinstance<CArray<float>>(values))
    return interpolate_typed<D, float>(grid, values.cast<CArray<float>>(), states, grad);
  if (py::isinstance<CArray<double>>(values))
    return interpolate_typed<D, double>(grid, values.cast<CArray<double>>(), states, grad);
  throw py::value_error("values: dtype must be float32 or float64");
}

py::array_t<double> interpolate_any(const Grid& grid, const py::array& values, const States& states, bool grad) {
  check_values(values, grid, "values");
  if (states.ndim() != 2 || states.shape(1) != grid.ndim())
    throw py::value_error("states: expected an array of shape (N, " + std::to_string(grid.ndim()) + ")");
  switch (grid.ndim()) {
    case 1: return interpolate_dim<1>(grid, values, states, grad);
    case 2: return interpolate_dim<2>(grid, values, states, grad);
    case 3: return interpolate_dim<3>(grid, values, states, grad);
    case 4: return interpolate_dim<4>(grid, values, states, grad);
    case 5: return interpolate_dim<5>(grid, values, states, grad);
    case 6: return interpolate_dim<6>(grid, values, states, grad);
    default: throw py::value_error("interpolation supports 1 to 6 dimensions");
  }
}

}  // namespace

void register_solver(py::module_& m) {
  py::enum_<UpwindScheme>(m, "UpwindScheme")
      .value("first_order", UpwindScheme::kFirstOrder)
      .value("eno2", UpwindScheme::kENO2)
      .value("weno3", UpwindScheme::kWENO3)
      .value("weno5", UpwindScheme::kWENO5);
  py::enum_<Dissipation>(m, "Dissipation").value("global_", Dissipation::kGlobal).value("local", Dissipation::kLocal);
  py::enum_<AvoidMode>(m, "AvoidMode")
      .value("min_with_l", AvoidMode::kMinWithL)
      .value("min_hamiltonian", AvoidMode::kMinHamiltonian)
      .value("none", AvoidMode::kNone);
  py::enum_<StopReason>(m, "StopReason")
      .value("horizon", StopReason::kHorizon)
      .value("converged", StopReason::kConverged)
      .value("max_horizon", StopReason::kMaxHorizon)
      .value("cancelled", StopReason::kCancelled);

  py::class_<SolverConfig>(m, "SolverConfig")
      .def(py::init<>())
      .def_readwrite("upwind", &SolverConfig::upwind)
      .def_readwrite("rk_order", &SolverConfig::rk_order)
      .def_readwrite("dissipation", &SolverConfig::dissipation)
      .def_readwrite("cfl", &SolverConfig::cfl)
      .def_readwrite("avoid", &SolverConfig::avoid)
      .def_readwrite("convergence_tolerance", &SolverConfig::convergence_tolerance)
      .def_readwrite("convergence_window", &SolverConfig::convergence_window)
      .def_readwrite("convergence_floor", &SolverConfig::convergence_floor)
      .def_readwrite("max_horizon", &SolverConfig::max_horizon);

  py::class_<SolveReport>(m, "SolveReport")
      .def_readonly("reason", &SolveReport::reason)
      .def_readonly("final_time", &SolveReport::final_time)
      .def_readonly("steps", &SolveReport::steps)
      .def_readonly("last_change_rate", &SolveReport::last_change_rate)
      .def_readonly("time_step", &SolveReport::time_step);

#define HJSPAR_BIND_SOLVE(Model) bind_solve<Model>(m);
  HJSPAR_FOR_EACH_DYNAMICS(HJSPAR_BIND_SOLVE)
#undef HJSPAR_BIND_SOLVE
  bind_solve_control_affine(m);

  m.def(
      "interpolate",
      [](const Grid& g, const py::array& v, const States& s) { return interpolate_any(g, v, s, false); },
      py::arg("grid"), py::arg("values"), py::arg("states"));
  m.def(
      "gradient", [](const Grid& g, const py::array& v, const States& s) { return interpolate_any(g, v, s, true); },
      py::arg("grid"), py::arg("values"), py::arg("states"));
  m.def("scratch_bytes", &solver_scratch_bytes, py::arg("grid"), py::arg("element_size"), py::arg("threads"));
  m.def("max_threads", []() {
#ifdef _OPENMP
    return omp_get_max_threads();
#else
    return 1;
#endif
  });
  m.def(
      "set_threads",
      [](int n) {
#ifdef _OPENMP
        omp_set_num_threads(n);
#else
        (void)n;
#endif
      },
      py::arg("n"));
}

}  // namespace hjspar::bindings
