// Instantiates the solver for KinematicCar (one file per model keeps builds parallel).
//
// The nominal car (zero disturbance box: BasicKinematicCar<false>) is solved here and the
// disturbed car in solver_kinematic_car_disturbed.cpp. Compiled in one file, the disturbed car's
// larger sweeps changed how the compiler inlined, and so rounded, the nominal ones (float64
// values moved in their last bits); apart, the nominal sweeps are the ones they always were.
#include "solver_impl.hpp"

namespace hjspar {

namespace detail {
template <class T>
SolveReport solve_disturbed_car(const KinematicCar& car, const Grid& grid, const T* l,
                                const std::vector<double>& horizons, const SolverConfig& config, T* out,
                                const ProgressCallback& progress);
}  // namespace detail

template <>
SolveReport solve<KinematicCar, float>(const KinematicCar& car, const Grid& grid, const float* l,
                                       const std::vector<double>& horizons, const SolverConfig& config, float* out,
                                       const ProgressCallback& progress) {
  if (car.has_disturbance()) return detail::solve_disturbed_car(car, grid, l, horizons, config, out, progress);
  return solve(BasicKinematicCar<false>(car), grid, l, horizons, config, out, progress);
}

template <>
SolveReport solve<KinematicCar, double>(const KinematicCar& car, const Grid& grid, const double* l,
                                        const std::vector<double>& horizons, const SolverConfig& config, double* out,
                                        const ProgressCallback& progress) {
  if (car.has_disturbance()) return detail::solve_disturbed_car(car, grid, l, horizons, config, out, progress);
  return solve(BasicKinematicCar<false>(car), grid, l, horizons, config, out, progress);
}

}  // namespace hjspar
