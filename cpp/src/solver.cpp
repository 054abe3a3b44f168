#include "hjspar/solver.hpp"

namespace hjspar {

int64_t solver_scratch_bytes(const Grid& grid, int element_size, int threads) {
  // Four full buffers (value, two Runge-Kutta stages, a padded copy of l) plus line scratch.
  const int64_t n_last = grid.shape().back();
  const int64_t n_pad = (n_last + 7) / 8 * 8;
  const int64_t line_bytes = (n_pad + 6 + 8 * n_pad + 3 * grid.ndim() * n_pad) * element_size;
  return 4 * (grid.size() + 16) * element_size + threads * line_bytes;
}

}  // namespace hjspar
