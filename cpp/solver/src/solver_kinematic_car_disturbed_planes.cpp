// The high-order plane sweep for the disturbed KinematicCar (see high_order_plane_sweep.hpp and
// run in solver_impl.hpp), apart from the nominal car's as their line sweeps are.
#include "high_order_plane_sweep.hpp"

HJSPAR_INSTANTIATE_PLANE_SWEEP(hjspar::KinematicCar)
