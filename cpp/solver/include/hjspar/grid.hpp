// Uniform, node-centred N-dimensional state grids.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace hjspar {

// A uniform grid. Non-periodic axes hold nodes lo..hi inclusive; periodic axes hold n nodes
// lo, lo + h, ..., hi - h (hi is the same point as lo). Row-major: the last axis is contiguous.
class Grid {
 public:
  Grid(std::vector<double> lo, std::vector<double> hi, std::vector<int64_t> shape,
       std::vector<bool> periodic);

  int ndim() const { return static_cast<int>(shape_.size()); }
  int64_t size() const { return size_; }
  const std::vector<double>& lo() const { return lo_; }
  const std::vector<double>& hi() const { return hi_; }
  const std::vector<int64_t>& shape() const { return shape_; }
  const std::vector<bool>& periodic() const { return periodic_; }
  const std::vector<double>& spacing() const { return spacing_; }
  const std::vector<int64_t>& strides() const { return strides_; }

  double coordinate(int axis, int64_t i) const { return lo_[axis] + static_cast<double>(i) * spacing_[axis]; }
  // The extent covered by nodes along an axis (for periodic axes, the period).
  double period(int axis) const { return hi_[axis] - lo_[axis]; }

 private:
  std::vector<double> lo_, hi_;
  std::vector<int64_t> shape_;
  std::vector<bool> periodic_;
  std::vector<double> spacing_;
  std::vector<int64_t> strides_;
  int64_t size_ = 0;
};

}  // namespace hjspar
