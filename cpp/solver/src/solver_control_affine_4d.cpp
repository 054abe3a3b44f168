// Instantiates the solver for the sampled control-affine model of 4 states.
#include "solver_impl.hpp"

HJSPAR_INSTANTIATE_SOLVE_CONTROL_AFFINE(4)
