// How dynamics read a state: through an accessor, so that grid sweeps can serve trigonometric
// functions of an axis from tables while point queries compute them directly.
#pragma once

#include <cmath>

namespace hjspar {

// A single state given by its coordinates (queries, simulation).
template <class T>
struct PointState {
  using value_type = T;
  const T* values;
  T x(int i) const { return values[i]; }
  T cos(int i) const { return std::cos(values[i]); }
  T sin(int i) const { return std::sin(values[i]); }
};

}  // namespace hjspar
