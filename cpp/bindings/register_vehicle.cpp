#include "hjspar/vehicle.hpp"
#include "register.hpp"

namespace hjspar::bindings {

void register_vehicle(py::module_& m) {
  auto v = m.def_submodule("vehicle", "Car constants shared by the nominal HJ model and the simulator");
  v.attr("wheelbase") = vehicle::kWheelbase;
  v.attr("max_steer") = vehicle::kMaxSteer;
  v.attr("accel_min") = vehicle::kAccelMin;
  v.attr("accel_max") = vehicle::kAccelMax;
  v.attr("footprint_length") = vehicle::kFootprintLength;
  v.attr("footprint_width") = vehicle::kFootprintWidth;
  v.attr("control_period") = vehicle::kControlPeriod;
}

}  // namespace hjspar::bindings
