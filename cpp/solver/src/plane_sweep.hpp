// The first-order sweep over whole planes of the two inner axes (issue 18), for models whose
// Hamiltonian and dissipation bound depend on the state only through those two axes (the
// kinematic car: (v, psi); the Dubins car: theta). Included by solver_impl.hpp only.
//
// The scheme is the general sweep's first-order upwinding, global Lax-Friedrichs and Runge-Kutta
// stage, node for node: D-_k = (v_i - v_{i-1}) / dx_k and D+_k = (v_{i+1} - v_i) / dx_k with the
// same ghost values (wrapped on periodic axes, linearly extrapolated otherwise), the rate
// H(x, (D- + D+) / 2) + sum_k alpha_k (D+ - D-) / 2 and out = a u0 + b (v + dt rate). What differs
// is only where the work is done:
// - one fused loop per plane: a node's neighbours are read straight from the value array (no
//   padded line copies, no derivative buffers); on the two inner axes the ghost values at a
//   line's or a plane's ends are selected per node, so the loop runs over the whole contiguous
//   plane (1116 nodes for the 31 x 36 (v, psi) plane) rather than over short padded lines;
// - alpha_k(x) with an unbounded costate (global Lax-Friedrichs) and the state tables are computed
//   once per solve for the plane's nodes (PlaneTables), since they repeat on every plane.
// Every node's value is a function of its neighbours alone, computed by the same code whichever
// thread runs it, so results stay bit-identical for any number of threads.
#pragma once

#include <algorithm>
#include <cstdint>
#include <type_traits>
#include <vector>

namespace hjspar::detail {

// Models declare kFirstStateAxis: H and max_abs_partials read the state only on axes >= it.
template <class Dyn, class = void>
struct FirstStateAxis {
  static constexpr int value = -1;  // undeclared: may read any axis
};
template <class Dyn>
struct FirstStateAxis<Dyn, std::void_t<decltype(Dyn::kFirstStateAxis)>> {
  static constexpr int value = Dyn::kFirstStateAxis;
};
// Whether the model's state dependence lies within the plane of the last two axes (and the
// grid has outer axes to sweep the planes along).
template <class Dyn>
constexpr bool kPlaneState =
    !kIsLineWise<Dyn> && Dyn::kStateDim >= 3 && FirstStateAxis<Dyn>::value >= Dyn::kStateDim - 2;

// State accessor for node j of a plane: table lookups on the two inner axes, fixed coordinates
// on the outer ones.
template <class T, int D>
struct PlaneNodeState {
  using value_type = T;
  const T* fixed_x;  // D - 2 entries (the plane's outer coordinates)
  const T* fixed_cos;
  const T* fixed_sin;
  const T* plane_x[2];  // axes D - 2 and D - 1 at each plane node
  const T* plane_cos[2];
  const T* plane_sin[2];
  int64_t j;
  T x(int i) const { return i >= D - 2 ? plane_x[i - (D - 2)][j] : fixed_x[i]; }
  T cos(int i) const { return i >= D - 2 ? plane_cos[i - (D - 2)][j] : fixed_cos[i]; }
  T sin(int i) const { return i >= D - 2 ? plane_sin[i - (D - 2)][j] : fixed_sin[i]; }
};

// What depends only on a node's position in the plane, once per solve: its state on the two
// inner axes, the plane edges it lies on (to select the ghost values there) and, for
// models with kPlaneState, the global Lax-Friedrichs coefficients alpha_k.
template <class T, int D>
struct PlaneTables {
  int64_t rows, cols, size, stride;  // axes D - 2 and D - 1; size = rows * cols; per-table stride
  std::vector<T> state;              // x, cos, sin of axis D - 2, then of axis D - 1 (6 tables)
  // Which plane edges the node lies on (kFirstRow | kLastRow | kFirstCol | kLastCol), in an
  // integer as wide as T, so that the sweep's selects vectorise alongside T.
  using Flags = std::conditional_t<sizeof(T) == 4, int32_t, int64_t>;
  static constexpr Flags kFirstRow = 1, kLastRow = 2, kFirstCol = 4, kLastCol = 8;
  std::vector<Flags> edges;
  std::vector<T> alpha;              // alpha_k at [k * stride + j]
  const T* x_of[2];
  const T* cos_of[2];
  const T* sin_of[2];

  template <class Dyn>
  PlaneTables(const Dyn& dyn, const Grid& g, const AxisTables<T>& tab)
      : rows(g.shape()[D - 2]), cols(g.shape()[D - 1]), size(rows * cols), stride(size + kLanes),
        state(6 * stride, T(0)), edges(stride, 0), alpha(D * stride, T(0)) {
    for (int a = 0; a < 2; ++a) {
      x_of[a] = state.data() + (3 * a) * stride;
      cos_of[a] = state.data() + (3 * a + 1) * stride;
      sin_of[a] = state.data() + (3 * a + 2) * stride;
    }
    for (int64_t r = 0; r < rows; ++r) {
      for (int64_t c = 0; c < cols; ++c) {
        const int64_t j = r * cols + c;
        const int64_t at[2] = {r, c};
        for (int a = 0; a < 2; ++a) {
          state[(3 * a) * stride + j] = tab.coord[D - 2 + a][at[a]];
          state[(3 * a + 1) * stride + j] = tab.cos[D - 2 + a][at[a]];
          state[(3 * a + 2) * stride + j] = tab.sin[D - 2 + a][at[a]];
        }
        edges[j] = (r == 0 ? kFirstRow : 0) | (r == rows - 1 ? kLastRow : 0) | (c == 0 ? kFirstCol : 0) |
                   (c == cols - 1 ? kLastCol : 0);
      }
    }
    if constexpr (kPlaneState<Dyn>) {
      // The outer coordinates are not read (kFirstStateAxis); those of node 0 stand in.
      T fixed_x[D], fixed_cos[D], fixed_sin[D];
      for (int k = 0; k < D; ++k) fixed_x[k] = tab.coord[k][0], fixed_cos[k] = tab.cos[k][0], fixed_sin[k] = tab.sin[k][0];
      for (int64_t j = 0; j < size; ++j)
        dyn.max_abs_partials(node(fixed_x, fixed_cos, fixed_sin, j), Unbounded<T, -1>{}, Unbounded<T, 1>{},
                             StridedWrite<T>{alpha.data(), stride, j});
    }
  }
  PlaneNodeState<T, D> node(const T* fx, const T* fc, const T* fs, int64_t j) const {
    return {fx, fc, fs, {x_of[0], x_of[1]}, {cos_of[0], cos_of[1]}, {sin_of[0], sin_of[1]}, j};
  }
  // alpha_k of the line at row r of a plane: alpha_row(k, r)[c] for c in [0, cols + kLanes).
  const T* alpha_row(int k, int64_t r) const { return alpha.data() + k * stride + r * cols; }
};

// Front and tail padding (in nodes) of the value buffers the plane sweep reads: a node's
// neighbour reads reach one line past the plane on each side, and selected-away lanes may read
// a line further (the wrapped neighbour on a periodic last axis).
inline int64_t plane_sweep_padding(const Grid& g) { return 2 * g.shape().back() + kLanes; }

// One stage at the nodes [begin, end) of one plane. Pointers are plane-aligned (p[j] is node j
// of the plane): in, u0, l, out; lo[k] and hi[k] give the neighbours along outer axis k (the
// neighbouring planes, or ghost planes at a non-periodic edge); row_ghost[j] the ghost neighbour
// along axis D - 2 of a node in the first row (below it) or the last row (above it), wrapped or
// extrapolated (a plane has at least two rows, so no node needs both); col_ghost[j] likewise
// along axis D - 1 for a line's first and last nodes (extrapolated; a periodic last axis reads
// the wrapped ones in place). Ghosts come from buffers rather than being extrapolated in the
// loop: GCC will not if-convert a floating-point operation it sinks into a branch
// (-ftrapping-math), and the loop would stay scalar. Few pointers: the loop is short of registers.
template <class Dyn, class T, AvoidMode Avoid, bool Final, bool PeriodicCols, int D>
T first_order_nodes(const Dyn& dyn, const PlaneTables<T, D>& tab, const PlaneNodeState<T, D>& plane_state,
                    int64_t begin, int64_t end, const T* const* lo, const T* const* hi, const T* row_ghost,
                    const T* col_ghost, const T* inv_dx_in, const T* __restrict in, const T* __restrict u0,
                    const T* __restrict l, T a, T b, T dt, T* __restrict out) {
  const T* lo_k[D - 2];
  const T* hi_k[D - 2];
  T inv_dx[D];
  for (int k = 0; k < D - 2; ++k) lo_k[k] = lo[k], hi_k[k] = hi[k];
  for (int k = 0; k < D; ++k) inv_dx[k] = inv_dx_in[k];
  const int64_t cols = tab.cols;
  using Tables = PlaneTables<T, D>;
  const typename Tables::Flags* __restrict edges = tab.edges.data();
  const T* alpha[D];
  for (int k = 0; k < D; ++k) alpha[k] = tab.alpha.data() + k * tab.stride;
  // ivdep rather than omp simd: under omp simd GCC keeps the per-node arrays (dm, dp, p) in
  // per-lane memory and leaves the loop scalar. The change is reduced in a loop of its own.
#pragma GCC ivdep
  for (int64_t j = begin; j < end; ++j) {
    const T v0 = in[j];
    T dm[D], dp[D];
    for (int k = 0; k < D - 2; ++k) {
      dm[k] = (v0 - lo_k[k][j]) * inv_dx[k];
      dp[k] = (hi_k[k][j] - v0) * inv_dx[k];
    }
    {  // axis D - 2: the plane's rows
      // Every candidate is loaded, then selected: no branch in the loop.
      const T below = in[j - cols], above = in[j + cols], ghost = row_ghost[j];
      const auto edge = edges[j];
      const T vl = (edge & Tables::kFirstRow) ? ghost : below;
      const T vh = (edge & Tables::kLastRow) ? ghost : above;
      dm[D - 2] = (v0 - vl) * inv_dx[D - 2];
      dp[D - 2] = (vh - v0) * inv_dx[D - 2];
    }
    {  // axis D - 1: along each line
      const T left = in[j - 1], right = in[j + 1];
      const T ghost_left = PeriodicCols ? in[j + cols - 1] : col_ghost[j];
      const T ghost_right = PeriodicCols ? in[j - cols + 1] : col_ghost[j];
      const auto edge = edges[j];
      const T vl = (edge & Tables::kFirstCol) ? ghost_left : left;
      const T vh = (edge & Tables::kLastCol) ? ghost_right : right;
      dm[D - 1] = (v0 - vl) * inv_dx[D - 1];
      dp[D - 1] = (vh - v0) * inv_dx[D - 1];
    }
    // H at the mean costate plus the dissipation sum_k alpha_k (D+ - D-) / 2.
    T p[D];
    for (int k = 0; k < D; ++k) p[k] = T(0.5) * (dm[k] + dp[k]);
    PlaneNodeState<T, D> x = plane_state;
    x.j = j;
    T rate = dyn.hamiltonian(x, p);
    for (int k = 0; k < D; ++k) rate += alpha[k][j] * (T(0.5) * (dp[k] - dm[k]));
    if constexpr (Avoid == AvoidMode::kMinHamiltonian) rate = std::min(rate, T(0));
    T v = a * u0[j] + b * (v0 + dt * rate);
    if constexpr (Final && Avoid == AvoidMode::kMinWithL) {
      const T obstacle = l[j];
      v = v < obstacle ? v : obstacle;
    }
    out[j] = v;
  }
  T change = 0;
  if constexpr (Final) {
#pragma omp simd reduction(max : change)
    for (int64_t j = begin; j < end; ++j) change = std::max(change, std::abs(out[j] - u0[j]));
  }
  return change;
}

// Plane pieces of at most this many nodes (a multiple of kLanes) are the unit of work, so that
// large planes (the Dubins car's 101 x 101) still share out over threads.
constexpr int64_t kPlanePiece = 4096;

// One Runge-Kutta stage by planes (the contract of sweep in solver_impl.hpp). The ghost planes
// at a non-periodic outer edge and the ghost rows of every plane are filled for the piece at hand.
template <class Dyn, class T, AvoidMode Avoid>
T first_order_plane_sweep(const Dyn& dyn, const Grid& g, const AxisTables<T>& axes,
                          const PlaneTables<T, Dyn::kStateDim>& tab, const T* in, const T* u0, const T* l, T a, T b,
                          T dt, bool final_stage, T* out) {
  constexpr int D = Dyn::kStateDim;
  constexpr int O = D - 2;  // outer axes
  const int64_t size = tab.size, rows = tab.rows, cols = tab.cols;
  const int64_t planes = g.size() / size;
  const int64_t pieces = (size + kPlanePiece - 1) / kPlanePiece;
  const int64_t piece = padded_length((size + pieces - 1) / pieces);
  const int64_t items = planes * pieces;
  const bool periodic_rows = g.periodic()[D - 2], periodic_cols = g.periodic()[D - 1];
  T inv_dx[D];
  for (int k = 0; k < D; ++k) inv_dx[k] = T(1.0 / g.spacing()[k]);
  // Planes carry nothing from one to the next, so small chunks cost nothing and even out the
  // threads' shares at the end of a sweep (4 chunks per thread left one thread up to 1/8 idle).
  const int64_t per_chunk = chunk_lines(items, 32);
  const int64_t chunks = (items + per_chunk - 1) / per_chunk;
  T max_change = 0;

#pragma omp parallel reduction(max : max_change)
  {
    // Ghost planes (below and above along each outer axis), then the ghosts of axes D - 2 and D - 1.
    std::vector<T> ghosts((2 * O + 2) * size);
    T* row_ghost = ghosts.data() + 2 * O * size;
    T* col_ghost = row_ghost + size;
#pragma omp for schedule(dynamic, 1)
    for (int64_t chunk = 0; chunk < chunks; ++chunk) {
      const int64_t last_item = std::min(items, (chunk + 1) * per_chunk);
      for (int64_t item = chunk * per_chunk; item < last_item; ++item) {
        const int64_t plane = item / pieces;
        const int64_t begin = (item % pieces) * piece, end = std::min(size, begin + piece);
        const int64_t offset = plane * size;
        const T* here = in + offset;
        T fixed_x[D], fixed_cos[D], fixed_sin[D];
        const T* lo[D];
        const T* hi[D];
        int64_t rest = plane;
        for (int k = O - 1; k >= 0; --k) {
          const int64_t n = g.shape()[k], i = rest % n, stride = g.strides()[k];
          rest /= n;
          fixed_x[k] = axes.coord[k][i], fixed_cos[k] = axes.cos[k][i], fixed_sin[k] = axes.sin[k][i];
          if (i > 0) {
            lo[k] = here - stride;
          } else if (g.periodic()[k]) {
            lo[k] = here + (n - 1) * stride;
          } else {
            T* ghost = ghosts.data() + (2 * k) * size;
            for (int64_t j = begin; j < end; ++j) ghost[j] = extrapolate(here[j], here[j + stride], 1);
            lo[k] = ghost;
          }
          if (i < n - 1) {
            hi[k] = here + stride;
          } else if (g.periodic()[k]) {
            hi[k] = here - (n - 1) * stride;
          } else {
            T* ghost = ghosts.data() + (2 * k + 1) * size;
            for (int64_t j = begin; j < end; ++j) ghost[j] = extrapolate(here[j], here[j - stride], 1);
            hi[k] = ghost;
          }
        }
        // The neighbours of the first row below it and of the last row above it.
        for (int64_t j = begin; j < std::min(end, cols); ++j)
          row_ghost[j] = periodic_rows ? here[j + (rows - 1) * cols] : extrapolate(here[j], here[j + cols], 1);
        for (int64_t j = std::max(begin, size - cols); j < end; ++j)
          row_ghost[j] = periodic_rows ? here[j - (rows - 1) * cols] : extrapolate(here[j], here[j - cols], 1);
        if (!periodic_cols) {  // the neighbours of each line's first node before it and of its last after it
          for (int64_t j = (begin + cols - 1) / cols * cols; j < end; j += cols)
            col_ghost[j] = extrapolate(here[j], here[j + 1], 1);
          for (int64_t j = (begin + cols) / cols * cols - 1; j < end; j += cols)
            col_ghost[j] = extrapolate(here[j], here[j - 1], 1);
        }
        const PlaneNodeState<T, D> state = tab.node(fixed_x, fixed_cos, fixed_sin, 0);
        auto run = [&](auto final_tag, auto periodic_tag) {
          return first_order_nodes<Dyn, T, Avoid, decltype(final_tag)::value, decltype(periodic_tag)::value>(
              dyn, tab, state, begin, end, lo, hi, row_ghost, col_ghost, inv_dx, here, u0 + offset, l + offset, a, b, dt,
              out + offset);
        };
        using Yes = std::true_type;
        using No = std::false_type;
        const T change = final_stage ? (periodic_cols ? run(Yes{}, Yes{}) : run(Yes{}, No{}))
                                     : (periodic_cols ? run(No{}, Yes{}) : run(No{}, No{}));
        max_change = std::max(max_change, change);
      }
    }
  }
  return max_change;
}

}  // namespace hjspar::detail
