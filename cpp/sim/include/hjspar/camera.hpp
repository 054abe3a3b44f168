// The car's front RGB camera (L2R's: 2.1 m ahead of the reference point, 0.7 m high, no pitch,
// 90 deg horizontal field of view, 192 x 144 by default).
//
// Rendering projects the ground plane: every pixel below the horizon sees one ground point, whose
// offset in the car's frame is fixed, so it is precomputed; a frame then costs one TrackScene
// lookup per ground pixel (2 or 4 on rows seen at a grazing angle, averaged over the pixel's
// depth footprint so that thin lines along the road do not break up). Walls are vertical surfaces: each image column is a
// vertical plane through the camera (no pitch or roll), so one sphere-traced ray per column
// finds the wall distance, and the rows between the wall's foot and top are wall. Distance haze
// blends everything towards the horizon colour; sky is an overcast gradient.
#pragma once

#include <cstdint>
#include <vector>

#include "hjspar/scene.hpp"

namespace hjspar {

struct CameraOptions {
  int width = 192;
  int height = 144;
  double fov_deg = 90.0;        // horizontal
  double forward = 2.1;         // m ahead of the car's reference point
  double mount_height = 0.7;    // m above the ground
  double max_distance = 150.0;  // m: ground and walls beyond this are haze
  double haze_distance = 120.0; // m: haze reaches 63% at this distance
  // Ground rows beyond this forward distance average 2 samples over their depth footprint (4
  // beyond 2.5 times it), so edge lines seen at a grazing angle stay continuous (+inf: one
  // sample per pixel).
  double antialias_distance = 4.0;

  void validate() const;  // throws std::invalid_argument naming the field
};

class Camera {
 public:
  explicit Camera(const CameraOptions& options = {});

  const CameraOptions& options() const { return options_; }

  // Renders the view from a car at (x, y) with heading psi into `rgb` (height x width x 3, row
  // major, uint8) and, when `segmentation` is not null, the Material of each pixel into it
  // (height x width). Deterministic; no allocation.
  void render(const TrackScene& scene, double x, double y, double psi, std::uint8_t* rgb,
              std::uint8_t* segmentation = nullptr) const;

 private:
  struct Column {
    double lateral_slope;  // left per metre forward
    double norm;           // |(1, lateral_slope)|
  };
  // Distance (m) along the column's horizontal direction to the first wall cell, or +inf.
  double trace_wall(const TrackScene::View& view, double res, double px, double py, double dx, double dy,
                    std::uint8_t* code) const;
  std::uint8_t haze_level(double distance) const;

  static constexpr int kHazeLevels = 32;
  CameraOptions options_;
  double focal_ = 0, centre_row_ = 0;
  int first_ground_row_ = 0;
  std::vector<Column> columns_;
  std::vector<double> row_forward_;    // per ground row: forward distance of its ground points
  std::vector<std::uint8_t> haze_;     // per ground pixel: haze level of its ground point
  std::vector<std::uint32_t> palette_;                     // kHazeLevels x 256 packed RGB
  std::vector<std::uint32_t> sky_;                         // per row
  std::uint32_t haze_colour_ = 0;
};

// Packs and unpacks the RGB of the palettes (R in the low byte).
inline std::uint32_t pack_rgb(int r, int g, int b) {
  return static_cast<std::uint32_t>(r) | (static_cast<std::uint32_t>(g) << 8) | (static_cast<std::uint32_t>(b) << 16);
}

// The base colour of a material code (no haze): shared by the camera and the bird's-eye view.
std::uint32_t material_colour(std::uint8_t code);

}  // namespace hjspar
