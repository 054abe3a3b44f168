// Lax-Friedrichs numerical Hamiltonian: H(x, (p- + p+)/2) plus artificial dissipation
// sum_i alpha_i (p+_i - p-_i) / 2 (the sign that diffuses in look-back time).
#pragma once

namespace hjspar {

enum class Dissipation {
  kGlobal,  // alpha_i = max over the whole grid of the dynamics' bound on |dH/dp_i|
  kLocal,   // alpha_i = that bound at the node itself (less smearing, same stability)
};

}  // namespace hjspar
