// TrackScene: rasterises the track's scenery from its centreline geometry (scene.hpp).
//
// Rather than projecting every cell onto the centreline, the centreline is swept: at stations
// closer together than half a cell (closer still on the outside of tight corners), points along
// the normal are splatted into the raster, and each cell keeps the splat with the smallest
// |lateral offset|, i.e. its nearest centreline point. Material and texture follow from (s, l).
#include "hjspar/scene.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace hjspar {

namespace {

void require(bool ok, const char* field, const char* expected, double value) {
  if (!ok)
    throw std::invalid_argument(std::string("SceneOptions.") + field + ": expected " + expected + ", got " +
                                std::to_string(value));
}

std::uint32_t hash2(std::int32_t x, std::int32_t y, std::uint32_t seed) {
  std::uint32_t h = static_cast<std::uint32_t>(x) * 0x8da6b343u ^ static_cast<std::uint32_t>(y) * 0xd8163841u ^
                    seed * 0xcb1ab31fu;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return h;
}
double hash_unit(std::int32_t x, std::int32_t y, std::uint32_t seed) { return (hash2(x, y, seed) & 0xffff) / 65535.0; }

// Smooth value noise in [0, 1] with features `scale` cells apart.
double value_noise(int ix, int iy, int scale, std::uint32_t seed) {
  const int gx = ix >= 0 ? ix / scale : (ix - scale + 1) / scale;
  const int gy = iy >= 0 ? iy / scale : (iy - scale + 1) / scale;
  double fx = static_cast<double>(ix - gx * scale) / scale, fy = static_cast<double>(iy - gy * scale) / scale;
  fx = fx * fx * (3 - 2 * fx);
  fy = fy * fy * (3 - 2 * fy);
  const double a = hash_unit(gx, gy, seed), b = hash_unit(gx + 1, gy, seed);
  const double c = hash_unit(gx, gy + 1, seed), d = hash_unit(gx + 1, gy + 1, seed);
  return (a + (b - a) * fx) * (1 - fy) + (c + (d - c) * fx) * fy;
}

std::uint8_t make_code(Material m, double shade01) {
  const int shade = std::clamp(static_cast<int>(shade01 * 31.0 + 0.5), 0, 31);
  return static_cast<std::uint8_t>((static_cast<int>(m) << kShadeBits) | shade);
}

// Centreline quantities on a regular s grid, linearly interpolated (cheap per-cell lookups).
class Profile {
 public:
  Profile(const Track& track, double step, double smoothing_half_window) : length_(track.length()) {
    n_ = std::max(8, static_cast<int>(std::ceil(length_ / step)));
    step_ = length_ / n_;
    left_.resize(n_);
    right_.resize(n_);
    curvature_.resize(n_);
    for (int i = 0; i < n_; ++i) {
      const double s = i * step_;
      left_[i] = track.width_left(s);
      right_[i] = track.width_right(s);
      curvature_[i] = track.curvature(s);
    }
    // Moving average of the curvature over +-smoothing_half_window (around the loop).
    const int k = std::max(1, static_cast<int>(smoothing_half_window / step_));
    smoothed_.resize(n_);
    for (int i = 0; i < n_; ++i) {
      double sum = 0;
      for (int j = -k; j <= k; ++j) sum += curvature_[((i + j) % n_ + n_) % n_];
      smoothed_[i] = sum / (2 * k + 1);
    }
  }
  double length() const { return length_; }
  double left(double s) const { return at(left_, s); }
  double right(double s) const { return at(right_, s); }
  double curvature(double s) const { return at(curvature_, s); }
  double smoothed_curvature(double s) const { return at(smoothed_, s); }

 private:
  double at(const std::vector<double>& v, double s) const {
    double u = s;
    if (u < 0 || u >= length_) {
      u = std::fmod(u, length_);
      if (u < 0) u += length_;
    }
    const double f = u / step_;
    const int i = std::min(static_cast<int>(f), n_ - 1);
    const double t = f - i;
    return v[i] * (1 - t) + v[(i + 1) % n_] * t;
  }
  double length_, step_ = 1;
  int n_ = 0;
  std::vector<double> left_, right_, curvature_, smoothed_;
};

}  // namespace

void SceneOptions::validate() const {
  require(std::isfinite(resolution) && resolution >= 0.02 && resolution <= 2.0, "resolution",
          "a cell size in [0.02, 2] m", resolution);
  require(std::isfinite(edge_line_width) && edge_line_width >= 0, "edge_line_width", "a width >= 0", edge_line_width);
  require(std::isfinite(curb_width) && curb_width >= 0, "curb_width", "a width >= 0", curb_width);
  require(std::isfinite(curb_min_curvature) && curb_min_curvature > 0, "curb_min_curvature", "a positive curvature",
          curb_min_curvature);
  require(std::isfinite(curb_stripe_length) && curb_stripe_length > 0, "curb_stripe_length", "a positive length",
          curb_stripe_length);
  require(std::isfinite(runoff) && runoff > curb_width, "runoff", "a distance above curb_width", runoff);
  require(std::isfinite(wall_height) && wall_height > 0, "wall_height", "a positive height", wall_height);
  require(std::isfinite(margin) && margin >= 1, "margin", "a distance >= 1 m", margin);
}

TrackScene::TrackScene(const Track& track, const SceneOptions& options) : options_(options) {
  options_.validate();
  rasterise(track);
  compute_clearance();
}

std::uint8_t TrackScene::code_at(double x, double y) const {
  const double r = options_.resolution;
  return code(static_cast<int>(std::floor((x - x0_) / r)), static_cast<int>(std::floor((y - y0_) / r)));
}

void TrackScene::rasterise(const Track& track) {
  const SceneOptions& o = options_;
  const double res = o.resolution;
  const double curb_half_window = 8.0;  // m of centreline the curb decision is smoothed over
  const Profile profile(track, 0.25, curb_half_window);
  const double length = profile.length();
  const double wall_band = 1.0;  // m of wall cells splatted beyond the wall line

  // Bounding box of everything splatted.
  double reach = 0, xmin = INFINITY, xmax = -INFINITY, ymin = INFINITY, ymax = -INFINITY;
  for (double s = 0; s < length; s += 1.0) {
    const double d = std::max(profile.left(s), profile.right(s)) + o.runoff + wall_band;
    reach = std::max(reach, d);
    double px, py;
    track.position(s, &px, &py);
    xmin = std::min(xmin, px - d);
    xmax = std::max(xmax, px + d);
    ymin = std::min(ymin, py - d);
    ymax = std::max(ymax, py + d);
  }
  x0_ = xmin - o.margin;
  y0_ = ymin - o.margin;
  nx_ = static_cast<int>(std::ceil((xmax + o.margin - x0_) / res));
  ny_ = static_cast<int>(std::ceil((ymax + o.margin - y0_) / res));
  tiles_x_ = (nx_ + kTile - 1) / kTile;
  tiles_y_ = (ny_ + kTile - 1) / kTile;
  tiles_.assign(static_cast<std::size_t>(tiles_x_) * tiles_y_, -1);

  // Nearest-centreline splats: |l|, s and l per stored cell.
  std::vector<float> best_abs, best_s, best_l;
  auto cell_index = [&](int ix, int iy) -> std::size_t {
    std::int32_t& t = tiles_[(iy >> kTileBits) * tiles_x_ + (ix >> kTileBits)];
    if (t < 0) {
      t = static_cast<std::int32_t>(best_abs.size() >> (2 * kTileBits));
      const std::size_t n = best_abs.size() + kTile * kTile;
      best_abs.resize(n, std::numeric_limits<float>::infinity());
      best_s.resize(n, 0.0f);
      best_l.resize(n, 0.0f);
    }
    return cell_offset(t, ix, iy);
  };
  const double lateral_step = 0.5 * res;
  double s = 0;
  while (s < length) {
    double px, py;
    track.position(s, &px, &py);
    const double heading = track.heading(s), k = profile.curvature(s);
    const double nx = -std::sin(heading), ny = std::cos(heading);  // left normal
    double extent_left = profile.left(s) + o.runoff + wall_band;
    double extent_right = profile.right(s) + o.runoff + wall_band;
    // On the inside of a corner, stop short of the centre of curvature.
    if (k > 1e-9) extent_left = std::min(extent_left, 0.98 / k);
    if (k < -1e-9) extent_right = std::min(extent_right, 0.98 / -k);
    for (double l = -extent_right; l <= extent_left; l += lateral_step) {
      const int ix = static_cast<int>(std::floor((px + l * nx - x0_) / res));
      const int iy = static_cast<int>(std::floor((py + l * ny - y0_) / res));
      if (ix < 0 || iy < 0 || ix >= nx_ || iy >= ny_) continue;
      const std::size_t c = cell_index(ix, iy);
      if (std::abs(l) < best_abs[c]) {
        best_abs[c] = static_cast<float>(std::abs(l));
        best_s[c] = static_cast<float>(s);
        best_l[c] = static_cast<float>(l);
      }
    }
    // Stations close enough that the outermost splats stay under half a cell apart.
    s += lateral_step / (1.0 + reach * std::abs(k));
  }

  codes_.assign(best_abs.size(), kSolidCode);
  for (int ty = 0; ty < tiles_y_; ++ty) {
    for (int tx = 0; tx < tiles_x_; ++tx) {
      const std::int32_t t = tiles_[ty * tiles_x_ + tx];
      if (t < 0) continue;
      for (int j = 0; j < kTile; ++j) {
        for (int i = 0; i < kTile; ++i) {
          const int ix = tx * kTile + i, iy = ty * kTile + j;
          const std::size_t c = cell_offset(t, ix, iy);
          if (!std::isfinite(best_abs[c])) continue;
          const double cs = best_s[c], cl = best_l[c];
          const bool left = cl >= 0;
          const double width = left ? profile.left(cs) : profile.right(cs);
          const double beyond = std::abs(cl) - width;  // distance past the edge
          const double fine = hash_unit(ix, iy, 1);
          std::uint8_t code;
          if (beyond > o.runoff) {
            const int panel = static_cast<int>(std::floor(cs / 4.0));
            code = make_code(Material::kWall, 0.35 + 0.3 * ((panel & 1) ? 1.0 : 0.0) + 0.1 * fine);
          } else if (beyond >= 0) {
            const double kc = profile.smoothed_curvature(cs);
            const bool inside = left ? kc > o.curb_min_curvature : kc < -o.curb_min_curvature;
            if (beyond < o.curb_width && inside) {
              const bool red = static_cast<int>(std::floor(cs / o.curb_stripe_length)) & 1;
              code = make_code(red ? Material::kCurbRed : Material::kCurbWhite, 0.5 + 0.2 * (fine - 0.5));
            } else {
              // Mowing stripes across the run-off (a motion and heading cue) over patchy grass.
              const double stripe = static_cast<int>(std::floor(cs / 6.0)) & 1 ? 0.15 : 0.0;
              code = make_code(Material::kGrass, 0.25 + stripe + 0.35 * value_noise(ix, iy, 12, 2) + 0.25 * fine);
            }
          } else if (beyond > -o.edge_line_width) {
            code = make_code(Material::kEdgeLine, 0.6 + 0.4 * fine);
          } else if (std::min(cs, length - cs) < 0.6) {
            const int check = static_cast<int>(std::floor(cs / 0.6 + 8)) + static_cast<int>(std::floor(cl / 0.6 + 64));
            code = make_code(Material::kStartLine, (check & 1) ? 1.0 : 0.0);
          } else {
            // Large patches and a fine grain, low in contrast like worn asphalt.
            code = make_code(Material::kAsphalt, 0.5 + 0.5 * (value_noise(ix, iy, 25, 3) - 0.5) +
                                                     0.35 * (value_noise(ix, iy, 3, 4) - 0.5) + 0.08 * (fine - 0.5));
          }
          codes_[c] = code;
        }
      }
    }
  }
}

void TrackScene::compute_clearance() {
  // Chamfer (3, 4) distance transform in two raster passes; cells outside stored tiles are walls.
  constexpr std::uint16_t kFar = 60000;
  std::vector<std::uint16_t> d(codes_.size());
  for (std::size_t c = 0; c < codes_.size(); ++c) d[c] = material_of(codes_[c]) == Material::kWall ? 0 : kFar;
  auto get = [&](int ix, int iy) -> std::uint16_t {
    const std::int32_t t = tile_of(ix, iy);
    return t < 0 ? 0 : d[cell_offset(t, ix, iy)];
  };
  auto relax = [&](int ix, int iy, const int (*offsets)[3]) {
    const std::int32_t t = tile_of(ix, iy);
    if (t < 0) return;
    std::uint16_t& v = d[cell_offset(t, ix, iy)];
    if (v == 0) return;
    for (int k = 0; k < 4; ++k)
      v = std::min<std::uint16_t>(v, static_cast<std::uint16_t>(
                                         std::min<int>(kFar, get(ix + offsets[k][0], iy + offsets[k][1]) + offsets[k][2])));
  };
  static const int forward[4][3] = {{-1, 0, 3}, {-1, -1, 4}, {0, -1, 3}, {1, -1, 4}};
  static const int backward[4][3] = {{1, 0, 3}, {1, 1, 4}, {0, 1, 3}, {-1, 1, 4}};
  for (int iy = 0; iy < ny_; ++iy)
    for (int ix = 0; ix < nx_; ++ix) relax(ix, iy, forward);
  for (int iy = ny_ - 1; iy >= 0; --iy)
    for (int ix = nx_ - 1; ix >= 0; --ix) relax(ix, iy, backward);
  clearance_.resize(codes_.size());
  for (std::size_t c = 0; c < d.size(); ++c) clearance_[c] = static_cast<std::uint8_t>(std::min(255, d[c] / 3));
}

}  // namespace hjspar
