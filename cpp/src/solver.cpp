#include "hjspar/solver.hpp"

namespace hjspar {

int64_t solver_scratch_bytes(const Grid& grid, int element_size, int threads) {
  // Three full buffers (value and two Runge-Kutta stages) plus per-thread line scratch.
  const int64_t n_last = grid.shape().back();
  const int64_t line_bytes = (n_last + 6 + 6 * n_last + 2 * grid.ndim() * n_last) * element_size;
  return 3 * grid.size() * element_size + threads * line_bytes;
}

}  // namespace hjspar
