// Total-variation-diminishing Runge-Kutta schemes (Shu & Osher) as stage tables.
//
// Stage s computes  U_s = a_s * U_0 + b_s * (U_{s-1} + dt * L(U_{s-1})),  with U_{-1} := U_0,
// and the last stage is the new value. Written this way every stage is one fused sweep.
#pragma once

#include <array>
#include <stdexcept>

namespace hjspar {

struct RungeKuttaStage {
  double a, b;
};

struct RungeKuttaScheme {
  int order;
  int num_stages;
  std::array<RungeKuttaStage, 3> stages;
};

inline RungeKuttaScheme tvd_runge_kutta(int order) {
  switch (order) {
    case 1: return {1, 1, {{{0.0, 1.0}, {0, 0}, {0, 0}}}};
    case 2: return {2, 2, {{{0.0, 1.0}, {0.5, 0.5}, {0, 0}}}};
    case 3: return {3, 3, {{{0.0, 1.0}, {0.75, 0.25}, {1.0 / 3.0, 2.0 / 3.0}}}};
    default: throw std::invalid_argument("time integration: TVD Runge-Kutta order must be 1, 2 or 3");
  }
}

}  // namespace hjspar
