// The solver for KinematicCar with a disturbance (see solver_kinematic_car.cpp for why apart).
#include "solver_impl.hpp"

namespace hjspar::detail {

namespace {
// The disturbed car under its own name, so that solve<> takes the generic path (no nominal
// dispatch) for it.
struct DisturbedCar : KinematicCar {
  explicit DisturbedCar(const KinematicCar& car) : KinematicCar(car) {}
};
}  // namespace

template <class T>
SolveReport solve_disturbed_car(const KinematicCar& car, const Grid& grid, const T* l,
                                const std::vector<double>& horizons, const SolverConfig& config, T* out,
                                const ProgressCallback& progress) {
  return solve(DisturbedCar(car), grid, l, horizons, config, out, progress);
}

template SolveReport solve_disturbed_car<float>(const KinematicCar&, const Grid&, const float*,
                                                const std::vector<double>&, const SolverConfig&, float*,
                                                const ProgressCallback&);
template SolveReport solve_disturbed_car<double>(const KinematicCar&, const Grid&, const double*,
                                                 const std::vector<double>&, const SolverConfig&, double*,
                                                 const ProgressCallback&);

}  // namespace hjspar::detail
