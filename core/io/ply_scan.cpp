#include "core/io/ply_scan.hpp"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <optional>
#include <sstream>

#include "core/common/files.hpp"
#include "core/io/binary_number.hpp"

namespace segmap::io {
namespace {

enum class Format { kAscii, kLittle, kBig };

struct Property {
  std::string name;
  int size = 0;  // bytes in a binary body
  char kind = 'F';  // load_number's: 'F' floating, 'I' signed, 'U' unsigned
  bool list = false;
};

struct Element {
  std::string name;
  size_t count = 0;
  std::vector<Property> properties;
};

// PLY's type names, old and new spellings.
bool scalar_type(const std::string& t, Property* p) {
  static const struct { const char* name; int size; char kind; } types[] = {
      {"char", 1, 'I'},   {"int8", 1, 'I'},    {"uchar", 1, 'U'},  {"uint8", 1, 'U'},   {"short", 2, 'I'},
      {"int16", 2, 'I'},  {"ushort", 2, 'U'},  {"uint16", 2, 'U'}, {"int", 4, 'I'},     {"int32", 4, 'I'},
      {"uint", 4, 'U'},   {"uint32", 4, 'U'},  {"float", 4, 'F'},  {"float32", 4, 'F'}, {"double", 8, 'F'},
      {"float64", 8, 'F'}};
  for (const auto& ty : types)
    if (t == ty.name) {
      p->size = ty.size;
      p->kind = ty.kind;
      return true;
    }
  return false;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

}  // namespace

Result<PointCloud> parse_ply_scan(const std::string& bytes, const std::string& name) {
  if (bytes.rfind("ply\n", 0) != 0 && bytes.rfind("ply\r\n", 0) != 0) return Error{name + ": not a PLY file (no 'ply' at offset 0)"};
  const size_t end_tag = bytes.find("end_header");
  if (end_tag == std::string::npos) return Error{name + ": PLY header without end_header"};
  const size_t line_end = bytes.find('\n', end_tag);
  if (line_end == std::string::npos) return Error{name + ": PLY header ends without a newline after end_header"};
  const size_t body = line_end + 1;
  std::istringstream header(bytes.substr(0, end_tag));
  std::string line;
  std::optional<Format> format;
  std::vector<Element> elements;
  int line_no = 0;
  while (std::getline(header, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream l(line);
    std::string word;
    l >> word;
    const std::string where = name + ": header line " + std::to_string(line_no);
    if (word == "format") {
      std::string f, version;
      l >> f >> version;
      if (f == "ascii") format = Format::kAscii;
      else if (f == "binary_little_endian") format = Format::kLittle;
      else if (f == "binary_big_endian") format = Format::kBig;
      else return Error{where + ": unknown format '" + f + "'"};
    } else if (word == "element") {
      Element e;
      std::string count;
      l >> e.name >> count;
      auto [q, ec] = std::from_chars(count.data(), count.data() + count.size(), e.count);
      if (ec != std::errc() || q != count.data() + count.size() || count.empty())
        return Error{where + ": element count '" + count + "' is not a number"};
      elements.push_back(std::move(e));
    } else if (word == "property") {
      if (elements.empty()) return Error{where + ": property before any element"};
      Property p;
      std::string type;
      l >> type;
      if (type == "list") {
        std::string count_type, item_type;
        l >> count_type >> item_type >> p.name;
        p.list = true;
      } else {
        if (!scalar_type(type, &p)) return Error{where + ": unknown property type '" + type + "'"};
        l >> p.name;
      }
      elements.back().properties.push_back(p);
    }
    // ply, comment, obj_info: nothing to keep
  }
  if (!format) return Error{name + ": PLY header without a format line"};
  // The vertices must come first: what precedes them cannot be skipped without
  // reading it, and point clouds have nothing before them.
  if (elements.empty() || elements.front().name != "vertex")
    return Error{name + ": the first PLY element is not 'vertex'"};
  const Element& v = elements.front();
  int ix = -1, iy = -1, iz = -1, ii = -1;
  size_t record = 0;
  std::vector<size_t> offset;
  for (size_t k = 0; k < v.properties.size(); ++k) {
    const Property& p = v.properties[k];
    if (p.list) return Error{name + ": vertex property '" + p.name + "' is a list (not a point cloud)"};
    offset.push_back(record);
    record += static_cast<size_t>(p.size);
    const std::string n = lower(p.name);
    if (n == "x") ix = static_cast<int>(k);
    if (n == "y") iy = static_cast<int>(k);
    if (n == "z") iz = static_cast<int>(k);
    if (ii < 0 && (n == "intensity" || n == "scalar_intensity" || n == "reflectance")) ii = static_cast<int>(k);
  }
  if (ix < 0 || iy < 0 || iz < 0) return Error{name + ": the vertex element has no x, y and z"};
  PointCloud cloud;
  if (*format == Format::kAscii) {
    std::istringstream in(bytes.substr(body));
    cloud.reserve(std::min<size_t>(v.count, bytes.size() / 6));
    std::vector<double> values(v.properties.size());
    for (size_t i = 0; i < v.count; ++i) {
      std::string row;
      if (!std::getline(in, row))
        return Error{name + ": vertex " + std::to_string(i) + " of " + std::to_string(v.count) + " missing (the body ends)"};
      std::istringstream r(row);
      for (size_t k = 0; k < values.size(); ++k) {
        std::string tok;
        r >> tok;
        if (tok.empty())
          return Error{name + ": vertex " + std::to_string(i) + " of " + std::to_string(v.count) +
                       ": the row ends before property '" + v.properties[k].name + "'"};
        const char* a = tok.data();
        auto [q, ec] = std::from_chars(a, a + tok.size(), values[k]);
        if (tok == "nan" || tok == "NaN" || tok == "-nan") values[k] = NAN;
        else if (ec != std::errc() || q != a + tok.size())
          return Error{name + ": vertex " + std::to_string(i) + ", property '" + v.properties[k].name + "': '" + tok +
                       "' is not a number"};
      }
      const float x = static_cast<float>(values[static_cast<size_t>(ix)]), y = static_cast<float>(values[static_cast<size_t>(iy)]),
                  z = static_cast<float>(values[static_cast<size_t>(iz)]);
      if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z))
        return Error{name + ": non-finite point at vertex " + std::to_string(i)};
      cloud.push_back(x, y, z, ii < 0 ? 0.f : static_cast<float>(values[static_cast<size_t>(ii)]));
    }
    return cloud;
  }
  // The count is checked by division first: a huge one would wrap the product.
  const size_t available = bytes.size() - body;
  if (record == 0 || v.count > available / record)
    return Error{name + ": header declares " + std::to_string(v.count) + " vertices of " + std::to_string(record) +
                 " bytes from offset " + std::to_string(body) + ", but the file ends at offset " +
                 std::to_string(bytes.size()) + " (truncated)"};
  const bool swap = (*format == Format::kBig) != (std::endian::native == std::endian::big);
  cloud.reserve(v.count);
  const char* base = bytes.data() + body;
  const auto& P = v.properties;
  for (size_t i = 0; i < v.count; ++i) {
    const char* r = base + i * record;
    const auto at = [&](int k) {
      const Property& p = P[static_cast<size_t>(k)];
      return load_number(r + offset[static_cast<size_t>(k)], p.kind, p.size, swap);
    };
    const float x = static_cast<float>(at(ix)), y = static_cast<float>(at(iy)), z = static_cast<float>(at(iz));
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z))
      return Error{name + ": non-finite point at vertex " + std::to_string(i) + " (offset " +
                   std::to_string(body + i * record) + ")"};
    cloud.push_back(x, y, z, ii < 0 ? 0.f : static_cast<float>(at(ii)));
  }
  return cloud;
}

Result<PointCloud> read_ply_scan(const std::string& path) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  return parse_ply_scan(*bytes, path);
}

}  // namespace segmap::io
