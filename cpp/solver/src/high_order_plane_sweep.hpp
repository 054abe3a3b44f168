// The sweep of the schemes that carry interfaces (ENO2, WENO3, WENO5) over pieces of the planes
// of the two inner axes, for models with kPlaneState under global Lax-Friedrichs (issue 18).
// Included only by the solver_<model>_planes.cpp files, which instantiate it for their model.
//
// The scheme is the line sweep's, node for node: every interface comes from the same kernel
// (interfaces_between_lines, not inlined) on the same stencil values, ghosts wrapped or
// extrapolated the same way, and the stage update is update_line's arithmetic. What differs is
// only where the work is done:
// - along the outer axes and the plane's rows one kernel call covers a whole piece of the plane
//   (contiguous nodes: the car's 31 x 36 (v, psi) plane is one piece) rather than a 36-node line
//   padded to 40 lanes: no padded lanes, no per-line set-up, and loops long enough for the
//   out-of-order core to overlap the kernel's latency chains (a 5-iteration loop drains them on
//   every call);
// - the rows' interfaces read the plane in place; only those whose stencil reaches past the
//   plane's edge read a copy of their rows with ghost rows;
// - an outer axis's carried interface is read where it lies: the rings have one slot more than
//   the pieces between neighbours, so the slot read is not the one written;
// - the update runs once per piece and writes the stage's values straight into place.
// Only the last axis goes line by line (differentiate_along_line), copied into the piece.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "solver_impl.hpp"

namespace hjspar::detail {

// A piece is whole rows of a plane, of at most about this many nodes (at least one row): large
// enough for long kernel loops, small enough that a piece's derivatives stay near L1.
constexpr int64_t kHighOrderPiece = 1152;

// How a grid's planes split into pieces of whole rows.
struct PlanePieces {
  int64_t rows_per_piece, pieces;
  PlanePieces(int64_t rows, int64_t cols) {
    const int64_t wanted = std::max<int64_t>(1, (rows * cols + kHighOrderPiece - 1) / kHighOrderPiece);
    rows_per_piece = (rows + wanted - 1) / wanted;
    pieces = (rows + rows_per_piece - 1) / rows_per_piece;
  }
};

// Per-thread scratch. The derivatives of axis k lie at minus(k)[j], plus(k)[j] for node j of the
// piece; each axis has `slack` spare nodes before and after, which take the row interfaces' D+
// of the row before the piece and D- of the row after it, and the kernels' padded lanes.
template <class T, int D, int W>
struct PieceScratch {
  int64_t piece_pad, slack, stride;
  std::vector<T> minus_storage, plus_storage;
  std::vector<T> ghost_planes;  // ghost planes of a non-periodic outer axis, by stencil slot
  std::vector<T> ghost_rows;    // rows with ghost rows for the row interfaces at the plane's edges
  std::vector<T> discard;       // D+ of an uncarried interface i - 1/2 (not needed)
  // carry[k]: D- along outer axis k of the piece one step further along k, by item (plane *
  // pieces + piece) modulo the ring's slots.
  std::vector<std::vector<T>> carry;
  LineScratch<T, D, W> line;  // the last axis, line by line

  PieceScratch(int64_t cols, int64_t rows_per_piece, const int64_t* pieces_along)
      : piece_pad(padded_length(rows_per_piece * cols)), slack(padded_length(cols) + kLanes),
        stride(piece_pad + 2 * slack), minus_storage(D * stride), plus_storage(D * stride),
        ghost_planes((2 * W + 1) * piece_pad), ghost_rows((rows_per_piece + 3 * W) * cols + kLanes),
        discard(piece_pad), carry(D - 2), line(padded_length(cols), pieces_along, false) {
    for (int k = 0; k < D - 2; ++k) carry[k].assign((pieces_along[k] + 1) * piece_pad, T(0));
  }
  T* minus(int k) { return minus_storage.data() + k * stride + slack; }
  T* plus(int k) { return plus_storage.data() + k * stride + slack; }
  T* carry_slot(int k, int64_t item, int64_t pieces_along) {
    return carry[k].data() + (item % (pieces_along + 1)) * piece_pad;
  }
};

// The plane's rows (axis D - 2) for the piece of rows [p0, p1): the interfaces r - 1/2 for r in
// [p0, p1] give D+ of row r - 1 (at plus, row r - 1 - p0) and D- of row r (at minus). An
// interface's stencil is rows r - W .. r + W - 1: read in place where it lies in the plane,
// else from a copy with ghost rows (as differentiate_across_lines makes its ghost lines).
template <class Scheme, class T>
void row_interfaces(const T* plane, int64_t rows, int64_t cols, bool periodic, int64_t p0, int64_t p1, T inv_dx,
                    T* ghost_rows, T* minus, T* plus) {
  constexpr int W = Scheme::kWidth;
  auto block = [&](int64_t ra, int64_t rb) {  // the interfaces r - 1/2 for r in [ra, rb]
    if (ra > rb) return;
    const int64_t first = ra - W, last = rb + W - 1;  // the stencil's rows
    const T* base = plane + first * cols;
    if (first < 0 || last >= rows) {
      for (int64_t q = first; q <= last; ++q) {
        T* dst = ghost_rows + (q - first) * cols;
        if (q >= 0 && q < rows) {
          std::copy(plane + q * cols, plane + (q + 1) * cols, dst);
        } else if (periodic) {
          const int64_t wrapped = ((q % rows) + rows) % rows;
          std::copy(plane + wrapped * cols, plane + (wrapped + 1) * cols, dst);
        } else {
          const bool below = q < 0;
          const T* edge = plane + (below ? 0 : rows - 1) * cols;
          const T* inner = edge + (below ? cols : -cols);
          const int m = static_cast<int>(below ? -q : q - (rows - 1));
          for (int64_t c = 0; c < cols; ++c) dst[c] = extrapolate(edge[c], inner[c], m);
        }
      }
      base = ghost_rows;
    }
    const T* lines[2 * W];
    for (int j = 0; j < 2 * W; ++j) lines[j] = base + j * cols;
    interfaces_between_lines<Scheme>(lines, padded_length((rb - ra + 1) * cols), inv_dx, plus + (ra - 1 - p0) * cols,
                                     minus + (ra - p0) * cols);
  };
  // In order, so that a block's padded lanes are overwritten by the next block's values.
  const int64_t lo = std::max<int64_t>(p0, W), hi = std::min<int64_t>(p1, rows - W);
  if (lo <= hi) {
    block(p0, lo - 1);
    block(lo, hi);
    block(hi + 1, p1);
  } else {
    block(p0, p1);
  }
}

// Outer axis k for a piece at index i along k (piece: its first node; stride: the axis's, in
// nodes): D+ from the interface i + 1/2, whose D- of the piece one step further along k goes to
// carry_out; D- from i - 1/2, carried in (carried_in) or computed. Returns where D- lies.
template <class Scheme, class T, int D, int W>
const T* outer_interfaces(const T* piece, int64_t i, int64_t n, int64_t stride, bool periodic, int64_t n_pad, T inv_dx,
                          const T* carried_in, T* carry_out, T* minus, T* plus, PieceScratch<T, D, W>& s) {
  const T* at[2 * W + 1];  // at[j + W]: the piece j steps along the axis, j in [-W, W]
  for (int j = -W; j <= W; ++j) {
    const int64_t ij = i + j;
    if (ij >= 0 && ij < n) {
      at[j + W] = piece + j * stride;
    } else if (periodic) {
      at[j + W] = piece + (((ij % n) + n) % n - i) * stride;
    } else {
      const bool below = ij < 0;
      const T* edge = piece + ((below ? 0 : n - 1) - i) * stride;
      const T* inner = edge + (below ? stride : -stride);
      const int m = static_cast<int>(below ? -ij : ij - (n - 1));
      T* ghost = s.ghost_planes.data() + (j + W) * s.piece_pad;
      for (int64_t c = 0; c < n_pad; ++c) ghost[c] = extrapolate(edge[c], inner[c], m);
      at[j + W] = ghost;
    }
  }
  if (!carried_in) interfaces_between_lines<Scheme>(at, n_pad, inv_dx, s.discard.data(), minus);
  interfaces_between_lines<Scheme>(at + 1, n_pad, inv_dx, plus, carry_out);
  return carried_in ? carried_in : minus;
}

// The stage update of a piece's n nodes, update_line's arithmetic with alpha from the plane
// tables: out = a u0 + b (in + dt rate). Returns max |out - u0| on the final stage, else 0.
template <class Dyn, class T, AvoidMode Avoid, bool Final, int D>
T update_piece(const Dyn& dyn, const PlaneTables<T, D>& tab, const PlaneNodeState<T, D>& state, int64_t begin,
               int64_t n, const T* const* minus, const T* const* plus, const T* __restrict in,
               const T* __restrict u0, const T* __restrict l, T a, T b, T dt, T* __restrict out) {
  const T* alpha[D];
  const T* dm[D];
  const T* dp[D];
  for (int k = 0; k < D; ++k) alpha[k] = tab.alpha.data() + k * tab.stride + begin, dm[k] = minus[k], dp[k] = plus[k];
  // A local copy: copied through the reference at every node, the state kept the loop scalar.
  const PlaneNodeState<T, D> plane_state = state;
  // ivdep rather than omp simd, as in first_order_nodes: under omp simd the loop stays scalar.
#pragma GCC ivdep
  for (int64_t j = 0; j < n; ++j) {
    PlaneNodeState<T, D> x = plane_state;
    x.j = begin + j;
    T p[D];  // the costate (D- + D+) / 2
    for (int k = 0; k < D; ++k) p[k] = T(0.5) * (dm[k][j] + dp[k][j]);
    T rate = dyn.hamiltonian(x, p);
    for (int k = 0; k < D; ++k) rate += alpha[k][j] * (T(0.5) * (dp[k][j] - dm[k][j]));
    if constexpr (Avoid == AvoidMode::kMinHamiltonian) rate = std::min(rate, T(0));
    T v = a * u0[j] + b * (in[j] + dt * rate);
    if constexpr (Final && Avoid == AvoidMode::kMinWithL) {
      const T obstacle = l[j];
      v = v < obstacle ? v : obstacle;
    }
    out[j] = v;
  }
  T change = 0;
  if constexpr (Final) {
#pragma omp simd reduction(max : change)
    for (int64_t j = 0; j < n; ++j) change = std::max(change, std::abs(out[j] - u0[j]));
  }
  return change;
}

// One Runge-Kutta stage by plane pieces (the contract of sweep in solver_impl.hpp).
template <class Dyn, class T, class Scheme, AvoidMode Avoid>
T high_order_plane_sweep(const Dyn& dyn, const Grid& g, const AxisTables<T>& axes,
                         const PlaneTables<T, Dyn::kStateDim>& tab, const T* in, const T* u0, const T* l, T a, T b,
                         T dt, bool final_stage, T* out) {
  constexpr int D = Dyn::kStateDim;
  constexpr int O = D - 2;  // outer axes
  constexpr int W = Scheme::kWidth;
  const int64_t size = tab.size, rows = tab.rows, cols = tab.cols;
  const int64_t planes = g.size() / size;
  const PlanePieces split(rows, cols);
  const int64_t items = planes * split.pieces;
  int64_t pieces_along[D] = {};  // items between neighbours along each outer axis
  for (int k = 0; k < O; ++k) pieces_along[k] = g.strides()[k] / size * split.pieces;
  T inv_dx[D];
  for (int k = 0; k < D; ++k) inv_dx[k] = T(1.0 / g.spacing()[k]);
  const int64_t per_chunk = chunk_lines(items);
  const int64_t chunks = (items + per_chunk - 1) / per_chunk;
  T max_change = 0;

#pragma omp parallel reduction(max : max_change)
  {
    PieceScratch<T, D, W> s(cols, split.rows_per_piece, pieces_along);
#pragma omp for schedule(dynamic, 1)
    for (int64_t chunk = 0; chunk < chunks; ++chunk) {
      const int64_t first = chunk * per_chunk, last_item = std::min(items, first + per_chunk);
      for (int64_t item = first; item < last_item; ++item) {
        const int64_t plane = item / split.pieces;
        const int64_t p0 = (item % split.pieces) * split.rows_per_piece, p1 = std::min(rows, p0 + split.rows_per_piece);
        const int64_t begin = p0 * cols, n = (p1 - p0) * cols, n_pad = padded_length(n);
        const int64_t offset = plane * size;
        const T* here = in + offset;
        const T* minus[D];
        const T* plus[D];
        // The last axis, line by line.
        T* dm = s.minus(D - 1);
        T* dp = s.plus(D - 1);
        for (int64_t r = p0; r < p1; ++r) {
          differentiate_along_line<Scheme>(g, here + r * cols, cols, inv_dx[D - 1], s.line);
          const T* line_dm = s.line.d_minus() + (D - 1) * s.line.stride;
          const T* line_dp = s.line.d_plus() + (D - 1) * s.line.stride;
          std::copy(line_dm, line_dm + cols, dm + (r - p0) * cols);
          std::copy(line_dp, line_dp + cols, dp + (r - p0) * cols);
        }
        minus[D - 1] = dm, plus[D - 1] = dp;
        // The plane's rows.
        row_interfaces<Scheme>(here, rows, cols, g.periodic()[D - 2], p0, p1, inv_dx[D - 2], s.ghost_rows.data(),
                               s.minus(D - 2), s.plus(D - 2));
        minus[D - 2] = s.minus(D - 2), plus[D - 2] = s.plus(D - 2);
        // The outer axes.
        T fixed_x[D], fixed_cos[D], fixed_sin[D];
        int64_t rest = plane;
        for (int k = O - 1; k >= 0; --k) {
          const int64_t n_k = g.shape()[k], i = rest % n_k;
          rest /= n_k;
          fixed_x[k] = axes.coord[k][i], fixed_cos[k] = axes.cos[k][i], fixed_sin[k] = axes.sin[k][i];
          const bool carried = i > 0 && item - pieces_along[k] >= first;
          const T* carried_in = carried ? s.carry_slot(k, item - pieces_along[k], pieces_along[k]) : nullptr;
          minus[k] = outer_interfaces<Scheme>(here + begin, i, n_k, g.strides()[k], g.periodic()[k], n_pad, inv_dx[k],
                                              carried_in, s.carry_slot(k, item, pieces_along[k]), s.minus(k),
                                              s.plus(k), s);
          plus[k] = s.plus(k);
        }
        // Lax-Friedrichs Hamiltonian and the stage update.
        const PlaneNodeState<T, D> state = tab.node(fixed_x, fixed_cos, fixed_sin, 0);
        const int64_t at = offset + begin;
        const T change =
            final_stage ? update_piece<Dyn, T, Avoid, true>(dyn, tab, state, begin, n, minus, plus, in + at, u0 + at,
                                                            l + at, a, b, dt, out + at)
                        : update_piece<Dyn, T, Avoid, false>(dyn, tab, state, begin, n, minus, plus, in + at, u0 + at,
                                                             l + at, a, b, dt, out + at);
        max_change = std::max(max_change, change);
      }
    }
  }
  return max_change;
}

}  // namespace hjspar::detail

// The sweep for a model, in float and double, for every scheme that carries interfaces and every
// avoid mode (what run in solver_impl.hpp calls).
#define HJSPAR_INSTANTIATE_PLANE_SWEEP_ONE(Model, T, Scheme, Avoid)                                         \
  template T hjspar::detail::high_order_plane_sweep<Model, T, hjspar::Scheme, hjspar::AvoidMode::Avoid>(    \
      const Model&, const hjspar::Grid&, const hjspar::detail::AxisTables<T>&,                             \
      const hjspar::detail::PlaneTables<T, Model::kStateDim>&, const T*, const T*, const T*, T, T, T, bool, T*);
#define HJSPAR_INSTANTIATE_PLANE_SWEEP_AVOID(Model, T, Scheme)            \
  HJSPAR_INSTANTIATE_PLANE_SWEEP_ONE(Model, T, Scheme, kMinWithL)        \
  HJSPAR_INSTANTIATE_PLANE_SWEEP_ONE(Model, T, Scheme, kMinHamiltonian)  \
  HJSPAR_INSTANTIATE_PLANE_SWEEP_ONE(Model, T, Scheme, kNone)
#define HJSPAR_INSTANTIATE_PLANE_SWEEP_SCHEMES(Model, T)        \
  HJSPAR_INSTANTIATE_PLANE_SWEEP_AVOID(Model, T, ENO2Scheme)   \
  HJSPAR_INSTANTIATE_PLANE_SWEEP_AVOID(Model, T, WENO3Scheme)  \
  HJSPAR_INSTANTIATE_PLANE_SWEEP_AVOID(Model, T, WENO5Scheme)
#define HJSPAR_INSTANTIATE_PLANE_SWEEP(Model)          \
  HJSPAR_INSTANTIATE_PLANE_SWEEP_SCHEMES(Model, float) \
  HJSPAR_INSTANTIATE_PLANE_SWEEP_SCHEMES(Model, double)
