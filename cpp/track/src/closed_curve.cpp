#include "hjspar/closed_curve.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

namespace hjspar {
namespace {

constexpr double kPi = 3.14159265358979323846;

// 8-point Gauss-Legendre nodes and weights on [-1, 1]: exact for polynomials of degree 15, and far
// below 1e-9 relative error for the smooth speed |r'(t)| of a chord-length spline piece.
constexpr std::array<double, 8> kGaussNodes = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                                               -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                                               0.7966664774136267,  0.9602898564975363};
constexpr std::array<double, 8> kGaussWeights = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                                                 0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                                                 0.2223810344533745, 0.1012285362903763};

}  // namespace

double CurveSample::speed() const { return std::sqrt(dx * dx + dy * dy); }

double CurveSample::heading() const {
  const double h = std::atan2(dy, dx);
  return h <= -kPi ? kPi : h;
}

double CurveSample::curvature() const {
  const double v = speed();
  return (dx * ddy - dy * ddx) / (v * v * v);
}

ClosedCurve::ClosedCurve(const std::vector<double>& x, const std::vector<double>& y) {
  const std::size_t n = x.size();
  if (n < 3 || y.size() != n) throw std::invalid_argument("ClosedCurve: at least 3 points, as many x as y");
  std::vector<double> t(n);
  double total = 0;
  for (std::size_t i = 0; i < n; ++i) {
    t[i] = total;
    const std::size_t j = (i + 1) % n;
    const double chord = std::hypot(x[j] - x[i], y[j] - y[i]);
    if (!(chord > 0)) throw std::invalid_argument("ClosedCurve: consecutive points coincide");
    total += chord;
  }
  knots_ = PeriodicKnots(std::move(t), total);
  auto splines = periodic_cubic_splines(knots_, {x, y});
  px_ = std::move(splines[0]);
  py_ = std::move(splines[1]);
  knot_s_.assign(n + 1, 0.0);
  for (int i = 0; i < size(); ++i) knot_s_[i + 1] = knot_s_[i] + piece_arc(i, knots_.width(i));
}

CurveSample ClosedCurve::piece_sample(int i, double u) const {
  const CubicPiece &x = px_[i], &y = py_[i];
  return {x.value(u), y.value(u), x.slope(u), y.slope(u), x.bend(u), y.bend(u)};
}

double ClosedCurve::piece_speed(int i, double u) const {
  const double dx = px_[i].slope(u), dy = py_[i].slope(u);
  return std::sqrt(dx * dx + dy * dy);
}

double ClosedCurve::piece_arc(int i, double u) const {
  const double half = 0.5 * u;
  double sum = 0;
  for (std::size_t k = 0; k < kGaussNodes.size(); ++k) sum += kGaussWeights[k] * piece_speed(i, half * (1 + kGaussNodes[k]));
  return half * sum;
}

CurveSample ClosedCurve::at_t(double t) const {
  double u = 0;
  const int i = knots_.locate(t, &u);
  return piece_sample(i, u);
}

double ClosedCurve::s_of_t(double t) const {
  double u = 0;
  const int i = knots_.locate(t, &u);
  return wrap_s(knot_s_[i] + piece_arc(i, u));
}

double ClosedCurve::wrap_s(double s) const {
  const double len = length();
  double w = std::fmod(s, len);
  if (w < 0) w += len;
  return w < len ? w : 0.0;
}

int ClosedCurve::locate_s(double s, double* offset) const {
  const double w = wrap_s(s);
  const auto it = std::upper_bound(knot_s_.begin(), knot_s_.end() - 1, w);
  const int i = static_cast<int>(it - knot_s_.begin()) - 1;
  *offset = w - knot_s_[i];
  return i;
}

double ClosedCurve::t_of_s(double s) const {
  double target = 0;
  const int i = locate_s(s, &target);
  const double h = knots_.width(i), piece_len = knot_s_[i + 1] - knot_s_[i];
  // The arc length grows monotonically in u (speed > 0): Newton from the chord-proportional guess,
  // kept inside the bracket [lo, hi] so that it cannot leave the piece.
  double lo = 0, hi = h, u = h * target / piece_len;
  const double tolerance = 1e-10 * std::max(piece_len, 1.0);  // 0.1 nm on metre pieces
  for (int iter = 0; iter < 60; ++iter) {
    const double residual = piece_arc(i, u) - target;
    if (std::abs(residual) <= tolerance) break;
    (residual > 0 ? hi : lo) = u;
    double next = u - residual / piece_speed(i, u);
    if (next <= lo || next >= hi) next = 0.5 * (lo + hi);
    u = next;
  }
  return knots_.knot(i) + u;
}

CurveSample ClosedCurve::at_s(double s) const {
  CurveSample c = at_t(t_of_s(s));
  // Convert derivatives from t to arc length: r_s = r_t / v, r_ss = (r_tt - (r_t . r_tt / v^2) r_t) / v^2.
  const double v = c.speed(), v2 = v * v;
  const double along = (c.dx * c.ddx + c.dy * c.ddy) / v2;
  const double ddx = (c.ddx - along * c.dx) / v2, ddy = (c.ddy - along * c.dy) / v2;
  return {c.x, c.y, c.dx / v, c.dy / v, ddx, ddy};
}

}  // namespace hjspar
