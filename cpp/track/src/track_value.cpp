#include "hjspar/track_value.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "hjspar/interpolation.hpp"
#include "hjspar/vehicle.hpp"

namespace hjspar {

namespace {
double wrap_angle(double a) {
  a = std::fmod(a + M_PI, 2 * M_PI);
  if (a < 0) a += 2 * M_PI;
  return a - M_PI;
}
}  // namespace

TrackValue::TrackValue(Track track, std::vector<ValueSegment> segments, double accel_min, double accel_max,
                       double steer_max, double backward_speed_max, LookupPolicy policy)
    : track_(std::move(track)), segments_(std::move(segments)), accel_min_(accel_min), accel_max_(accel_max),
      steer_max_(steer_max), backward_speed_max_(backward_speed_max), policy_(policy) {
  if (segments_.empty()) throw std::invalid_argument("TrackValue: no segments");
  for (size_t i = 0; i < segments_.size(); ++i) {
    const auto& seg = segments_[i];
    const std::string name = "TrackValue: segment " + std::to_string(i);
    if (seg.grid.ndim() != 4) throw std::invalid_argument(name + ": grid must be 4D (x, y, v, psi)");
    if (seg.grid.periodic()[0] || seg.grid.periodic()[1] || seg.grid.periodic()[2])
      throw std::invalid_argument(name + ": only the heading axis may be periodic");
    if (seg.grid.periodic()[3] && std::abs(seg.grid.period(3) - 2 * M_PI) > 1e-9)
      throw std::invalid_argument(name + ": a periodic heading axis must span 2 pi");
    if (!seg.grid.periodic()[3] && !(seg.grid.lo()[3] >= -M_PI - 1e-9 && seg.grid.hi()[3] <= M_PI + 1e-9))
      throw std::invalid_argument(name + ": a heading range must lie within [-pi, pi]");
    if (!seg.values) throw std::invalid_argument(name + ": no values");
    if (!(seg.s_end > seg.s_begin)) throw std::invalid_argument(name + ": empty core");
    if (i > 0 && std::abs(seg.s_begin - segments_[i - 1].s_end) > 1e-6)
      throw std::invalid_argument(name + ": cores must tile the track without gaps");
  }
  if (std::abs(segments_.front().s_begin) > 1e-6 || std::abs(segments_.back().s_end - track_.length()) > 1e-3)
    throw std::invalid_argument("TrackValue: segment cores must cover [0, track length)");
}

int TrackValue::segment_at(double s) const {
  const double length = track_.length();
  s = std::fmod(s, length);
  if (s < 0) s += length;
  auto it = std::upper_bound(segments_.begin(), segments_.end(), s,
                             [](double v, const ValueSegment& seg) { return v < seg.s_begin; });
  return static_cast<int>(std::max<std::ptrdiff_t>(0, (it - segments_.begin()) - 1));
}

SafetyQuery TrackValue::query(double x, double y, double v, double psi, bool want_control) const {
  SafetyQuery q{};
  q.segment = -1;
  q.steer = 0;
  q.accel = vehicle::normalise_accel(accel_min_);  // off the grids: brake, wheels straight
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(v) || !std::isfinite(psi)) {
    q.value = kOffGridValue;
    return q;
  }
  const int i = segment_at(track_.project(x, y).s);
  const ValueSegment& seg = segments_[i];
  const double c = std::cos(seg.angle), s = std::sin(seg.angle);
  const double dx = x - seg.origin_x, dy = y - seg.origin_y;
  double local[4] = {c * dx + s * dy, -s * dx + c * dy, v, wrap_angle(psi - seg.angle)};
  double grad[4];
  const bool clip = policy_ == LookupPolicy::kClipToGrid;
  if (clip)
    for (int k = 0; k < 4; ++k)
      if (!seg.grid.periodic()[k]) local[k] = std::fmin(std::fmax(local[k], seg.grid.lo()[k]), seg.grid.hi()[k]);
  const bool fast_backwards = !clip && std::abs(local[3]) > M_PI / 2 && v > backward_speed_max_;
  const double value = fast_backwards ? NAN : interpolate<4, float>(seg.grid, seg.values, local, grad);
  if (std::isnan(value)) {  // outside the segment's grid, v beyond its speed range, or backwards too fast
    q.value = std::min(track_.signed_distance(x, y), kOffGridValue);
    return q;
  }
  q.value = value;
  q.segment = i;
  // Local gradient back to the world frame: (x, y) rotate with the segment; v and psi do not.
  q.gradient[0] = c * grad[0] - s * grad[1];
  q.gradient[1] = s * grad[0] + c * grad[1];
  q.gradient[2] = grad[2];
  q.gradient[3] = grad[3];
  if (want_control) {  // Eq. 7's bang-bang law, in the simulator's normalised units
    const double accel = grad[2] <= 0 ? accel_min_ : accel_max_;
    const double steer = v * grad[3] >= 0 ? steer_max_ : -steer_max_;
    q.accel = vehicle::normalise_accel(accel);
    q.steer = vehicle::normalise_steer(steer);
  }
  return q;
}

void TrackValue::query(const double* states, int64_t n, double* value, double* gradient, double* control) const {
  const bool want_control = control != nullptr;
#pragma omp parallel for schedule(static) if (n > 2048)
  for (int64_t i = 0; i < n; ++i) {
    const double* st = states + 4 * i;
    const SafetyQuery q = query(st[0], st[1], st[2], st[3], want_control);
    if (value) value[i] = q.value;
    if (gradient)
      for (int k = 0; k < 4; ++k) gradient[4 * i + k] = q.gradient[k];
    if (control) {
      control[2 * i] = q.steer;
      control[2 * i + 1] = q.accel;
    }
  }
}

}  // namespace hjspar
