// Bird's-eye view and car footprints (birdseye.hpp).
#include "hjspar/birdseye.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "hjspar/camera.hpp"
#include "hjspar/vehicle.hpp"

namespace hjspar {

namespace {
void check_view(double metres_per_pixel, int width, int height) {
  if (!(metres_per_pixel > 0) || !std::isfinite(metres_per_pixel))
    throw std::invalid_argument("birdseye: metres_per_pixel must be positive");
  if (width < 1 || height < 1 || width > 8192 || height > 8192)
    throw std::invalid_argument("birdseye: width and height must be in [1, 8192]");
}
}  // namespace

void render_birdseye(const TrackScene& scene, double centre_x, double centre_y, double metres_per_pixel, int width,
                     int height, std::uint8_t* rgb) {
  check_view(metres_per_pixel, width, height);
  for (int v = 0; v < height; ++v) {
    const double wy = centre_y + (0.5 * height - 0.5 - v) * metres_per_pixel;
    for (int u = 0; u < width; ++u) {
      const double wx = centre_x + (u - 0.5 * width + 0.5) * metres_per_pixel;
      const std::uint32_t c = material_colour(scene.code_at(wx, wy));
      std::uint8_t* p = rgb + (static_cast<std::size_t>(v) * width + u) * 3;
      p[0] = static_cast<std::uint8_t>(c);
      p[1] = static_cast<std::uint8_t>(c >> 8);
      p[2] = static_cast<std::uint8_t>(c >> 16);
    }
  }
}

void draw_car_footprint(double centre_x, double centre_y, double metres_per_pixel, int width, int height, double x,
                        double y, double psi, double length, double car_width, std::uint32_t colour,
                        std::uint8_t* rgb) {
  check_view(metres_per_pixel, width, height);
  const double c = std::cos(psi), s = std::sin(psi);
  const double reach = 0.5 * std::hypot(length, car_width) / metres_per_pixel + 1;
  const double pu = (x - centre_x) / metres_per_pixel + 0.5 * width - 0.5;
  const double pv = 0.5 * height - 0.5 - (y - centre_y) / metres_per_pixel;
  const int u0 = std::max(0, static_cast<int>(pu - reach)), u1 = std::min(width - 1, static_cast<int>(pu + reach));
  const int v0 = std::max(0, static_cast<int>(pv - reach)), v1 = std::min(height - 1, static_cast<int>(pv + reach));
  for (int v = v0; v <= v1; ++v) {
    for (int u = u0; u <= u1; ++u) {
      const double dx = (u - pu) * metres_per_pixel, dy = (pv - v) * metres_per_pixel;
      const double along = dx * c + dy * s, across = -dx * s + dy * c;
      if (std::abs(along) > 0.5 * length || std::abs(across) > 0.5 * car_width) continue;
      const double shade = along > 0.25 * length ? 0.55 : 1.0;  // darker nose shows the heading
      std::uint8_t* p = rgb + (static_cast<std::size_t>(v) * width + u) * 3;
      p[0] = static_cast<std::uint8_t>((colour & 255) * shade);
      p[1] = static_cast<std::uint8_t>(((colour >> 8) & 255) * shade);
      p[2] = static_cast<std::uint8_t>(((colour >> 16) & 255) * shade);
    }
  }
}

void render_birdseye_with_cars(const TrackScene& scene, double centre_x, double centre_y, double metres_per_pixel,
                               int width, int height, const std::vector<std::array<double, 3>>& cars,
                               std::uint8_t* rgb) {
  render_birdseye(scene, centre_x, centre_y, metres_per_pixel, width, height, rgb);
  const std::uint32_t colours[3] = {pack_rgb(30, 110, 230), pack_rgb(240, 170, 20), pack_rgb(200, 40, 200)};
  for (std::size_t i = 0; i < cars.size(); ++i)
    draw_car_footprint(centre_x, centre_y, metres_per_pixel, width, height, cars[i][0], cars[i][1], cars[i][2],
                       vehicle::kFootprintLength, vehicle::kFootprintWidth, colours[i % 3], rgb);
}

}  // namespace hjspar
