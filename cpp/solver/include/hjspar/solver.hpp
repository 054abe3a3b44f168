// The level-set solver for avoid (safety) problems:
//   dV/dtau = H(x, grad V),  V(x, 0) = l(x),  V <- min(V, l)   (tau = look-back time >= 0),
// the HJI variational inequality of the SPAR paper's Eq. 3 integrated backwards in time.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "hjspar/dissipation.hpp"
#include "hjspar/dynamics.hpp"
#include "hjspar/finite_differences.hpp"
#include "hjspar/grid.hpp"

namespace hjspar {

enum class AvoidMode {
  kMinWithL,          // V <- min(V, l) after each step (Eq. 3)
  kMinHamiltonian,    // dV/dtau = min(H, 0) (hj_reachability's backwards_reachable_tube)
  kNone,              // plain backward reachable set of the running value, no obstacle term
};

struct SolverConfig {
  UpwindScheme upwind = UpwindScheme::kWENO5;
  int rk_order = 3;
  Dissipation dissipation = Dissipation::kGlobal;
  double cfl = 0.75;
  AvoidMode avoid = AvoidMode::kMinWithL;
  // Convergence (when the last requested horizon is infinite): every `convergence_window`
  // seconds of look-back, compare V with its value one window earlier; stop once
  // max |dV| / dtau over the window is below the tolerance (value units per second). A window,
  // rather than one step, lets through the tiny limit cycles that ENO stencil switching keeps
  // up near kinks, while still catching any real drift ...
  double convergence_tolerance = 1e-3;
  double convergence_window = 0.5;
  // ... counting only nodes where V is above this floor (before or after the window). Deep in
  // the failure set values may keep sliding (extrapolated grid edges feed them) without
  // affecting the safe set; -inf counts every node.
  double convergence_floor = -INFINITY;
  // ... or at this look-back time, whichever comes first.
  double max_horizon = 100.0;
};

enum class StopReason { kHorizon, kConverged, kMaxHorizon, kCancelled };

struct SolveReport {
  StopReason reason = StopReason::kHorizon;
  double final_time = 0.0;     // look-back time reached
  int64_t steps = 0;           // time steps taken (each of rk_order sweeps)
  double last_change_rate = 0; // max |dV| / dtau over the last step (or window, if converging)
  double time_step = 0;        // CFL-limited step used
};

// Called after each step with (look-back time, max |dV|/dtau); return false to cancel.
using ProgressCallback = std::function<bool(double, double)>;

// Solves on `grid` from initial values `l` (also the obstacle term). `horizons` are look-back
// times in non-decreasing order; the last may be +inf (run to convergence). `out` holds
// horizons.size() * grid.size() values, the value at each horizon in turn. Thread-safe.
template <class Dynamics, class T>
SolveReport solve(const Dynamics& dynamics, const Grid& grid, const T* l, const std::vector<double>& horizons,
                  const SolverConfig& config, T* out, const ProgressCallback& progress = {});

// Upper bound on the bytes a solve allocates besides its inputs and outputs.
int64_t solver_scratch_bytes(const Grid& grid, int element_size, int threads);

}  // namespace hjspar
