#pragma once
// Sensor descriptions for the simulator: the built-in LiDARs by name and
// description files (TOML) for any other spinning sensor.
//
//   [sensor]
//   name = "VLP-16"
//   beams = 16                 # uniform elevations: beams from the top one to the bottom one...
//   elevation_max_deg = 15.0
//   elevation_min_deg = -15.0
//   # elevations_deg = [...]   # ...or every beam's elevation (one of the two)
//   azimuth_steps = 1800       # columns per turn
//   rate_hz = 10               # turns (scans) per second
//   min_range_m = 0.5
//   max_range_m = 100.0
//   range_noise_m = 0.03       # Gaussian, one sigma
//   dropout = 0.03             # fraction of rays with no return
//   mount_height_m = 1.73      # above the ground
//
// Keys left out keep the HDL-64E's values (LidarParams' defaults); unknown
// keys and values out of range are refused with file:line: sensor.key.
#include <string>
#include <vector>

#include "core/common/result.hpp"
#include "tools/sim/lidar.hpp"

namespace segmap::sim {

// "hdl64e", "hdl32e", "vlp16", "os1-64", "os1-128".
const std::vector<std::string>& builtin_sensor_names();
// A built-in sensor's name (case and '-' ignored: "HDL-32E" = "hdl32e"), else a description file.
Result<LidarParams> load_sensor(const std::string& name_or_file);
Result<LidarParams> parse_sensor(const std::string& toml_text, const std::string& file);
// The built-in description of `name` as TOML (what `segmap sim --sensor` reads for it).
std::string builtin_sensor_toml(const std::string& name);

}  // namespace segmap::sim
