// The track's scenery as a top-down raster, built once per track and shared by every camera.
//
// Each cell of a regular grid over the track's bounding box holds a material code
// (material << 5 | shade, the shade a deterministic texture value) and the clearance to the
// nearest wall in cells, so the camera can render a frame with one table lookup per ground pixel
// and march its column rays to the walls by sphere tracing. Cells are stored in 32 x 32 tiles;
// tiles away from the track are not stored (they read as wall interior).
//
// What the scene shows, in the track's frame (s along the centreline, lateral offset l):
//   asphalt inside the edges; a white line along each edge; red-white curbs just outside the
//   edge on the inside of corners; grass run-off; a wall `runoff` metres beyond each edge;
//   a chequered start line at s = 0.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "hjspar/track.hpp"

namespace hjspar {

enum class Material : std::uint8_t {
  kAsphalt = 0,
  kEdgeLine = 1,
  kCurbRed = 2,
  kCurbWhite = 3,
  kGrass = 4,
  kWall = 5,
  kStartLine = 6,
  kSky = 7,
};
constexpr int kMaterialCount = 8;
constexpr int kShadeBits = 5;  // 32 shades per material

struct SceneOptions {
  double resolution = 0.2;           // m per cell
  double edge_line_width = 0.45;     // m, white line just inside each edge
  double curb_width = 1.2;           // m, outside the edge
  double curb_min_curvature = 1.0 / 200.0;  // 1/m of the centreline (smoothed) for a curb
  double curb_stripe_length = 1.5;   // m along the track per red or white block
  double runoff = 12.0;              // m from the edge to the wall
  double wall_height = 2.0;          // m
  double margin = 4.0;               // m of raster beyond the walls

  void validate() const;  // throws std::invalid_argument naming the field
};

class TrackScene {
 public:
  static constexpr int kTileBits = 5;
  static constexpr int kTile = 1 << kTileBits;

  TrackScene(const Track& track, const SceneOptions& options = {});

  static std::size_t cell_offset(std::int32_t tile, int ix, int iy) {
    return (static_cast<std::size_t>(tile) << (2 * kTileBits)) + ((iy & (kTile - 1)) << kTileBits) + (ix & (kTile - 1));
  }

  const SceneOptions& options() const { return options_; }
  double origin_x() const { return x0_; }
  double origin_y() const { return y0_; }
  int cells_x() const { return nx_; }
  int cells_y() const { return ny_; }
  std::size_t stored_cells() const { return codes_.size(); }

  // Material code of the cell (ix, iy); outside the raster or off the stored tiles: wall.
  std::uint8_t code(int ix, int iy) const {
    const std::int32_t t = tile_of(ix, iy);
    return t < 0 ? kSolidCode : codes_[cell_offset(t, ix, iy)];
  }
  // Clearance to the nearest wall cell, in cells (0 on a wall, capped at 255).
  std::uint8_t clearance(int ix, int iy) const {
    const std::int32_t t = tile_of(ix, iy);
    return t < 0 ? 0 : clearance_[cell_offset(t, ix, iy)];
  }
  // The code at a world point.
  std::uint8_t code_at(double x, double y) const;

  // Raw read-only access for tight loops (the camera): plain pointers the compiler can keep in
  // registers while it writes pixels.
  struct View {
    const std::int32_t* tiles;
    const std::uint8_t* codes;
    const std::uint8_t* clearance;
    int nx, ny, tiles_x;
    std::int32_t tile_of(int ix, int iy) const {
      if (static_cast<unsigned>(ix) >= static_cast<unsigned>(nx) || static_cast<unsigned>(iy) >= static_cast<unsigned>(ny))
        return -1;
      return tiles[(iy >> kTileBits) * tiles_x + (ix >> kTileBits)];
    }
    std::uint8_t code(int ix, int iy) const {
      const std::int32_t t = tile_of(ix, iy);
      return t < 0 ? kSolidCode : codes[cell_offset(t, ix, iy)];
    }
    std::uint8_t clear(int ix, int iy) const {
      const std::int32_t t = tile_of(ix, iy);
      return t < 0 ? 0 : clearance[cell_offset(t, ix, iy)];
    }
  };
  View view() const { return {tiles_.data(), codes_.data(), clearance_.data(), nx_, ny_, tiles_x_}; }

  static Material material_of(std::uint8_t code) { return static_cast<Material>(code >> kShadeBits); }
  static constexpr std::uint8_t kSolidCode = static_cast<std::uint8_t>(Material::kWall) << kShadeBits;

 private:
  std::int32_t tile_of(int ix, int iy) const {
    if (ix < 0 || iy < 0 || ix >= nx_ || iy >= ny_) return -1;
    return tiles_[(iy >> kTileBits) * tiles_x_ + (ix >> kTileBits)];
  }
  void rasterise(const Track& track);
  void compute_clearance();

  SceneOptions options_;
  double x0_ = 0, y0_ = 0;
  int nx_ = 0, ny_ = 0, tiles_x_ = 0, tiles_y_ = 0;
  std::vector<std::int32_t> tiles_;      // tile index per tile slot, -1 where not stored
  std::vector<std::uint8_t> codes_;      // kTile * kTile per stored tile
  std::vector<std::uint8_t> clearance_;  // same layout
};

}  // namespace hjspar
