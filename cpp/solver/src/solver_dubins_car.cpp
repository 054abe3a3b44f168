// Instantiates the solver for DubinsCar (one file per model keeps builds parallel).
#include "solver_impl.hpp"

HJSPAR_INSTANTIATE_SOLVE(DubinsCar)
