// Instantiates the solver for KinematicCar (one file per model keeps builds parallel).
#include "solver_impl.hpp"

HJSPAR_INSTANTIATE_SOLVE(KinematicCar)
