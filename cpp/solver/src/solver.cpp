#include "hjspar/solver.hpp"

namespace hjspar {

int64_t solver_scratch_bytes(const Grid& grid, int element_size, int threads) {
  // Four full buffers (value, two Runge-Kutta stages, a padded copy of l) plus, per thread, the
  // line scratch of solver_impl.hpp's LineScratch (sized for the widest stencil, W = 3) and the
  // carry rings of the outer axes (one line per line between neighbours along each).
  // (9 line buffers: ghosts, result and the line-wise models' two.)
  const int64_t n_last = grid.shape().back();
  const int64_t n_pad = (n_last + 7) / 8 * 8;
  const int64_t block = n_pad + 8;
  int64_t carry_lines = 0;
  for (int k = 0; k + 1 < grid.ndim(); ++k) carry_lines += grid.strides()[k] / n_last;
  const int64_t line_elements =
      (n_pad + 8 + 6) + 9 * n_pad + 2 * (8 + grid.ndim() * block) + grid.ndim() * block + n_pad + carry_lines * n_pad;
  return 4 * (grid.size() + 16) * element_size + threads * line_elements * element_size;
}

}  // namespace hjspar
