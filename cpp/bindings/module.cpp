// hjspar._core: the compiled core. Each area registers itself from its own register_*.cpp.
#include <pybind11/pybind11.h>

#include "register.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "hjspar's C++ core (private: use the hjspar package)";
#ifdef _OPENMP
  m.attr("openmp") = true;
#else
  m.attr("openmp") = false;
#endif
  hjspar::bindings::register_grid(m);
  hjspar::bindings::register_vehicle(m);
  hjspar::bindings::register_dynamics(m);
  hjspar::bindings::register_solver(m);
  hjspar::bindings::register_track(m);
  hjspar::bindings::register_sim(m);
  hjspar::bindings::register_track_value(m);
}
