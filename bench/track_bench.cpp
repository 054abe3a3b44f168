// Cost of Track queries on a circuit: ns per signed_distance and per project, single-threaded, for
// points spread over the track and a margin around it (as a segment grid's (x, y) plane sees
// them), in random order (every query a cache miss) and in track order (as a simulator or a grid
// sweep asks). Times are this process's CPU time, so other load on a shared machine does not
// inflate them; the wall-clock figure is printed alongside. Last, a segment grid's (x, y) plane.
//
//   build/dev/track_bench [track.csv] [queries]   (default: track_data/thruxton.csv, 2,000,000)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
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

double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

struct Cost {
  double cpu_ns, wall_ns;
};

template <class Fn>
Cost ns_per_query(std::size_t n, Fn fn) {
  const double cpu0 = cpu_seconds();
  const auto wall0 = Clock::now();
  fn();
  const double wall = std::chrono::duration<double, std::nano>(Clock::now() - wall0).count();
  return {1e9 * (cpu_seconds() - cpu0) / static_cast<double>(n), wall / static_cast<double>(n)};
}

// Sorts points by their arc length along the track (the order a simulator or a sweep produces).
std::vector<double> in_track_order(const hjspar::Track& track, const std::vector<double>& xy) {
  const std::size_t n = xy.size() / 2;
  std::vector<std::pair<double, std::size_t>> keyed(n);
  for (std::size_t i = 0; i < n; ++i) keyed[i] = {track.project(xy[2 * i], xy[2 * i + 1]).s, i};
  std::sort(keyed.begin(), keyed.end());
  std::vector<double> out(xy.size());
  for (std::size_t k = 0; k < n; ++k) {
    out[2 * k] = xy[2 * keyed[k].second];
    out[2 * k + 1] = xy[2 * keyed[k].second + 1];
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string path = argc > 1 ? argv[1] : "track_data/thruxton.csv";
  const std::size_t n = argc > 2 ? std::strtoul(argv[2], nullptr, 10) : 2'000'000;
  const auto build_start = Clock::now();
  const hjspar::Track track = hjspar::Track::from_csv(path);
  const double build_ms = std::chrono::duration<double, std::milli>(Clock::now() - build_start).count();
  std::printf("%s: %.1f m, %zu points, %zu + %zu boundary vertices, tolerance %.2e m, built in %.1f ms\n",
              path.c_str(), track.length(), track.points().size(), track.boundary(hjspar::Side::kLeft).size(),
              track.boundary(hjspar::Side::kRight).size(), track.distance_tolerance(), build_ms);

  std::printf("%zu queries per case; ns per query, CPU time (wall-clock in brackets)\n", n);
  std::printf("%-28s %-7s %24s %24s\n", "points", "order", "signed_distance", "project");
  double checksum = 0;
  for (const double margin : {0.0, 5.0, 20.0}) {
    const std::vector<double> random = sample_points(track, n, margin, 7);
    const std::vector<double> ordered = in_track_order(track, random);
    for (const auto* xy : {&random, &ordered}) {
      const std::vector<double>& p = *xy;
      const Cost sd = ns_per_query(n, [&] {
        for (std::size_t i = 0; i < n; ++i) checksum += track.signed_distance(p[2 * i], p[2 * i + 1]);
      });
      const Cost pr = ns_per_query(n, [&] {
        for (std::size_t i = 0; i < n; ++i) checksum += track.project(p[2 * i], p[2 * i + 1]).lateral;
      });
      char label[64];
      std::snprintf(label, sizeof label, "up to %.0f m off the track", margin);
      std::printf("%-28s %-7s %12.1f (%8.1f) %12.1f (%8.1f)\n", label, xy == &random ? "random" : "track", sd.cpu_ns,
                  sd.wall_ns, pr.cpu_ns, pr.wall_ns);
    }
  }
  // A segment grid's (x, y) plane: 400 x 400 nodes over 100 m x 100 m round Campbell (s = 700 m),
  // most of them off the track, visited in raster order.
  double cx = 0, cy = 0;
  track.position(700.0, &cx, &cy);
  const int side = 400;
  const Cost plane = ns_per_query(static_cast<std::size_t>(side) * side, [&] {
    for (int i = 0; i < side; ++i)
      for (int j = 0; j < side; ++j) checksum += track.signed_distance(cx - 50 + 0.25 * i, cy - 50 + 0.25 * j);
  });
  std::printf("%-28s %-7s %12.1f (%8.1f)\n", "400 x 400 plane at Campbell", "raster", plane.cpu_ns, plane.wall_ns);
  std::printf("(checksum %.6g)\n", checksum);
  return 0;
}
