// Instantiates the solver for DoubleIntegrator (one file per model keeps builds parallel).
#include "solver_impl.hpp"

HJSPAR_INSTANTIATE_SOLVE(DoubleIntegrator)
