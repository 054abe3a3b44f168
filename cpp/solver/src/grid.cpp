#include "hjspar/grid.hpp"

#include <cmath>
#include <limits>

namespace hjspar {

Grid::Grid(std::vector<double> lo, std::vector<double> hi, std::vector<int64_t> shape,
           std::vector<bool> periodic)
    : lo_(std::move(lo)), hi_(std::move(hi)), shape_(std::move(shape)), periodic_(std::move(periodic)) {
  const size_t d = shape_.size();
  if (d == 0) throw std::invalid_argument("grid: at least one axis is needed");
  if (lo_.size() != d || hi_.size() != d || periodic_.size() != d)
    throw std::invalid_argument("grid: lo, hi, shape and periodic must all have one entry per axis");
  spacing_.resize(d);
  strides_.resize(d);
  size_ = 1;
  for (size_t k = 0; k < d; ++k) {
    const std::string axis = "grid axis " + std::to_string(k);
    if (!std::isfinite(lo_[k]) || !std::isfinite(hi_[k]))
      throw std::invalid_argument(axis + ": bounds must be finite");
    if (!(hi_[k] > lo_[k])) throw std::invalid_argument(axis + ": hi must be greater than lo");
    const int64_t min_nodes = periodic_[k] ? 3 : 2;
    if (shape_[k] < min_nodes)
      throw std::invalid_argument(axis + ": needs at least " + std::to_string(min_nodes) + " nodes, got " +
                                  std::to_string(shape_[k]));
    spacing_[k] = (hi_[k] - lo_[k]) / static_cast<double>(periodic_[k] ? shape_[k] : shape_[k] - 1);
    if (size_ > std::numeric_limits<int64_t>::max() / shape_[k])
      throw std::invalid_argument("grid: too many cells");
    size_ *= shape_[k];
  }
  int64_t stride = 1;
  for (size_t k = d; k-- > 0;) {
    strides_[k] = stride;
    stride *= shape_[k];
  }
}

}  // namespace hjspar
