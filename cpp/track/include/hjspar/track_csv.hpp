// Reading the TUM racetrack-database CSV: `x_m, y_m, w_tr_right_m, w_tr_left_m` rows, '#' comment
// (header) lines, blank lines ignored. Only the syntax is checked here; Track checks the geometry.
#pragma once

#include <string>
#include <vector>

#include "hjspar/track.hpp"

namespace hjspar {

struct TrackRows {
  std::vector<TrackPoint> points;
  std::vector<int> lines;  // 1-based line number of each point in the source
};

// Parses CSV text; `source` names it in errors ("path:line: reason"). Throws TrackError.
TrackRows parse_track_csv(const std::string& text, const std::string& source);
// Reads and parses a file. Throws TrackError when it cannot be read.
TrackRows read_track_csv(const std::string& path);

}  // namespace hjspar
