// Cost of Track queries on a circuit: ns per signed_distance and per project, for points spread
// over the track and a margin around it (as a segment grid's (x, y) plane sees them), single-threaded.
//
//   build/dev/track_bench [track.csv] [queries]   (default: track_data/thruxton.csv, 2,000,000)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "hjspar/track.hpp"

namespace {

using Clock = std::chrono::steady_clock;

// Points near the track: a random arc length, a lateral offset uniform in [-(w + margin), w + margin].
std::vector<double> sample_points(const hjspar::Track& track, std::size_t n, double margin, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<double> xy(2 * n);
  for (std::size_t i = 0; i < n; ++i) {
    const double s = unit(rng) * track.length();
    const double lo = -(track.width_right(s) + margin), hi = track.width_left(s) + margin;
    const double lateral = lo + (hi - lo) * unit(rng);
    double x = 0, y = 0;
    track.position(s, &x, &y);
    const double h = track.heading(s);
    xy[2 * i] = x - lateral * std::sin(h);
    xy[2 * i + 1] = y + lateral * std::cos(h);
  }
  return xy;
}

template <class Fn>
double ns_per_query(std::size_t n, Fn fn) {
  const auto start = Clock::now();
  fn();
  return std::chrono::duration<double, std::nano>(Clock::now() - start).count() / static_cast<double>(n);
}

}  // namespace

int main(int argc, char** argv) {
  const std::string path = argc > 1 ? argv[1] : "track_data/thruxton.csv";
  const std::size_t n = argc > 2 ? std::strtoul(argv[2], nullptr, 10) : 2'000'000;
  const auto build_start = Clock::now();
  const hjspar::Track track = hjspar::Track::from_csv(path);
  const double build_ms = std::chrono::duration<double, std::milli>(Clock::now() - build_start).count();
  std::printf("%s: %.1f m, %zu points, %zu + %zu boundary vertices, tolerance %.2e m, built in %.1f ms\n",
              path.c_str(), track.length(), track.points().size(), track.boundary(hjspar::Side::Left).size(),
              track.boundary(hjspar::Side::Right).size(), track.distance_tolerance(), build_ms);

  for (const double margin : {0.0, 5.0, 20.0}) {
    const std::vector<double> xy = sample_points(track, n, margin, 7);
    double checksum = 0;
    const double sd = ns_per_query(n, [&] {
      for (std::size_t i = 0; i < n; ++i) checksum += track.signed_distance(xy[2 * i], xy[2 * i + 1]);
    });
    const double pr = ns_per_query(n, [&] {
      for (std::size_t i = 0; i < n; ++i) checksum += track.project(xy[2 * i], xy[2 * i + 1]).lateral;
    });
    std::printf("points up to %4.1f m off the track: signed_distance %6.1f ns, project %6.1f ns  (checksum %.3g)\n",
                margin, sd, pr, checksum);
  }
  return 0;
}
