// A bird's-eye view of the scene for people (the env's `rgb_array` render and episode videos).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "hjspar/scene.hpp"

namespace hjspar {

// Renders a north-up (+y up) top view centred on (centre_x, centre_y) at `metres_per_pixel`
// into `rgb` (height x width x 3).
void render_birdseye(const TrackScene& scene, double centre_x, double centre_y, double metres_per_pixel, int width,
                     int height, std::uint8_t* rgb);

// Paints the car's footprint (length x width rectangle centred on (x, y), long axis along psi)
// into a view made by render_birdseye with the same centre and scale; the nose is marked darker.
void draw_car_footprint(double centre_x, double centre_y, double metres_per_pixel, int width, int height, double x,
                        double y, double psi, double length, double car_width, std::uint32_t colour,
                        std::uint8_t* rgb);

// render_birdseye, then the footprint (vehicle.hpp's length and width) of each car given as
// (x, y, psi), in order, coloured blue, orange, magenta, blue, ... so later cars draw on top.
void render_birdseye_with_cars(const TrackScene& scene, double centre_x, double centre_y, double metres_per_pixel,
                               int width, int height, const std::vector<std::array<double, 3>>& cars,
                               std::uint8_t* rgb);

}  // namespace hjspar
