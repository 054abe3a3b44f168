// Times hjspar's level-set solver from C++ alone (no Python), for 1 and 2 OpenMP threads, and
// checks that both thread counts give bit-identical values.
//
// Problems (issue 2's benchmark, look-back T = 2 s, CFL 0.75, global Lax-Friedrichs, float32,
// dV/dtau = min(H, 0) as in bench_vs_hj_reachability.py):
//   car4d: the kinematic car on a straight road, 61x41x31x36 over x in [0, 60], y in [-10, 10],
//          v in [0, 30], psi in [-pi, pi) periodic; a in [-6, 3], delta in [-0.35, 0.35], L = 3;
//          l = 6 - |y|;
//   dubins: the Dubins car (speed 1, |w| <= 1) avoiding the unit disk, 101^3 over [-3, 3]^2 x
//          [-pi, pi) with theta periodic; l = |(x, y)| - 1;
// each at the presets low (first order + RK1) and very_high (WENO5 + RK3). A cell-step is one
// grid node advanced by one time step (an RK3 step, three sweeps, counts once).
//
// Usage: solver_bench [--quick] [--repeats N] [--only NAME] [--threads 1,2]
//   --quick: smaller grids; --repeats: best of N solves; --only: a problem (car4d_low, ...) or a
//   model (car4d, dubins); --threads: OpenMP thread counts to time, the first the reference that
//   the others must reproduce bit for bit (default 1,2).
// Exit status 1 when the thread counts disagree, 2 on bad arguments.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "hjspar/dynamics.hpp"
#include "hjspar/grid.hpp"
#include "hjspar/solver.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kHorizon = 2.0;
constexpr const char* kUsage = "solver_bench [--quick] [--repeats N] [--only NAME] [--threads 1,2]";

struct Options {
  bool quick = false;
  int repeats = 1;
  std::string only;  // a problem name or a model ("car4d", "dubins"); empty: all
  std::vector<int> threads{1, 2};  // the first is the reference the others must match bit for bit
};

struct Preset {
  const char* name;
  hjspar::UpwindScheme scheme;
  int rk_order;
};
constexpr Preset kPresets[] = {{"low", hjspar::UpwindScheme::kFirstOrder, 1},
                               {"very_high", hjspar::UpwindScheme::kWENO5, 3}};

// l at every node of the grid, from a function of the node's coordinates.
std::vector<float> sample(const hjspar::Grid& g, const std::function<double(const std::vector<double>&)>& f) {
  std::vector<float> out(g.size());
  std::vector<double> x(g.ndim());
  for (int64_t flat = 0; flat < g.size(); ++flat) {
    int64_t rest = flat;
    for (int k = g.ndim() - 1; k >= 0; --k) {
      x[k] = g.coordinate(k, rest % g.shape()[k]);
      rest /= g.shape()[k];
    }
    out[flat] = static_cast<float>(f(x));
  }
  return out;
}

std::string shape_text(const hjspar::Grid& g) {
  std::string s;
  for (int k = 0; k < g.ndim(); ++k) s += (k ? "x" : "") + std::to_string(g.shape()[k]);
  return s;
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown CPU";
}

struct Timing {
  double seconds;      // wall clock
  double cpu_seconds;  // CPU time of the process over all threads (OpenMP spin-waits included)
  int64_t steps;
};

double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

template <class Dyn>
Timing time_solve(const Dyn& dyn, const hjspar::Grid& g, const std::vector<float>& l, const hjspar::SolverConfig& cfg,
                  int repeats, std::vector<float>& out) {
  Timing best{INFINITY, INFINITY, 0};
  for (int r = 0; r < repeats; ++r) {
    const double cpu_start = process_cpu_seconds();
    const auto start = std::chrono::steady_clock::now();
    const hjspar::SolveReport rep = hjspar::solve(dyn, g, l.data(), {kHorizon}, cfg, out.data());
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (s < best.seconds) best = {s, process_cpu_seconds() - cpu_start, rep.steps};
  }
  return best;
}

// Runs one problem at 1 and 2 threads; returns whether the two results are bit-identical.
template <class Dyn>
bool bench(const std::string& name, const Dyn& dyn, const hjspar::Grid& g, const std::vector<float>& l,
           const Preset& preset, const Options& opt) {
  hjspar::SolverConfig cfg;
  cfg.upwind = preset.scheme;
  cfg.rk_order = preset.rk_order;
  cfg.dissipation = hjspar::Dissipation::kGlobal;
  cfg.cfl = 0.75;
  cfg.avoid = hjspar::AvoidMode::kMinHamiltonian;

  std::vector<float> reference(g.size()), out(g.size());
  double reference_s = 0;
  bool identical = true;
  for (size_t run = 0; run < opt.threads.size(); ++run) {
    const int threads = opt.threads[run];
#ifdef _OPENMP
    omp_set_num_threads(threads);
#endif
    std::vector<float>& dest = run == 0 ? reference : out;
    const Timing t = time_solve(dyn, g, l, cfg, opt.repeats, dest);
    const double cell_steps = double(g.size()) * double(t.steps);
    std::printf("%-16s %-12s %4lld steps  %d thread%s %8.3f s (CPU %7.3f s)  %7.2f ns/cell-step  %9.3g cell-steps/s",
                name.c_str(), shape_text(g).c_str(), static_cast<long long>(t.steps), threads,
                threads == 1 ? " " : "s", t.seconds, t.cpu_seconds, 1e9 * t.seconds / cell_steps,
                cell_steps / t.seconds);
    if (run == 0) {
      reference_s = t.seconds;
    } else {
      const bool same = std::memcmp(reference.data(), out.data(), reference.size() * sizeof(float)) == 0;
      identical = identical && same;
      std::printf("  speed-up %.2fx  bit-identical to %d thread%s: %s", reference_s / t.seconds, opt.threads[0],
                  opt.threads[0] == 1 ? "" : "s", same ? "yes" : "NO");
    }
    std::printf("\n");
    std::fflush(stdout);
  }
  return identical;
}

bool wanted(const Options& opt, const std::string& model, const std::string& name) {
  return opt.only.empty() || opt.only == model || opt.only == name;
}

int parse_positive(const std::string& flag, const std::string& text) {
  size_t used = 0;
  int n = 0;
  try {
    n = std::stoi(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || n < 1)
    throw std::invalid_argument(flag + ": expected a positive integer, got '" + text + "'");
  return n;
}

const char* const kNames[] = {"car4d", "dubins", "car4d_low", "car4d_very_high", "dubins_low", "dubins_very_high"};

Options parse(int argc, char** argv) {
  Options opt;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quick") {
      opt.quick = true;
    } else if (a == "--repeats" && i + 1 < argc) {
      opt.repeats = parse_positive("--repeats", argv[++i]);
    } else if (a == "--only" && i + 1 < argc) {
      opt.only = argv[++i];
      if (std::find(std::begin(kNames), std::end(kNames), opt.only) == std::end(kNames))
        throw std::invalid_argument("--only: unknown problem '" + opt.only +
                                    "' (car4d, dubins, car4d_low, car4d_very_high, dubins_low, dubins_very_high)");
    } else if (a == "--threads" && i + 1 < argc) {
      opt.threads.clear();
      std::string list = argv[++i];
      for (size_t pos = 0; pos <= list.size();) {
        const size_t comma = std::min(list.find(',', pos), list.size());
        opt.threads.push_back(parse_positive("--threads", list.substr(pos, comma - pos)));
        pos = comma + 1;
      }
    } else {
      throw std::invalid_argument("unknown argument '" + a + "'; usage: " + kUsage);
    }
  }
  return opt;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  try {
    opt = parse(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "solver_bench: %s\n", e.what());
    return 2;
  }
#ifdef _OPENMP
  const int procs = omp_get_num_procs();
#else
  const int procs = 1;
  std::printf("built without OpenMP: every thread count runs single-threaded\n");
#endif
  double load[3] = {0, 0, 0};
  if (std::FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3) load[0] = load[1] = load[2] = -1;
    std::fclose(f);
  }
  std::printf("hjspar solver_bench: %s, %d CPUs, load average %.2f %.2f %.2f, T = %g s, best of %d\n",
              cpu_model().c_str(), procs, load[0], load[1], load[2], kHorizon, opt.repeats);
  std::printf("(a cell-step is one node advanced one time step; an RK3 step counts once)\n");

  const hjspar::Grid road({0.0, -10.0, 0.0, -kPi}, {60.0, 10.0, 30.0, kPi},
                          opt.quick ? std::vector<int64_t>{31, 21, 16, 18} : std::vector<int64_t>{61, 41, 31, 36},
                          {false, false, false, true});
  const hjspar::KinematicCar car(3.0, -6.0, 3.0, -0.35, 0.35);
  const int64_t n = opt.quick ? 41 : 101;
  const hjspar::Grid plane({-3.0, -3.0, -kPi}, {3.0, 3.0, kPi}, {n, n, n}, {false, false, true});
  const hjspar::DubinsCar dubins(1.0, 1.0);

  bool identical = true;
  for (const Preset& p : kPresets) {
    const std::string name = std::string("car4d_") + p.name;
    if (!wanted(opt, "car4d", name)) continue;
    const auto l = sample(road, [](const std::vector<double>& x) { return 6.0 - std::abs(x[1]); });
    identical = bench(name, car, road, l, p, opt) && identical;
  }
  for (const Preset& p : kPresets) {
    const std::string name = std::string("dubins_") + p.name;
    if (!wanted(opt, "dubins", name)) continue;
    const auto l = sample(plane, [](const std::vector<double>& x) { return std::hypot(x[0], x[1]) - 1.0; });
    identical = bench(name, dubins, plane, l, p, opt) && identical;
  }
  if (!identical) {
    std::printf("FAILED: the thread counts gave different values\n");
    return 1;
  }
  return 0;
}
