// Camera: ground-plane projection with precomputed per-pixel ground offsets (camera.hpp).
#include "hjspar/camera.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

namespace hjspar {

namespace {
constexpr double kPi = 3.14159265358979323846;

void require(bool ok, const char* field, const char* expected, double value) {
  if (!ok)
    throw std::invalid_argument(std::string("CameraOptions.") + field + ": expected " + expected + ", got " +
                                std::to_string(value));
}

struct Rgb {
  double r, g, b;
};
Rgb unpack(std::uint32_t c) { return {double(c & 255), double((c >> 8) & 255), double((c >> 16) & 255)}; }
std::uint32_t pack(const Rgb& c) {
  auto q = [](double v) { return std::clamp(static_cast<int>(v + 0.5), 0, 255); };
  return pack_rgb(q(c.r), q(c.g), q(c.b));
}
Rgb mix(const Rgb& a, const Rgb& b, double t) {
  return {a.r + (b.r - a.r) * t, a.g + (b.g - a.g) * t, a.b + (b.b - a.b) * t};
}

const Rgb kHaze{186, 189, 194};
const Rgb kSkyTop{140, 143, 150};
const Rgb kWallTop{150, 152, 156};
}  // namespace

std::uint32_t material_colour(std::uint8_t code) {
  const double shade = (code & ((1 << kShadeBits) - 1)) / 31.0;  // 0..1
  auto scaled = [shade](Rgb base, double amplitude) {
    const double f = 1.0 + amplitude * (2 * shade - 1);
    return pack({base.r * f, base.g * f, base.b * f});
  };
  switch (TrackScene::material_of(code)) {
    case Material::kAsphalt: return scaled({96, 97, 101}, 0.16);
    case Material::kEdgeLine: return scaled({232, 232, 230}, 0.04);
    case Material::kCurbRed: return scaled({196, 32, 30}, 0.06);
    case Material::kCurbWhite: return scaled({236, 236, 236}, 0.04);
    case Material::kGrass: return scaled({66, 104, 46}, 0.35);
    case Material::kWall: return scaled({34, 36, 40}, 0.45);
    case Material::kStartLine: return shade > 0.5 ? pack_rgb(240, 240, 240) : pack_rgb(28, 28, 30);
    case Material::kSky: return pack(kHaze);
  }
  return 0;
}

void CameraOptions::validate() const {
  require(width >= 8 && width <= 4096, "width", "an integer in [8, 4096]", width);
  require(height >= 8 && height <= 4096, "height", "an integer in [8, 4096]", height);
  require(std::isfinite(fov_deg) && fov_deg >= 10 && fov_deg <= 170, "fov_deg", "an angle in [10, 170] deg", fov_deg);
  require(std::isfinite(forward), "forward", "a finite offset", forward);
  require(std::isfinite(mount_height) && mount_height > 0.05, "mount_height", "a height above 0.05 m", mount_height);
  require(std::isfinite(max_distance) && max_distance > 1, "max_distance", "a distance above 1 m", max_distance);
  require(std::isfinite(haze_distance) && haze_distance > 0, "haze_distance", "a positive distance", haze_distance);
  require(!std::isnan(antialias_distance) && antialias_distance >= 0, "antialias_distance", "a distance >= 0",
          antialias_distance);
}

Camera::Camera(const CameraOptions& options) : options_(options) {
  options_.validate();
  const int w = options_.width, h = options_.height;
  focal_ = 0.5 * w / std::tan(0.5 * options_.fov_deg * kPi / 180.0);
  centre_row_ = 0.5 * h - 0.5;
  const double centre_col = 0.5 * w - 0.5;
  columns_.resize(w);
  for (int u = 0; u < w; ++u) {
    const double slope = -(u - centre_col) / focal_;
    columns_[u] = {slope, std::sqrt(1 + slope * slope)};
  }
  first_ground_row_ = static_cast<int>(std::floor(centre_row_)) + 1;
  row_forward_.resize(h - first_ground_row_);
  haze_.resize(static_cast<std::size_t>(h - first_ground_row_) * w);
  for (int v = first_ground_row_; v < h; ++v) {
    const double t = options_.mount_height * focal_ / (v - centre_row_);  // forward distance
    row_forward_[v - first_ground_row_] = t;
    for (int u = 0; u < w; ++u)
      haze_[static_cast<std::size_t>(v - first_ground_row_) * w + u] = haze_level(t * columns_[u].norm);
  }
  palette_.resize(kHazeLevels * 256);
  for (int level = 0; level < kHazeLevels; ++level) {
    const double f = static_cast<double>(level) / (kHazeLevels - 1);
    for (int code = 0; code < 256; ++code)
      palette_[level * 256 + code] = pack(mix(unpack(material_colour(static_cast<std::uint8_t>(code))), kHaze, f));
  }
  haze_colour_ = pack(kHaze);
  sky_.resize(h);
  for (int v = 0; v < h; ++v) {
    const double elevation = std::max(0.0, (centre_row_ - v) / focal_);  // tan of the angle above the horizon
    sky_[v] = pack(mix(kHaze, kSkyTop, std::min(1.0, std::sqrt(elevation / 0.9))));
  }
}

std::uint8_t Camera::haze_level(double distance) const {
  if (distance >= options_.max_distance) return kHazeLevels - 1;
  const double f = 1.0 - std::exp(-distance / options_.haze_distance);
  return static_cast<std::uint8_t>(std::min<double>(kHazeLevels - 1, std::floor(f * (kHazeLevels - 1) + 0.5)));
}

double Camera::trace_wall(const TrackScene::View& view, double res, double px, double py, double dx, double dy,
                          std::uint8_t* code) const {
  // In cell units from (px, py); the clearance is a chamfer distance (<= 8% over the Euclidean
  // one) from cell centres, so steps of 0.92 clearance - 1 cells never jump a wall.
  const double max_cells = options_.max_distance / res;
  double travelled = 0;
  while (travelled < max_cells) {
    const int ix = static_cast<int>(std::floor(px)), iy = static_cast<int>(std::floor(py));
    const int clear = view.clear(ix, iy);
    if (clear == 0) {
      *code = view.code(ix, iy);
      return travelled * res;
    }
    const double step = std::max(0.5, 0.92 * clear - 1.0);
    px += step * dx;
    py += step * dy;
    travelled += step;
  }
  return std::numeric_limits<double>::infinity();
}

namespace {
// Writes one packed RGB pixel; `wide` stores 4 bytes (the 4th is overwritten by the next pixel).
inline void put(std::uint8_t* p, std::uint32_t colour, bool wide) {
  if (wide) {
    std::memcpy(p, &colour, 4);
  } else {
    p[0] = static_cast<std::uint8_t>(colour);
    p[1] = static_cast<std::uint8_t>(colour >> 8);
    p[2] = static_cast<std::uint8_t>(colour >> 16);
  }
}
}  // namespace

void Camera::render(const TrackScene& scene, double x, double y, double psi, std::uint8_t* rgb,
                    std::uint8_t* segmentation) const {
  const int w = options_.width, h = options_.height;
  const double c = std::cos(psi), s = std::sin(psi);
  const double res = scene.options().resolution;
  const TrackScene::View view = scene.view();
  const double cam_x = (x + options_.forward * c - scene.origin_x()) / res;  // in cells
  const double cam_y = (y + options_.forward * s - scene.origin_y()) / res;

  // Per column: the wall distance, from one sphere-traced ray per column. Every 4th column is
  // traced; a column between two traced ones whose distances agree within 5% takes the linear
  // interpolation (walls are smooth), else it is traced too, so wall edges stay exact.
  double distance[4096];
  std::uint8_t wall_code[4096];
  auto trace = [&](int u) {
    const Column& col = columns_[u];
    const double dx = (c - s * col.lateral_slope) / col.norm, dy = (s + c * col.lateral_slope) / col.norm;
    wall_code[u] = TrackScene::kSolidCode;
    distance[u] = trace_wall(view, res, cam_x, cam_y, dx, dy, &wall_code[u]);
  };
  auto similar = [&](int a, int b) {
    const double da = distance[a], db = distance[b];
    return std::isfinite(da) && std::isfinite(db) && da > 0.5 && std::abs(da - db) < 0.05 * std::min(da, db);
  };
  // Fills the columns strictly between a and b (both traced).
  auto fill = [&](auto&& self, int a, int b) -> void {
    if (b - a < 2) return;
    if (similar(a, b)) {
      for (int u = a + 1; u < b; ++u) {
        const double t = static_cast<double>(u - a) / (b - a);
        distance[u] = distance[a] + t * (distance[b] - distance[a]);
        wall_code[u] = t < 0.5 ? wall_code[a] : wall_code[b];
      }
      return;
    }
    const int mid = (a + b) / 2;
    trace(mid);
    self(self, a, mid);
    self(self, mid, b);
  };
  constexpr int kStride = 4;
  trace(0);
  for (int a = 0; a < w - 1; a += kStride) {
    const int b = std::min(a + kStride, w - 1);
    trace(b);
    fill(fill, a, b);
  }

  // Per column: the first row of wall (top), of its darker body below the rail, and of ground.
  int top[4096], rail_end[4096], foot[4096];
  std::uint32_t wall_colour[4096], rail_colour[4096];
  const double wall_h = scene.options().wall_height, cam_h = options_.mount_height;
  int min_top = h, max_foot = first_ground_row_;
  for (int u = 0; u < w; ++u) {
    const double d = distance[u];
    if (!std::isfinite(d)) {  // nothing within max_distance: ground up to the horizon
      top[u] = foot[u] = rail_end[u] = first_ground_row_;
      wall_colour[u] = rail_colour[u] = haze_colour_;
    } else if (d < 1e-3) {  // the camera is inside a wall
      top[u] = 0;
      foot[u] = rail_end[u] = h;
      wall_colour[u] = rail_colour[u] = palette_[wall_code[u]];
    } else {
      const double t = d / columns_[u].norm;  // forward distance of the wall along this column
      const double top_row = centre_row_ - (wall_h - cam_h) * focal_ / t;
      const double foot_row = centre_row_ + cam_h * focal_ / t;
      top[u] = std::clamp(static_cast<int>(std::ceil(top_row)), 0, h);
      foot[u] = std::clamp(static_cast<int>(std::ceil(foot_row)), first_ground_row_, h);
      rail_end[u] = std::clamp(static_cast<int>(std::ceil(top_row + 0.15 * (foot_row - top_row))), 0, h);
      const int level = haze_level(d);
      wall_colour[u] = palette_[level * 256 + wall_code[u]];
      rail_colour[u] = pack(mix(kWallTop, kHaze, static_cast<double>(level) / (kHazeLevels - 1)));
    }
    min_top = std::min(min_top, top[u]);
    max_foot = std::max(max_foot, foot[u]);
  }

  const double bx = (x - scene.origin_x()) / res, by = (y - scene.origin_y()) / res;
  const double col0 = columns_[0].lateral_slope, dcol = w > 1 ? columns_[1].lateral_slope - col0 : 0.0;
  const std::uint32_t* __restrict palette = palette_.data();
  const std::uint8_t* __restrict haze = haze_.data();
  constexpr std::uint8_t kSkyClass = static_cast<std::uint8_t>(Material::kSky);
  constexpr std::uint8_t kWallClass = static_cast<std::uint8_t>(Material::kWall);
  for (int v = 0; v < h; ++v) {
    std::uint8_t* __restrict out = rgb + static_cast<std::size_t>(v) * w * 3;
    std::uint8_t* __restrict seg = segmentation ? segmentation + static_cast<std::size_t>(v) * w : nullptr;
    const bool last_row = v == h - 1;
    if (v < min_top) {  // sky only
      for (int u = 0; u < w; ++u) put(out + 3 * u, sky_[v], true);
      if (seg) std::memset(seg, kSkyClass, w);
      continue;
    }
    // Along a ground row the ground point moves linearly with u: (gx, gy) + u (ex, ey), in cells.
    // Far rows (ground points beyond kAntiAliasDistance) average 2 x 2 sub-pixel samples.
    struct Line {
      double gx = 0, gy = 0, ex = 0, ey = 0;
    };
    auto line_at = [&](double t) {
      const double fwd = (options_.forward + t) / res, left0 = t * col0 / res, dleft = t * dcol / res;
      return Line{bx + c * fwd - s * left0, by + s * fwd + c * left0, -s * dleft, c * dleft};
    };
    Line line, sub[4];
    bool anti_alias = false;
    int subsamples = 1;
    const std::uint8_t* row_haze = nullptr;
    if (v >= first_ground_row_) {
      const double t = row_forward_[v - first_ground_row_];
      line = line_at(t);
      row_haze = haze + static_cast<std::size_t>(v - first_ground_row_) * w;
      anti_alias = t > options_.antialias_distance;
      if (anti_alias) {  // sub-rows across the pixel's depth footprint: 2, or 4 where it is long
        const double hf = options_.mount_height * focal_;
        subsamples = t > 2.5 * options_.antialias_distance ? 4 : 2;
        for (int k = 0; k < subsamples; ++k)
          sub[k] = line_at(hf / (v - 0.5 + (k + 0.5) / subsamples - centre_row_));
        line = sub[subsamples / 2];  // the pixel's own sample (class, segmentation) is one of them
      }
    }
    auto lookup = [&](const Line& l, int u) {
      const double px = l.gx + u * l.ex, py = l.gy + u * l.ey;
      return (px >= 0 && py >= 0) ? view.code(static_cast<int>(px), static_cast<int>(py)) : TrackScene::kSolidCode;
    };
    auto ground = [&](int u) { return lookup(line, u); };
    // The pixel's colour from its code or, on rows seen at a grazing angle, the mean over its
    // depth footprint: thin lines along the road then stay continuous instead of breaking up.
    auto ground_colour = [&](int u, std::uint8_t code) {
      const std::uint32_t* pal = palette + row_haze[u] * 256;
      if (!anti_alias) return pal[code];
      std::uint32_t r = 0, g = 0, b = 0;
      for (int k = 0; k < subsamples; ++k) {
        const std::uint32_t q = pal[k == subsamples / 2 ? code : lookup(sub[k], u)];
        r += q & 255;
        g += (q >> 8) & 255;
        b += (q >> 16) & 255;
      }
      const std::uint32_t half = subsamples / 2;
      return ((r + half) / subsamples) | (((g + half) / subsamples) << 8) | (((b + half) / subsamples) << 16);
    };
    if (v >= max_foot) {  // ground only: the tight loop
      for (int u = 0; u < w; ++u) {
        const std::uint8_t code = ground(u);
        put(out + 3 * u, ground_colour(u, code), !last_row || u + 1 < w);
        if (seg) seg[u] = static_cast<std::uint8_t>(code >> kShadeBits);
      }
      continue;
    }
    for (int u = 0; u < w; ++u) {
      std::uint32_t colour;
      std::uint8_t cls;
      if (v >= foot[u]) {
        const std::uint8_t code = ground(u);
        colour = ground_colour(u, code);
        cls = static_cast<std::uint8_t>(code >> kShadeBits);
      } else if (v >= top[u]) {
        colour = v < rail_end[u] ? rail_colour[u] : wall_colour[u];
        cls = kWallClass;
      } else {
        colour = sky_[v];
        cls = kSkyClass;
      }
      put(out + 3 * u, colour, !last_row || u + 1 < w);
      if (seg) seg[u] = cls;
    }
  }
}

}  // namespace hjspar
