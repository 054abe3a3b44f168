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
  // The plane sweep (first order, global Lax-Friedrichs; solver_impl.hpp's plane_sweep.hpp) pads
  // the three value buffers by 2 n_last + 8 on each side, keeps tables of 6 + 2 + ndim entries per
  // node of the plane of the last two axes, and per thread up to 2 (ndim - 2) + 2 ghost planes.
  const int64_t pad = 2 * n_last + 8;
  int64_t plane_elements = 0;
  if (grid.ndim() >= 3) {
    const int64_t plane = grid.shape()[grid.ndim() - 2] * n_last;
    plane_elements = (8 + grid.ndim()) * (plane + 8) + threads * (2 * (grid.ndim() - 2) + 2) * plane;
  }
  // The high-order plane sweep (high_order_plane_sweep.hpp) keeps per thread, for a piece of at
  // most about a plane: 2 ndim derivative arrays with slack, 2 W + 1 ghost planes, ghost rows and
  // the carry rings of the outer axes (one piece per piece between neighbours along each, plus one).
  if (grid.ndim() >= 3) {
    const int64_t plane = grid.shape()[grid.ndim() - 2] * n_last + 8;
    const int64_t slack = 2 * (n_pad + 8);
    int64_t carry_planes = 0;
    for (int k = 0; k + 2 < grid.ndim(); ++k) carry_planes += grid.strides()[k] / (plane - 8) + 1;
    plane_elements += threads * (2 * grid.ndim() * (plane + slack) + 10 * plane + carry_planes * plane);
  }
  return (4 * (grid.size() + 16) + 6 * pad + plane_elements) * element_size + threads * line_elements * element_size;
}

}  // namespace hjspar
