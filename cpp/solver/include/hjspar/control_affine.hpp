// A control-and-disturbance-affine model sampled on the solver's grid:
//   x' = f(x) + G(x) u + H(x) d,  u in [u_lo, u_hi] (maximises V),  d in [d_lo, d_hi] (minimises V),
// where f, G and H are given by their values at every grid node (hjspar.dynamics.ControlAffine
// samples its NumPy functions once). Entries that are the same at every node are kept as
// constants and entries that are zero everywhere are dropped, so a model stores only what varies.
//
// Unlike the built-in models it is evaluated a line at a time (kLineWise): the solver hands it
// the one-sided derivatives of a whole grid line and it accumulates the Hamiltonian and the
// dissipation coefficients entry by entry, each a loop over contiguous nodes. Its dissipation
// bound is hj_reachability's for control-affine dynamics, alpha_i = |f_i| + sum_j |G_ij| max|u_j|
// + sum_j |H_ij| max|d_j|, at every costate (so "local" dissipation is the same as "global").
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace hjspar {

// Samples carry this many values of tail padding past the grid's last node (the solver's line
// loops run over whole SIMD lanes and read them; their results are never used).
constexpr int64_t kSamplePadding = 8;

// One entry of f (col unused), G or H: row i, column j, a constant or node samples.
template <class T>
struct AffineEntry {
  int row = 0;
  int col = 0;
  T constant = 0;
  const T* samples = nullptr;  // grid.size() + kSamplePadding values (tail padding), or nullptr: constant
};

template <int D, class T>
struct SampledControlAffine {
  static constexpr int kStateDim = D;
  static constexpr bool kLineWise = true;
  static constexpr const char* kName = "ControlAffine";

  std::vector<AffineEntry<T>> drift;     // f
  std::vector<AffineEntry<T>> control;   // G
  std::vector<AffineEntry<T>> disturb;   // H
  std::vector<T> u_lo, u_hi, d_lo, d_hi;

  SampledControlAffine(std::vector<AffineEntry<T>> f, std::vector<AffineEntry<T>> g, std::vector<AffineEntry<T>> h,
                       std::vector<double> ulo, std::vector<double> uhi, std::vector<double> dlo,
                       std::vector<double> dhi)
      : drift(std::move(f)), control(std::move(g)), disturb(std::move(h)) {
    check_box("control_bounds", ulo, uhi, u_lo, u_hi);
    check_box("disturbance_bounds", dlo, dhi, d_lo, d_hi);
    check_entries("f", drift, 1);
    check_entries("G", control, static_cast<int>(u_lo.size()));
    check_entries("H", disturb, static_cast<int>(d_lo.size()));
    // Grouped by column, so each column's switching function is summed in one pass.
    auto by_col = [](const AffineEntry<T>& a, const AffineEntry<T>& b) { return a.col < b.col; };
    std::stable_sort(control.begin(), control.end(), by_col);
    std::stable_sort(disturb.begin(), disturb.end(), by_col);
  }

  // Over the n_pad nodes of the line starting at node `offset`, from the one-sided derivatives
  // (axis k of node c at minus[k * stride + c]): ham[c] = H(x, (D- + D+) / 2) and
  // alpha[k * stride + c] = the dissipation bound. `tmp` holds n_pad values of scratch.
  void line_terms(int64_t offset, int64_t n_pad, const T* __restrict minus, const T* __restrict plus,
                  int64_t stride, T* __restrict ham, T* __restrict alpha, T* __restrict tmp) const {
    std::fill(ham, ham + n_pad, T(0));
    for (int k = 0; k < D; ++k) std::fill(alpha + k * stride, alpha + k * stride + n_pad, T(0));
    for (const auto& e : drift) {
      const int64_t k = e.row * stride;
      accumulate(e, offset, n_pad, minus + k, plus + k, T(1), ham, alpha + k);
    }
    players(control, u_lo, u_hi, true, offset, n_pad, minus, plus, stride, ham, alpha, tmp);
    players(disturb, d_lo, d_hi, false, offset, n_pad, minus, plus, stride, ham, alpha, tmp);
  }

 private:
  static void check_box(const char* name, const std::vector<double>& lo, const std::vector<double>& hi,
                        std::vector<T>& lo_out, std::vector<T>& hi_out) {
    if (lo.size() != hi.size())
      throw std::invalid_argument(std::string("ControlAffine: ") + name + " must have lo and hi of one length");
    for (size_t j = 0; j < lo.size(); ++j)
      if (!(std::isfinite(lo[j]) && std::isfinite(hi[j]) && lo[j] <= hi[j]))
        throw std::invalid_argument(std::string("ControlAffine: ") + name + " must be finite with lo <= hi");
    lo_out.assign(lo.begin(), lo.end());
    hi_out.assign(hi.begin(), hi.end());
  }
  static void check_entries(const char* name, const std::vector<AffineEntry<T>>& entries, int cols) {
    for (const auto& e : entries)
      if (e.row < 0 || e.row >= D || e.col < 0 || e.col >= cols)
        throw std::invalid_argument(std::string("ControlAffine: an entry of ") + name + " is out of range");
  }

  // sum[c] += e(c) * weight * p_i(c) with p_i the mean costate, and alpha_i += |e(c)| * weight.
  static void accumulate(const AffineEntry<T>& e, int64_t offset, int64_t n_pad, const T* __restrict minus,
                         const T* __restrict plus, T weight, T* __restrict sum, T* __restrict alpha) {
    const T half = T(0.5);
    if (e.samples) {
      const T* __restrict s = e.samples + offset;
#pragma omp simd
      for (int64_t c = 0; c < n_pad; ++c) {
        sum[c] += s[c] * (half * (minus[c] + plus[c]));
        alpha[c] += std::abs(s[c]) * weight;
      }
    } else {
      const T v = e.constant, a = std::abs(e.constant) * weight;
#pragma omp simd
      for (int64_t c = 0; c < n_pad; ++c) {
        sum[c] += v * (half * (minus[c] + plus[c]));
        alpha[c] += a;
      }
    }
  }

  // One player's share: for each column j, its switching function s_j = sum_i M_ij p_i, then
  // ham += max (or min) over [lo_j, hi_j] of u_j s_j.
  static void players(const std::vector<AffineEntry<T>>& entries, const std::vector<T>& lo, const std::vector<T>& hi,
                      bool maximise, int64_t offset, int64_t n_pad, const T* minus, const T* plus, int64_t stride,
                      T* __restrict ham, T* alpha, T* __restrict tmp) {
    size_t e = 0;
    while (e < entries.size()) {
      const int j = entries[e].col;
      const T l = lo[j], h = hi[j];
      const T magnitude = std::max(std::abs(l), std::abs(h));
      std::fill(tmp, tmp + n_pad, T(0));
      for (; e < entries.size() && entries[e].col == j; ++e) {
        const int64_t k = entries[e].row * stride;
        accumulate(entries[e], offset, n_pad, minus + k, plus + k, magnitude, tmp, alpha + k);
      }
      if (maximise) {
#pragma omp simd
        for (int64_t c = 0; c < n_pad; ++c) ham[c] += std::max(l * tmp[c], h * tmp[c]);
      } else {
#pragma omp simd
        for (int64_t c = 0; c < n_pad; ++c) ham[c] += std::min(l * tmp[c], h * tmp[c]);
      }
    }
  }
};

}  // namespace hjspar
