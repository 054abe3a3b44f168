// Runtime lookup of a whole-circuit safety value solved segment by segment.
//
// Each segment holds a 4D value on its own grid in a local frame (x, y along and across the
// segment's direction, speed v, heading relative to that direction). A world state
// (x, y, v, psi) is answered by the segment whose core [s_begin, s_end) holds the state's
// projection onto the centreline, multilinearly in that segment's frame.
//
// What a state outside its segment's grid gets is the value's lookup policy, recorded in its file:
// kOffGridUnsafe (hjspar's default) answers it as unsafe; kClipToGrid (the SPAR release's SafeSAC)
// moves it onto the nearest point of the grid along every non-periodic axis and answers that.
#pragma once

#include <cstdint>
#include <vector>

#include "hjspar/grid.hpp"
#include "hjspar/track.hpp"

namespace hjspar {

struct ValueSegment {
  Grid grid;                  // local (x, y, v, psi_rel)
  double origin_x, origin_y;  // world position of the local origin
  double angle;               // world heading of the local +x axis
  double s_begin, s_end;      // the core, in arc length along the track
  const float* values;        // grid.size() values, owned by the caller and kept alive by it
};

// The answer for one world state.
struct SafetyQuery {
  double value;        // V(x); negative (unsafe) off every grid and above the top speed (kOffGridUnsafe)
  double gradient[4];  // dV/d(x, y, v, psi) in the world frame (0 where off the grid and unsafe)
  double steer, accel; // the optimal safe control, normalised to the simulator's [-1, 1]
  int segment;         // which segment answered, -1 if none
};

enum class LookupPolicy { kOffGridUnsafe, kClipToGrid };

class TrackValue {
 public:
  // `segments` in order of s_begin, their cores tiling [0, track.length()).
  // backward_speed_max: states heading against their segment's direction (|psi_rel| > pi / 2)
  // faster than this are not covered (their braking would leave the grid upstream): unsafe.
  // The heading axis may be periodic (the full circle) or not (a range of headings); x, y and v
  // are not. Under kClipToGrid every finite state is answered, backward_speed_max is not used.
  TrackValue(Track track, std::vector<ValueSegment> segments, double accel_min, double accel_max, double steer_max,
             double backward_speed_max, LookupPolicy policy = LookupPolicy::kOffGridUnsafe);

  // The value given to states no segment covers (off every grid, above the top speed, or going
  // backwards faster than backward_speed_max) under kOffGridUnsafe, and to non-finite states under
  // either policy: min(l(x, y), kOffGridValue), never safe.
  static constexpr double kOffGridValue = -1.0;

  SafetyQuery query(double x, double y, double v, double psi, bool want_control) const;
  // Batched over n interleaved states (x, y, v, psi); OpenMP-parallel for large n. Any output
  // pointer may be null. gradient holds 4 per state, control 2 (steer, accel).
  void query(const double* states, int64_t n, double* value, double* gradient, double* control) const;

  int segment_at(double s) const;  // the segment whose core holds arc length s
  const std::vector<ValueSegment>& segments() const { return segments_; }
  const Track& track() const { return track_; }
  LookupPolicy policy() const { return policy_; }

 private:
  Track track_;
  std::vector<ValueSegment> segments_;
  double accel_min_, accel_max_, steer_max_, backward_speed_max_;
  LookupPolicy policy_;
};

}  // namespace hjspar
