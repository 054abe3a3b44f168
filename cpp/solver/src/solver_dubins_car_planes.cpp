// The high-order plane sweep for DubinsCar (see high_order_plane_sweep.hpp and run in solver_impl.hpp).
#include "high_order_plane_sweep.hpp"

HJSPAR_INSTANTIATE_PLANE_SWEEP(hjspar::DubinsCar)
