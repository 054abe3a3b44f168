// Instantiates the solver for the sampled control-affine model of 1 state.
#include "solver_impl.hpp"

HJSPAR_INSTANTIATE_SOLVE_CONTROL_AFFINE(1)
