#include "tools/sim/sensor.hpp"

#include <algorithm>
#include <cctype>
#include <map>

#include "core/common/files.hpp"
#include "core/config/toml_section.hpp"

namespace segmap::sim {
namespace {

// Design values from the makers' datasheets (a unit's own calibration differs
// by a fraction of a degree). Ranges are the datasheets' usable ranges.
const std::map<std::string, std::string>& builtins() {
  static const std::map<std::string, std::string> b = {
      {"hdl64e",
       "# Velodyne HDL-64E (KITTI's): two blocks of 32 beams, +2.0..-8.33 deg and -8.83..-24.8 deg.\n"
       "[sensor]\nname = \"HDL-64E\"\nazimuth_steps = 2083\nrate_hz = 10\nmin_range_m = 1.0\nmax_range_m = 120.0\n"
       "range_noise_m = 0.02\ndropout = 0.03\nmount_height_m = 1.73\n"},
      {"hdl32e",
       "# Velodyne HDL-32E: 32 beams from +10.67 to -30.67 deg (1.33 deg apart), ~0.166 deg columns at 10 Hz, 100 m.\n"
       "[sensor]\nname = \"HDL-32E\"\nbeams = 32\nelevation_max_deg = 10.67\nelevation_min_deg = -30.67\n"
       "azimuth_steps = 2170\nrate_hz = 10\nmin_range_m = 1.0\nmax_range_m = 100.0\nrange_noise_m = 0.02\n"
       "dropout = 0.03\nmount_height_m = 1.73\n"},
      {"vlp16",
       "# Velodyne VLP-16 (Puck): 16 beams from +15 to -15 deg (2 deg apart), 0.2 deg columns at 10 Hz, 100 m.\n"
       "[sensor]\nname = \"VLP-16\"\nbeams = 16\nelevation_max_deg = 15.0\nelevation_min_deg = -15.0\n"
       "azimuth_steps = 1800\nrate_hz = 10\nmin_range_m = 0.5\nmax_range_m = 100.0\nrange_noise_m = 0.03\n"
       "dropout = 0.03\nmount_height_m = 1.73\n"},
      {"os1-64",
       "# Ouster OS1-64: 64 beams uniform over 45 deg (+22.5..-22.5), 1024 columns at 10 Hz, 120 m.\n"
       "[sensor]\nname = \"OS1-64\"\nbeams = 64\nelevation_max_deg = 22.5\nelevation_min_deg = -22.5\n"
       "azimuth_steps = 1024\nrate_hz = 10\nmin_range_m = 0.5\nmax_range_m = 120.0\nrange_noise_m = 0.03\n"
       "dropout = 0.03\nmount_height_m = 1.73\n"},
      {"os1-128",
       "# Ouster OS1-128: 128 beams uniform over 45 deg (+22.5..-22.5), 1024 columns at 10 Hz, 120 m.\n"
       "[sensor]\nname = \"OS1-128\"\nbeams = 128\nelevation_max_deg = 22.5\nelevation_min_deg = -22.5\n"
       "azimuth_steps = 1024\nrate_hz = 10\nmin_range_m = 0.5\nmax_range_m = 120.0\nrange_noise_m = 0.03\n"
       "dropout = 0.03\nmount_height_m = 1.73\n"},
  };
  return b;
}

std::string canonical(std::string name) {
  std::string out;
  for (char c : name)
    if (c != '_' && c != ' ') out.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  // "HDL-64E" -> "hdl64e", "OS1-64" -> "os1-64": only the Velodyne names drop the dash.
  if (out.rfind("hdl-", 0) == 0 || out.rfind("vlp-", 0) == 0) out.erase(3, 1);
  return out;
}

std::string join_lines(const std::vector<std::string>& lines) {
  std::string all;
  for (const auto& l : lines) all += (all.empty() ? "" : "\n") + l;
  return all;
}

}  // namespace

const std::vector<std::string>& builtin_sensor_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const auto& [k, text] : builtins()) v.push_back(k);
    return v;
  }();
  return names;
}

std::string builtin_sensor_toml(const std::string& name) {
  const auto it = builtins().find(canonical(name));
  return it == builtins().end() ? std::string{} : it->second;
}

Result<LidarParams> parse_sensor(const std::string& text, const std::string& file) {
  toml::table root;
  try {
    root = toml::parse(text, file);
  } catch (const toml::parse_error& e) {
    return Error{file + ":" + toml_binding::line_of(e.source()) + ": " + std::string(e.description())};
  }
  std::vector<std::string> errors;
  for (auto&& [k, v] : root)
    if (k.str() != "sensor")
      errors.push_back(file + ":" + toml_binding::line_of(k.source()) + ": " + std::string(k.str()) +
                       ": unknown section (a sensor description has [sensor] only)");
  const toml::table* table = root["sensor"].as_table();
  if (!table) errors.push_back(file + ": no [sensor] table");
  if (!table) return Error{join_lines(errors)};
  toml_binding::Section s(file, "sensor", table, &errors);
  LidarParams p;
  s.string("name", &p.name);
  int beams = 0;
  double top = 0, bottom = 0;
  std::vector<double> elevations;
  const bool uniform = s.has("beams") || s.has("elevation_max_deg") || s.has("elevation_min_deg");
  s.integer("beams", &beams, 1, 512);
  s.number("elevation_max_deg", &top, -89.9, 89.9);
  s.number("elevation_min_deg", &bottom, -89.9, 89.9);
  s.numbers("elevations_deg", &elevations, -89.9, 89.9);
  s.integer("azimuth_steps", &p.azimuth_steps, 16, 100000);
  s.number("rate_hz", &p.rate_hz, 1, 100);
  s.number("min_range_m", &p.min_range_m, 0, 1000);
  s.number("max_range_m", &p.max_range_m, 0.1, 1000);
  s.number("range_noise_m", &p.range_noise_m, 0, 1);
  s.number("dropout", &p.dropout, 0, 0.99);
  s.number("mount_height_m", &p.mount_height_m, 0, 10);
  s.finish();
  if (uniform && s.has("elevations_deg"))
    s.invalid("sensor.elevations_deg: give either elevations_deg or beams with elevation_max_deg and elevation_min_deg");
  else if (uniform && !(s.has("beams") && s.has("elevation_max_deg") && s.has("elevation_min_deg")))
    s.invalid("sensor.beams: uniform elevations need beams, elevation_max_deg and elevation_min_deg together");
  else if (uniform && (beams > 1 ? !(top > bottom) : top != bottom))
    s.invalid("sensor.elevation_max_deg: must lie above elevation_min_deg (equal for one beam)");
  if (!errors.empty()) return Error{join_lines(errors)};
  if (uniform) {
    p.elevations_deg.clear();
    for (int b = 0; b < beams; ++b)
      p.elevations_deg.push_back(static_cast<float>(beams == 1 ? top : top - b * (top - bottom) / (beams - 1)));
  } else if (!elevations.empty()) {
    p.elevations_deg.assign(elevations.begin(), elevations.end());
  }
  // Beams top to bottom: the ring order of a real sensor's columns.
  std::sort(p.elevations_deg.begin(), p.elevations_deg.end(), std::greater<float>());
  std::string why;
  if (!p.IsValid(&why)) return Error{file + ": " + why};
  return p;
}

Result<LidarParams> load_sensor(const std::string& name_or_file) {
  if (const std::string text = builtin_sensor_toml(name_or_file); !text.empty())
    return parse_sensor(text, "built-in sensor " + canonical(name_or_file));
  auto text = read_file(name_or_file);
  if (!text) {
    std::string names;
    for (const auto& n : builtin_sensor_names()) names += (names.empty() ? "" : ", ") + n;
    return Error{"sensor '" + name_or_file + "': neither a built-in sensor (" + names + ") nor a readable file: " +
                 text.error()};
  }
  return parse_sensor(*text, name_or_file);
}

}  // namespace segmap::sim
