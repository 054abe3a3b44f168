// The high-order plane sweep for the nominal KinematicCar (see high_order_plane_sweep.hpp and run
// in solver_impl.hpp; the disturbed car keeps the line sweep, see kHighOrderByPlanes).
#include "high_order_plane_sweep.hpp"

HJSPAR_INSTANTIATE_PLANE_SWEEP(hjspar::BasicKinematicCar<false>)
