// The templated level-set sweep behind hjspar::solve. Included by one solver_<model>.cpp per
// dynamics model, which instantiates it; nothing else includes it.
//
// Layout of the work: the grid is a set of lines along its last (contiguous) axis. Each thread
// takes whole lines; for a line it gathers the stencil of neighbouring lines along every axis
// (wrapping periodic axes, linearly extrapolating the others into ghost lines), computes the
// one-sided derivatives for all nodes of the line, then the Lax-Friedrichs Hamiltonian and the
// Runge-Kutta stage update, all in loops over contiguous memory the compiler can vectorise.
// Every node's update is independent of the thread that computes it and the only reduction is
// a max, so results are bit-identical for any number of threads.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <type_traits>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "hjspar/control_affine.hpp"
#include "hjspar/solver.hpp"
#include "hjspar/time_integration.hpp"

namespace hjspar::detail {

// Models evaluated a whole line at a time (hjspar/control_affine.hpp) rather than node by node.
template <class Dyn, class = void>
struct IsLineWise : std::false_type {};
template <class Dyn>
struct IsLineWise<Dyn, std::enable_if_t<Dyn::kLineWise>> : std::true_type {};
template <class Dyn>
constexpr bool kIsLineWise = IsLineWise<Dyn>::value;

// Line loops run over the line length rounded up to a whole number of SIMD lanes, so no node
// falls into a scalar remainder loop (lines are short: 36 nodes for a heading axis). The extra
// lanes compute garbage from the buffers' tail padding and are never written back.
constexpr int64_t kLanes = 8;
inline int64_t padded_length(int64_t n) { return (n + kLanes - 1) / kLanes * kLanes; }
static_assert(kLanes <= kSamplePadding, "sampled models must pad their samples for the line loops");

// Lines per chunk of a sweep. A thread walks a chunk's lines in order, so the interfaces it
// shares with the next line along an outer axis are computed once; only a chunk's first lines
// along each axis compute them twice. A few chunks per thread (per_thread), dealt out
// dynamically, keep a thread descheduled on a shared machine from stalling the rest.
inline int64_t chunk_lines(int64_t lines, int64_t per_thread = 4) {
#ifdef _OPENMP
  const int64_t threads = omp_get_max_threads();
#else
  const int64_t threads = 1;
#endif
  const int64_t chunks = threads > 1 ? per_thread * threads : 1;
  return std::max<int64_t>(1, (lines + chunks - 1) / chunks);
}

// Per-axis coordinate tables (and their cosine and sine) in the solver's precision.
template <class T>
struct AxisTables {
  std::vector<std::vector<T>> coord, cos, sin;
  explicit AxisTables(const Grid& g) : coord(g.ndim()), cos(g.ndim()), sin(g.ndim()) {
    for (int k = 0; k < g.ndim(); ++k) {
      const int64_t n = k == g.ndim() - 1 ? padded_length(g.shape()[k]) : g.shape()[k];
      for (int64_t i = 0; i < n; ++i) {
        const double x = g.coordinate(k, std::min(i, g.shape()[k] - 1));
        coord[k].push_back(T(x));
        cos[k].push_back(T(std::cos(x)));
        sin[k].push_back(T(std::sin(x)));
      }
    }
  }
};

// State accessor for node c of the current line: fixed coordinates for the outer axes,
// table lookups along the last one.
template <class T, int D>
struct LineNodeState {
  using value_type = T;
  const T* fixed_x;  // D - 1 entries
  const T* fixed_cos;
  const T* fixed_sin;
  const T* last_x;
  const T* last_cos;
  const T* last_sin;
  int64_t c;
  T x(int i) const { return i == D - 1 ? last_x[c] : fixed_x[i]; }
  T cos(int i) const { return i == D - 1 ? last_cos[c] : fixed_cos[i]; }
  T sin(int i) const { return i == D - 1 ? last_sin[c] : fixed_sin[i]; }
};

// What one line needs from the outer loop: its offset, outer indices and state tables.
template <class T, int D>
struct LineContext {
  int64_t offset;
  int64_t idx[D];
  T fixed_x[D], fixed_cos[D], fixed_sin[D];
  const T* last_x;
  const T* last_cos;
  const T* last_sin;
  LineNodeState<T, D> node(int64_t c) const {
    return {fixed_x, fixed_cos, fixed_sin, last_x, last_cos, last_sin, c};
  }
};

template <class T, int D>
inline void make_line(const Grid& g, const AxisTables<T>& tab, int64_t line, LineContext<T, D>& ctx) {
  const int64_t n_last = g.shape()[D - 1];
  ctx.offset = line * n_last;
  int64_t rest = line;
  for (int k = D - 2; k >= 0; --k) {
    const int64_t n = g.shape()[k];
    ctx.idx[k] = rest % n;
    rest /= n;
    ctx.fixed_x[k] = tab.coord[k][ctx.idx[k]];
    ctx.fixed_cos[k] = tab.cos[k][ctx.idx[k]];
    ctx.fixed_sin[k] = tab.sin[k][ctx.idx[k]];
  }
  ctx.last_x = tab.coord[D - 1].data();
  ctx.last_cos = tab.cos[D - 1].data();
  ctx.last_sin = tab.sin[D - 1].data();
}

// The line after ctx's (line + 1), without make_line's divisions.
template <class T, int D>
inline void next_line(const Grid& g, const AxisTables<T>& tab, LineContext<T, D>& ctx) {
  ctx.offset += g.shape()[D - 1];
  for (int k = D - 2; k >= 0; --k) {
    const bool wraps = ++ctx.idx[k] == g.shape()[k];
    if (wraps) ctx.idx[k] = 0;
    ctx.fixed_x[k] = tab.coord[k][ctx.idx[k]];
    ctx.fixed_cos[k] = tab.cos[k][ctx.idx[k]];
    ctx.fixed_sin[k] = tab.sin[k][ctx.idx[k]];
    if (!wraps) break;
  }
}

// Views of the line scratch for node c: component k of a per-axis array lives at base[k n + c].
template <class T>
struct StridedWrite {
  T* base;
  int64_t n, c;
  T& operator[](int k) const { return base[k * n + c]; }
};
// The Lax-Friedrichs costate (D- + D+) / 2 from the one-sided derivatives.
template <class T>
struct MeanCostate {
  const T* minus;
  const T* plus;
  int64_t n, c;
  T operator[](int k) const { return T(0.5) * (minus[k * n + c] + plus[k * n + c]); }
};
// The local costate box [min(D-, D+), max(D-, D+)]: its lower (Sign -1) or upper corner.
template <class T, int Sign>
struct LocalBound {
  const T* minus;
  const T* plus;
  int64_t n, c;
  T operator[](int k) const {
    const T dm = minus[k * n + c], dp = plus[k * n + c];
    return Sign < 0 ? std::min(dm, dp) : std::max(dm, dp);
  }
};
template <class T, int Sign>
struct Unbounded {
  T operator[](int) const { return T(Sign) * std::numeric_limits<T>::infinity(); }
};

// Ghost value m nodes beyond an edge whose last two values are `edge` and `inner`.
template <class T>
inline T extrapolate(T edge, T inner, int m) {
  return edge + T(m) * (edge - inner);
}

}  // namespace hjspar::detail

#include "plane_sweep.hpp"

namespace hjspar::detail {

// Largest sum_i alpha_i(x) / dx_i over the grid: the CFL bound 1 / dt_max.
template <class Dyn, class T, int D>
double max_cfl_rate(const Dyn& dyn, const Grid& g, const AxisTables<T>& tab) {
  const int64_t n_last = g.shape()[D - 1];
  const int64_t lines = g.size() / n_last;
  T inv_dx[D];
  for (int k = 0; k < D; ++k) inv_dx[k] = T(1.0 / g.spacing()[k]);
  double rate = 0.0;
  if constexpr (kIsLineWise<Dyn>) {  // its bound does not depend on the costate: take zero
    const int64_t n_pad = padded_length(n_last), stride = n_pad + kLanes;
#pragma omp parallel reduction(max : rate)
    {
      std::vector<T> zero(D * stride, T(0)), alpha(D * stride), ham(n_pad), tmp(n_pad);
#pragma omp for schedule(static)
      for (int64_t line = 0; line < lines; ++line) {
        dyn.line_terms(line * n_last, n_pad, zero.data(), zero.data(), stride, ham.data(), alpha.data(), tmp.data());
        for (int64_t c = 0; c < n_last; ++c) {
          double s = 0;
          for (int k = 0; k < D; ++k) s += double(alpha[k * stride + c] * inv_dx[k]);
          rate = std::max(rate, s);
        }
      }
    }
  } else {
#pragma omp parallel for schedule(static) reduction(max : rate)
    for (int64_t line = 0; line < lines; ++line) {
      LineContext<T, D> ctx;
      make_line<T, D>(g, tab, line, ctx);
      for (int64_t c = 0; c < n_last; ++c) {
        T alpha[D];
        dyn.max_abs_partials(ctx.node(c), Unbounded<T, -1>{}, Unbounded<T, 1>{}, alpha);
        double s = 0;
        for (int k = 0; k < D; ++k) s += double(alpha[k] * inv_dx[k]);
        rate = std::max(rate, s);
      }
    }
  }
  return rate;
}

// Per-thread scratch for one line. Per-axis arrays hold axis k at [k * stride, k * stride + n_pad)
// with stride = n_pad + kLanes; the gaps (and kLanes slots before axis 0) take the last axis's
// interface loop, which writes past both ends of its block.
template <class T, int D, int W>
struct LineScratch {
  int64_t stride;
  std::vector<T> padded;           // the line with W ghost nodes on each side (and tail padding)
  std::vector<T> ghosts;           // ghost lines for a non-periodic outer axis, by stencil slot
  std::vector<T> minus_storage;    // D- per axis (see above)
  std::vector<T> plus_storage;     // D+ per axis
  std::vector<T> alpha;            // dissipation coefficients per axis
  std::vector<T> result;           // the stage's new values for the line
  std::vector<T> hamiltonian;      // line-wise models: H at each node of the line
  std::vector<T> model_scratch;    // line-wise models: their own scratch
  // carry[k]: for each of the last lines_along[k] lines (a ring indexed by line % lines_along[k]),
  // D- along outer axis k at the next node along k, from the interface the two lines share.
  std::vector<std::vector<T>> carry;
  // n: the padded line length; lines_along[k]: lines between neighbours along outer axis k;
  // carries: whether the scheme carries interfaces (else the carry rings stay empty).
  LineScratch(int64_t n, const int64_t* lines_along, bool carries)
      : stride(n + kLanes), padded(n + kLanes + 2 * W, T(0)), ghosts((2 * W + 1) * n),
        minus_storage(kLanes + D * stride), plus_storage(kLanes + D * stride), alpha(D * stride), result(n),
        hamiltonian(n), model_scratch(n),
        carry(D > 1 ? D - 1 : 0) {
    for (int k = 0; k + 1 < D && carries; ++k) carry[k].assign(lines_along[k] * n, T(0));
  }
  T* d_minus() { return minus_storage.data() + kLanes; }
  T* d_plus() { return plus_storage.data() + kLanes; }
};

// The stage update of one line from its one-sided derivatives: out = a u0 + b (in + dt rate).
// Returns max |out - u0| on the final stage (where the avoid term is applied), else 0.
// Tabulated: alpha comes from the plane tables (global Lax-Friedrichs for a model with
// kPlaneState), alpha_rows[k][c] at node c, rather than from the model at every node.
template <class Dyn, class T, Dissipation Diss, AvoidMode Avoid, bool Final, bool Tabulated, int W, int D>
T update_line(const Dyn& dyn, const LineContext<T, D>& ctx, LineScratch<T, D, W>& s, int64_t n, int64_t n_pad,
              const T* const* alpha_rows, const T* __restrict in, const T* __restrict u0, const T* __restrict l, T a,
              T b, T dt, T* __restrict out) {
  const int64_t m = s.stride;
  const T* table[D];
  for (int k = 0; k < D; ++k) table[k] = Tabulated ? alpha_rows[k] : nullptr;
  const T* __restrict minus = s.d_minus();
  const T* __restrict plus = s.d_plus();
  T* __restrict alpha = s.alpha.data();
  T* __restrict result = s.result.data();
  const T* __restrict line_ham = s.hamiltonian.data();
  if constexpr (kIsLineWise<Dyn>)
    dyn.line_terms(ctx.offset, n_pad, minus, plus, m, s.hamiltonian.data(), alpha, s.model_scratch.data());
  T change = 0;
#pragma omp simd
  for (int64_t c = 0; c < n_pad; ++c) {
    const auto x = ctx.node(c);
    if constexpr (kIsLineWise<Dyn> || Tabulated) {
      (void)x;  // line_terms above wrote alpha and the Hamiltonian, or the tables hold alpha
    } else if constexpr (Diss == Dissipation::kLocal) {
      dyn.max_abs_partials(x, LocalBound<T, -1>{minus, plus, m, c}, LocalBound<T, 1>{minus, plus, m, c},
                           StridedWrite<T>{alpha, m, c});
    } else {
      dyn.max_abs_partials(x, Unbounded<T, -1>{}, Unbounded<T, 1>{}, StridedWrite<T>{alpha, m, c});
    }
    // H at the mean costate plus the dissipation sum_k alpha_k (D+ - D-) / 2.
    T rate;
    if constexpr (kIsLineWise<Dyn>)
      rate = line_ham[c];
    else
      rate = dyn.hamiltonian(x, MeanCostate<T>{minus, plus, m, c});
    for (int k = 0; k < D; ++k) {
      const T alpha_k = Tabulated ? table[k][c] : alpha[k * m + c];
      rate += alpha_k * (T(0.5) * (plus[k * m + c] - minus[k * m + c]));
    }
    if constexpr (Avoid == AvoidMode::kMinHamiltonian) rate = std::min(rate, T(0));
    T v = a * u0[c] + b * (in[c] + dt * rate);
    if constexpr (Final && Avoid == AvoidMode::kMinWithL) {
      const T obstacle = l[c];
      v = v < obstacle ? v : obstacle;
    }
    result[c] = v;
  }
  // Not fused into the loop above: GCC then vectorises that loop differently and its values
  // change in the last bit (tests/test_solver_disturbance.py keeps them bit for bit).
  if constexpr (Final) {
#pragma omp simd reduction(max : change)
    for (int64_t c = 0; c < n; ++c) change = std::max(change, std::abs(result[c] - u0[c]));
  }
  std::copy(result, result + n, out);
  return change;
}

// GCC's first scheduling pass (off by default on x86) with register-pressure awareness, for the
// interface kernels: a WENO5 interface is a chain of about 65 cycles of latency over some 90
// vector operations, more than the out-of-order window holds for two interfaces at once, so
// the order the instructions come in matters. Scheduling changes no result.
#if defined(__GNUC__) && !defined(__clang__)
#define HJSPAR_SCHEDULE_INSNS gnu::optimize("schedule-insns", "sched-pressure")
#else
#define HJSPAR_SCHEDULE_INSNS
#endif

// The interfaces of a stencil given by lines, node by node: lines[j + W - 1][c] is v[i + j] for
// j in [1 - W, W], the interface i + 1/2's stencil at node c (the lines along an outer axis, or
// shifted views of one padded line). Not inlined, so that an interface's derivatives come from
// the same machine code whether it is carried or computed again (inlined copies may fuse
// multiply-adds differently, and 1 and 2 threads must agree bit for bit).
template <class Scheme, class T>
[[gnu::noinline, HJSPAR_SCHEDULE_INSNS]] void interfaces_between_lines(const T* const* lines, int64_t n_pad, T inv_dx,
                                                                      T* __restrict plus_left,
                                                                      T* __restrict minus_right) {
  constexpr int W = Scheme::kWidth;
  // ivdep rather than omp simd in the interface loops: under omp simd GCC keeps the stencil
  // accessor in per-lane memory and leaves the loop scalar.
#pragma GCC ivdep
  for (int64_t c = 0; c < n_pad; ++c) {
    auto at = [=](int j) { return lines[j + W - 1][c]; };
    const auto d = Scheme::template interface<T>(at, inv_dx);
    plus_left[c] = d.plus_left;
    minus_right[c] = d.minus_right;
  }
}

// The last axis of one line: pads it with W ghost nodes on each side, then evaluates every
// interface c - 1/2 for c in [0, n_last], giving D+ at node c - 1 and D- at node c (rounded up
// to whole SIMD lanes, so no interface falls into a scalar remainder loop).
template <class Scheme, class T, int D, int W>
void differentiate_along_line(const Grid& g, const T* row, int64_t n_last, T inv_dx, LineScratch<T, D, W>& s) {
  T* pad = s.padded.data();
  std::copy(row, row + n_last, pad + W);
  for (int m = 1; m <= W; ++m) {
    if (g.periodic()[D - 1]) {  // a periodic axis has at least 3 >= W nodes: no wrap-around twice
      pad[W - m] = row[n_last - m];
      pad[W + n_last - 1 + m] = row[m - 1];
    } else {
      pad[W - m] = extrapolate(row[0], row[1], m);
      pad[W + n_last - 1 + m] = extrapolate(row[n_last - 1], row[n_last - 2], m);
    }
  }
  T* dm = s.d_minus() + (D - 1) * s.stride;
  T* dp = s.d_plus() + (D - 1) * s.stride;
  const T* left = pad + W - 1;  // left[c] is node c - 1, the interface's left node
  const T* shifted[2 * W];       // shifted[j + W - 1][c] = left[c + j]
  for (int j = 1 - W; j <= W; ++j) shifted[j + W - 1] = left + j;
  interfaces_between_lines<Scheme>(shifted, padded_length(n_last + 1), inv_dx, dp - 1, dm);
}

// Outer axis k of one line at index i along k: D+ from the interface i + 1/2, D- from i - 1/2.
// The interface i + 1/2 also gives D- of the line one step further along k, which is kept in
// the carry ring until that line comes; `carried` says whether this line's D- is waiting there
// (the line before it along k was done by this thread in this chunk), else it is computed.
template <class Scheme, class T, int D, int W>
void differentiate_across_lines(const Grid& g, const T* row, const LineContext<T, D>& ctx, int k, int64_t n_pad,
                                T inv_dx, bool carried, T* carry, LineScratch<T, D, W>& s) {
  const int64_t n = g.shape()[k];
  const int64_t stride = g.strides()[k];
  const int64_t i = ctx.idx[k];
  const T* lines_at[2 * W + 1];  // lines_at[j + W]: the line j steps along axis k, j in [-W, W]
  for (int j = -W; j <= W; ++j) {
    const int64_t ij = i + j;
    if (ij >= 0 && ij < n) {
      lines_at[j + W] = row + j * stride;
    } else if (g.periodic()[k]) {
      const int64_t wrapped = ((ij % n) + n) % n;
      lines_at[j + W] = row + (wrapped - i) * stride;
    } else {
      const bool below = ij < 0;
      const T* edge = row + ((below ? 0 : n - 1) - i) * stride;
      const T* inner = edge + (below ? stride : -stride);
      const int m = static_cast<int>(below ? -ij : ij - (n - 1));
      T* ghost = s.ghosts.data() + (j + W) * n_pad;
      for (int64_t c = 0; c < n_pad; ++c) ghost[c] = extrapolate(edge[c], inner[c], m);
      lines_at[j + W] = ghost;
    }
  }
  T* dm = s.d_minus() + k * s.stride;
  T* dp = s.d_plus() + k * s.stride;
  if constexpr (!Scheme::kCarryInterfaces) {  // cheaper to compute both interfaces than to carry one
#pragma GCC ivdep
    for (int64_t c = 0; c < n_pad; ++c) {
      dm[c] = Scheme::template interface<T>([=](int j) { return lines_at[j - 1 + W][c]; }, inv_dx).minus_right;
      dp[c] = Scheme::template interface<T>([=](int j) { return lines_at[j + W][c]; }, inv_dx).plus_left;
    }
    return;
  }
  if (carried) {
    std::copy(carry, carry + n_pad, dm);
  } else {  // the interface i - 1/2; its D+ (of the line before) is not needed
    interfaces_between_lines<Scheme>(lines_at, n_pad, inv_dx, s.result.data(), dm);
  }
  interfaces_between_lines<Scheme>(lines_at + 1, n_pad, inv_dx, dp, carry);
}

// One Runge-Kutta stage: out = a * u0 + b * (in + dt * rate(in)) at every node, where rate is
// the Lax-Friedrichs numerical Hamiltonian. On the final stage applies the avoid term and
// returns max |out - u0|; otherwise returns 0. Every interface's derivatives are a function of
// the values around it alone, whether carried or computed again, so the result does not depend
// on the number of threads or the chunks.
// Global Lax-Friedrichs with a model whose alpha depends only on the plane's state: alpha from the
// plane tables.
template <class Dyn, Dissipation Diss>
constexpr bool kTabulatedAlpha = Diss == Dissipation::kGlobal && kPlaneState<Dyn>;

template <class Dyn, class T, class Scheme, Dissipation Diss, AvoidMode Avoid>
T sweep(const Dyn& dyn, const Grid& g, const AxisTables<T>& tab, const PlaneTables<T, Dyn::kStateDim>* planes,
        const T* in, const T* u0, const T* l, T a, T b, T dt, bool final_stage, T* out) {
  constexpr int D = Dyn::kStateDim;
  constexpr bool kTab = kTabulatedAlpha<Dyn, Diss>;
  constexpr int W = Scheme::kWidth;
  const int64_t n_last = g.shape()[D - 1];
  const int64_t n_pad = padded_length(n_last);
  const int64_t lines = g.size() / n_last;
  int64_t lines_along[D];  // lines between neighbours along each outer axis
  T inv_dx[D];
  for (int k = 0; k < D; ++k) {
    lines_along[k] = g.strides()[k] / n_last;
    inv_dx[k] = T(1.0 / g.spacing()[k]);
  }
  const int64_t per_chunk = chunk_lines(lines);
  const int64_t chunks = (lines + per_chunk - 1) / per_chunk;
  T max_change = 0;

#pragma omp parallel reduction(max : max_change)
  {
    LineScratch<T, D, W> s(n_pad, lines_along, Scheme::kCarryInterfaces);
    LineContext<T, D> ctx;
#pragma omp for schedule(dynamic, 1)
    for (int64_t chunk = 0; chunk < chunks; ++chunk) {
      const int64_t first = chunk * per_chunk;
      const int64_t end = std::min(lines, first + per_chunk);
      for (int64_t line = first; line < end; ++line) {
        if (line == first)
          make_line<T, D>(g, tab, line, ctx);
        else
          next_line<T, D>(g, tab, ctx);
        const T* row = in + ctx.offset;
        differentiate_along_line<Scheme>(g, row, n_last, inv_dx[D - 1], s);
        for (int k = 0; k < D - 1; ++k) {
          const bool carried = ctx.idx[k] > 0 && line - lines_along[k] >= first;
          T* carry = Scheme::kCarryInterfaces ? s.carry[k].data() + (line % lines_along[k]) * n_pad : nullptr;
          differentiate_across_lines<Scheme>(g, row, ctx, k, n_pad, inv_dx[k], carried, carry, s);
        }
        // Lax-Friedrichs Hamiltonian and the stage update.
        const T* alpha_rows[D] = {};
        if constexpr (kTab)
          for (int k = 0; k < D; ++k) alpha_rows[k] = planes->alpha_row(k, ctx.idx[D - 2]);
        const T line_change =
            final_stage
                ? update_line<Dyn, T, Diss, Avoid, true, kTab>(dyn, ctx, s, n_last, n_pad, alpha_rows, row,
                                                               u0 + ctx.offset, l + ctx.offset, a, b, dt,
                                                               out + ctx.offset)
                : update_line<Dyn, T, Diss, Avoid, false, kTab>(dyn, ctx, s, n_last, n_pad, alpha_rows, row,
                                                                u0 + ctx.offset, l + ctx.offset, a, b, dt,
                                                                out + ctx.offset);
        max_change = std::max(max_change, line_change);
      }
    }
  }
  return max_change;
}

// Models sweep the higher-order schemes by planes unless they declare kHighOrderByPlanes false.
template <class Dyn, class = void>
struct HighOrderByPlanes : std::true_type {};
template <class Dyn>
struct HighOrderByPlanes<Dyn, std::void_t<decltype(Dyn::kHighOrderByPlanes)>>
    : std::bool_constant<Dyn::kHighOrderByPlanes> {};

// The high-order sweep by plane pieces (high_order_plane_sweep.hpp), defined and instantiated in
// a file of its own per model (solver_<model>_planes.cpp): compiled in the model's file, its code
// changed how GCC inlined, and so rounded, the line sweeps there (float64 values moved in their
// last bits), and those must stay the ones they were.
template <class Dyn, class T, class Scheme, AvoidMode Avoid>
T high_order_plane_sweep(const Dyn& dyn, const Grid& g, const AxisTables<T>& axes,
                         const PlaneTables<T, Dyn::kStateDim>& tab, const T* in, const T* u0, const T* l, T a, T b,
                         T dt, bool final_stage, T* out);

// A value buffer of `size` nodes with zeroed padding before and after them.
template <class T>
struct PaddedValues {
  std::vector<T> storage;
  int64_t front;
  PaddedValues(int64_t size, int64_t front_, int64_t back) : storage(front_ + size + back, T(0)), front(front_) {}
  T* data() { return storage.data() + front; }
};

// max |a - b| over the nodes where a or b is above the floor.
template <class T>
T max_abs_difference(const T* a, const T* b, int64_t n, T floor) {
  T m = 0;
#pragma omp parallel for simd schedule(static) reduction(max : m)
  for (int64_t i = 0; i < n; ++i) {
    const T d = (a[i] > floor || b[i] > floor) ? std::abs(a[i] - b[i]) : T(0);
    m = m > d ? m : d;
  }
  return m;
}

template <class Dyn, class T, class Scheme, Dissipation Diss, AvoidMode Avoid>
SolveReport run(const Dyn& dyn, const Grid& g, const T* l, const std::vector<double>& horizons,
                const SolverConfig& cfg, T* out, const ProgressCallback& progress) {
  constexpr int D = Dyn::kStateDim;
  const int64_t size = g.size();
  const AxisTables<T> tab(g);
  const RungeKuttaScheme rk = tvd_runge_kutta(cfg.rk_order);
  const double rate_bound = max_cfl_rate<Dyn, T, D>(dyn, g, tab);
  const double dt_max = rate_bound > 0 ? cfg.cfl / rate_bound : std::numeric_limits<double>::infinity();

  // The first-order scheme with global Lax-Friedrichs, for models with kPlaneState: by planes.
  constexpr bool kByPlanes = std::is_same_v<Scheme, FirstOrderScheme> && kTabulatedAlpha<Dyn, Diss>;
  // The schemes that carry interfaces (ENO2, WENO3, WENO5) likewise, by pieces of planes.
  constexpr bool kHighOrderByPlanes =
      Scheme::kCarryInterfaces && kTabulatedAlpha<Dyn, Diss> && HighOrderByPlanes<Dyn>::value;
  std::optional<PlaneTables<T, D>> planes;
  if constexpr (kTabulatedAlpha<Dyn, Diss>) planes.emplace(dyn, g, tab);
  // Every array a sweep reads carries kLanes nodes of tail padding (see kLanes); the plane sweep
  // reads a little beyond each end (plane_sweep_padding).
  const int64_t pad = kByPlanes ? plane_sweep_padding(g) : kLanes;
  PaddedValues<T> u(size, kByPlanes ? pad : 0, pad), stage_a(u), stage_b(u);
  // l is read beyond its end only by the line sweep's obstacle term (min_with_l).
  std::vector<T> l_padded;
  if (!kByPlanes && !kHighOrderByPlanes && Avoid == AvoidMode::kMinWithL) {
    l_padded.assign(size + kLanes, T(0));
    std::copy(l, l + size, l_padded.begin());
    l = l_padded.data();
  }
  std::copy(l, l + size, u.data());
  SolveReport report;
  report.time_step = dt_max;
  double tau = 0.0;
  std::vector<T> snapshot;  // V one convergence window ago
  double snapshot_time = 0.0;
  for (size_t h = 0; h < horizons.size(); ++h) {
    const double target = horizons[h];
    const bool converge = std::isinf(target);
    if (converge) {
      snapshot.assign(u.data(), u.data() + size);
      snapshot_time = tau;
    }
    while (converge || tau < target) {
      double dt = converge ? std::min(dt_max, cfg.max_horizon - tau) : std::min(dt_max, target - tau);
      if (!std::isfinite(dt)) dt = converge ? cfg.convergence_window : target - tau;  // H == 0: exact
      // Stages ping-pong between two buffers; the last writes into stage_a, then swaps with u.
      const T* stage_in = u.data();
      T change = 0;
      for (int st = 0; st < rk.num_stages; ++st) {
        const bool last = st == rk.num_stages - 1;
        T* stage_out = ((rk.num_stages - 1 - st) % 2 == 0) ? stage_a.data() : stage_b.data();
        const T a = T(rk.stages[st].a), b = T(rk.stages[st].b);
        if constexpr (kByPlanes)
          change = first_order_plane_sweep<Dyn, T, Avoid>(dyn, g, tab, *planes, stage_in, u.data(), l, a, b, T(dt),
                                                          last, stage_out);
        else if constexpr (kHighOrderByPlanes)
          change = high_order_plane_sweep<Dyn, T, Scheme, Avoid>(dyn, g, tab, *planes, stage_in, u.data(), l, a, b,
                                                                 T(dt), last, stage_out);
        else
          change = sweep<Dyn, T, Scheme, Diss, Avoid>(dyn, g, tab, planes ? &*planes : nullptr, stage_in, u.data(),
                                                      l, a, b, T(dt), last, stage_out);
        stage_in = stage_out;
      }
      std::swap(u, stage_a);
      tau += dt;
      ++report.steps;
      report.last_change_rate = double(change) / dt;
      if (progress && !progress(tau, report.last_change_rate)) {
        report.reason = StopReason::kCancelled;
        report.final_time = tau;
        return report;
      }
      if (converge && tau - snapshot_time >= cfg.convergence_window * (1 - 1e-9)) {
        report.last_change_rate = double(max_abs_difference(u.data(), snapshot.data(), size, T(cfg.convergence_floor))) / (tau - snapshot_time);
        if (report.last_change_rate < cfg.convergence_tolerance) {
          report.reason = StopReason::kConverged;
          break;
        }
        std::copy(u.data(), u.data() + size, snapshot.begin());
        snapshot_time = tau;
      }
      if (converge && tau >= cfg.max_horizon) {
        report.reason = StopReason::kMaxHorizon;
        break;
      }
    }
    std::copy(u.data(), u.data() + size, out + h * size);
  }
  report.final_time = tau;
  return report;
}

template <class Dyn, class T, class Scheme, Dissipation Diss>
SolveReport dispatch_avoid(const Dyn& dyn, const Grid& g, const T* l, const std::vector<double>& hs,
                           const SolverConfig& cfg, T* out, const ProgressCallback& pr) {
  switch (cfg.avoid) {
    case AvoidMode::kMinWithL: return run<Dyn, T, Scheme, Diss, AvoidMode::kMinWithL>(dyn, g, l, hs, cfg, out, pr);
    case AvoidMode::kMinHamiltonian:
      return run<Dyn, T, Scheme, Diss, AvoidMode::kMinHamiltonian>(dyn, g, l, hs, cfg, out, pr);
    case AvoidMode::kNone: return run<Dyn, T, Scheme, Diss, AvoidMode::kNone>(dyn, g, l, hs, cfg, out, pr);
  }
  throw std::invalid_argument("solver: unknown avoid mode");
}

template <class Dyn, class T, class Scheme>
SolveReport dispatch_dissipation(const Dyn& dyn, const Grid& g, const T* l, const std::vector<double>& hs,
                                 const SolverConfig& cfg, T* out, const ProgressCallback& pr) {
  if constexpr (kIsLineWise<Dyn>)  // the same bound at every costate: local is global
    return dispatch_avoid<Dyn, T, Scheme, Dissipation::kGlobal>(dyn, g, l, hs, cfg, out, pr);
  if (cfg.dissipation == Dissipation::kLocal)
    return dispatch_avoid<Dyn, T, Scheme, Dissipation::kLocal>(dyn, g, l, hs, cfg, out, pr);
  return dispatch_avoid<Dyn, T, Scheme, Dissipation::kGlobal>(dyn, g, l, hs, cfg, out, pr);
}

inline void validate(const Grid& g, int state_dim, const std::vector<double>& horizons, const SolverConfig& cfg) {
  if (g.ndim() != state_dim)
    throw std::invalid_argument("solve: the grid has " + std::to_string(g.ndim()) + " axes but the dynamics have " +
                                std::to_string(state_dim) + " states");
  if (!(cfg.cfl > 0 && cfg.cfl <= 1)) throw std::invalid_argument("solve: the CFL number must lie in (0, 1]");
  if (horizons.empty()) throw std::invalid_argument("solve: at least one horizon is needed");
  double prev = 0;
  for (double h : horizons) {
    if (std::isnan(h) || h < 0) throw std::invalid_argument("solve: horizons must be non-negative look-back times");
    if (h < prev) throw std::invalid_argument("solve: horizons must be non-decreasing");
    prev = h;
  }
  if (!(cfg.max_horizon > 0) || !(cfg.convergence_tolerance > 0) || !(cfg.convergence_window > 0))
    throw std::invalid_argument("solve: max_horizon, convergence_tolerance and convergence_window must be positive");
}

}  // namespace hjspar::detail

namespace hjspar {

template <class Dynamics, class T>
SolveReport solve(const Dynamics& dynamics, const Grid& grid, const T* l, const std::vector<double>& horizons,
                  const SolverConfig& config, T* out, const ProgressCallback& progress) {
  detail::validate(grid, Dynamics::kStateDim, horizons, config);
  return with_solver_model(dynamics, [&](const auto& model) {
    using Model = std::decay_t<decltype(model)>;
    switch (config.upwind) {
      case UpwindScheme::kFirstOrder:
        return detail::dispatch_dissipation<Model, T, FirstOrderScheme>(model, grid, l, horizons, config, out,
                                                                        progress);
      case UpwindScheme::kENO2:
        return detail::dispatch_dissipation<Model, T, ENO2Scheme>(model, grid, l, horizons, config, out, progress);
      case UpwindScheme::kWENO3:
        return detail::dispatch_dissipation<Model, T, WENO3Scheme>(model, grid, l, horizons, config, out, progress);
      case UpwindScheme::kWENO5:
        return detail::dispatch_dissipation<Model, T, WENO5Scheme>(model, grid, l, horizons, config, out, progress);
    }
    throw std::invalid_argument("solve: unknown upwind scheme");
  });
}

}  // namespace hjspar

#define HJSPAR_INSTANTIATE_SOLVE(Model)                                                                    \
  template hjspar::SolveReport hjspar::solve<hjspar::Model, float>(                                        \
      const hjspar::Model&, const hjspar::Grid&, const float*, const std::vector<double>&,                 \
      const hjspar::SolverConfig&, float*, const hjspar::ProgressCallback&);                               \
  template hjspar::SolveReport hjspar::solve<hjspar::Model, double>(                                       \
      const hjspar::Model&, const hjspar::Grid&, const double*, const std::vector<double>&,                \
      const hjspar::SolverConfig&, double*, const hjspar::ProgressCallback&);

// The sampled control-affine model of D states, in the precision of its samples.
#define HJSPAR_INSTANTIATE_SOLVE_CONTROL_AFFINE(D)                                                         \
  template hjspar::SolveReport hjspar::solve<hjspar::SampledControlAffine<D, float>, float>(               \
      const hjspar::SampledControlAffine<D, float>&, const hjspar::Grid&, const float*,                    \
      const std::vector<double>&, const hjspar::SolverConfig&, float*, const hjspar::ProgressCallback&);   \
  template hjspar::SolveReport hjspar::solve<hjspar::SampledControlAffine<D, double>, double>(             \
      const hjspar::SampledControlAffine<D, double>&, const hjspar::Grid&, const double*,                  \
      const std::vector<double>&, const hjspar::SolverConfig&, double*, const hjspar::ProgressCallback&);
