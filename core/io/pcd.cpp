#include "core/io/pcd.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <sstream>
#include <vector>

#include "core/common/files.hpp"
#include "core/io/binary_number.hpp"

namespace segmap::io {
namespace {

struct Field {
  std::string name;
  int size = 0;
  char type = 'F';
  int count = 1;
  size_t offset = 0;  // byte offset inside one binary record
};

std::vector<std::string> split_ws(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> out;
  std::string tok;
  while (in >> tok) out.push_back(tok);
  return out;
}

bool parse_int(const std::string& s, long long* v) {
  const char* e = s.data() + s.size();
  auto [p, ec] = std::from_chars(s.data(), e, *v);
  return ec == std::errc() && p == e;
}

bool parse_double(const char* b, const char* e, double* v) {
  auto [p, ec] = std::from_chars(b, e, *v);
  return ec == std::errc() && p == e;
}

}  // namespace

Result<PointCloud> read_pcd(const std::string& path) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  return parse_pcd(*bytes, path);
}

Result<PointCloud> parse_pcd(const std::string& bytes, const std::string& name) {
  std::vector<Field> fields;
  long long width = -1, height = -1, points = -1;
  std::string data_kind;
  size_t pos = 0;
  int line_no = 0;
  auto err = [&](const std::string& what) { return Error{name + ":" + std::to_string(line_no) + ": " + what}; };

  // Header: one keyword per line, ending with DATA.
  while (data_kind.empty()) {
    if (pos >= bytes.size()) return Error{name + ": header ends before the DATA line"};
    size_t eol = bytes.find('\n', pos);
    if (eol == std::string::npos) eol = bytes.size();
    std::string line = bytes.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    const auto tok = split_ws(line);
    if (tok.empty()) continue;  // whitespace only (found by fuzz_pcd)
    const std::string& key = tok[0];
    const size_t n = tok.size() - 1;
    if (key == "VERSION") continue;
    if (key == "FIELDS") {
      fields.resize(n);
      for (size_t i = 0; i < n; ++i) fields[i].name = tok[i + 1];
    } else if (key == "SIZE" || key == "TYPE" || key == "COUNT") {
      if (n != fields.size())
        return err(key + " lists " + std::to_string(n) + " entries but FIELDS lists " +
                   std::to_string(fields.size()));
      for (size_t i = 0; i < n; ++i) {
        long long v = 0;
        if (key == "TYPE") {
          if (tok[i + 1].size() != 1 || std::string("FIU").find(tok[i + 1][0]) == std::string::npos)
            return err("TYPE '" + tok[i + 1] + "' of field " + fields[i].name + " is not F, I or U");
          fields[i].type = tok[i + 1][0];
        } else if (!parse_int(tok[i + 1], &v) || v <= 0) {
          return err(key + " '" + tok[i + 1] + "' of field " + fields[i].name + " is not a positive integer");
        } else if (key == "SIZE") {
          if (v != 1 && v != 2 && v != 4 && v != 8) return err("SIZE " + tok[i + 1] + " of field " + fields[i].name + " is not 1, 2, 4 or 8");
          fields[i].size = static_cast<int>(v);
        } else {
          if (v > 4096) return err("COUNT " + tok[i + 1] + " of field " + fields[i].name + " is implausibly large");
          fields[i].count = static_cast<int>(v);
        }
      }
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      long long v = 0;
      if (n != 1 || !parse_int(tok[1], &v) || v < 0) return err(key + " needs one non-negative integer");
      (key == "WIDTH" ? width : key == "HEIGHT" ? height : points) = v;
    } else if (key == "VIEWPOINT") {
      continue;  // sensor origin; our clouds are given in the sensor frame
    } else if (key == "DATA") {
      if (n != 1) return err("DATA needs one of ascii, binary");
      data_kind = tok[1];
    } else {
      return err("unknown header keyword '" + key + "'");
    }
  }

  if (fields.empty()) return err("no FIELDS line before DATA");
  for (const auto& f : fields)
    if (f.size == 0) return err("field " + f.name + " has no SIZE");
  if (width < 0 || height < 0) return err("WIDTH and HEIGHT are required");
  long long area = 0;
  if (__builtin_mul_overflow(width, height, &area))  // found by fuzz_pcd: the product overflowed
    return err("WIDTH*HEIGHT = " + std::to_string(width) + "*" + std::to_string(height) + " is too large");
  if (points < 0) points = area;
  if (area != points) return err("WIDTH*HEIGHT = " + std::to_string(area) + " but POINTS = " + std::to_string(points));

  size_t record = 0;
  for (auto& f : fields) { f.offset = record; record += static_cast<size_t>(f.size) * f.count; }
  int ix = -1, iy = -1, iz = -1, ii = -1;
  for (int i = 0; i < static_cast<int>(fields.size()); ++i) {
    if (fields[i].name == "x") ix = i;
    else if (fields[i].name == "y") iy = i;
    else if (fields[i].name == "z") iz = i;
    else if (fields[i].name == "intensity" || fields[i].name == "i") ii = i;
  }
  if (ix < 0 || iy < 0 || iz < 0) return err("FIELDS must include x, y and z");

  PointCloud cloud;
  // Never more than the data can hold (a point takes at least one byte per
  // field even in ASCII): a header cannot make us allocate (found by fuzz_pcd).
  const size_t remaining = bytes.size() > pos ? bytes.size() - pos : 0;
  cloud.reserve(std::min(static_cast<size_t>(points), remaining / std::max<size_t>(1, fields.size())));
  // `where` is a byte offset (binary) or a line number (ascii), formatted only on error.
  auto add = [&](double x, double y, double z, double in, const char* unit, size_t where) -> Status {
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z))
      return Error{name + ": non-finite point " + std::to_string(cloud.size()) + " at " + unit + " " +
                   std::to_string(where)};
    cloud.push_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z),
                    static_cast<float>(in));
    return Status::Ok();
  };

  if (data_kind == "binary") {
    const size_t need = record * static_cast<size_t>(points);
    const size_t have = pos <= bytes.size() ? bytes.size() - pos : 0;
    if (have < need)
      return Error{name + ": truncated: header promises " + std::to_string(points) + " points of " +
                   std::to_string(record) + " bytes (" + std::to_string(need) + " bytes from offset " +
                   std::to_string(pos) + ") but the file ends at offset " + std::to_string(bytes.size()) +
                   " (record " + std::to_string(have / record) + " is incomplete)"};
    if (have > need)
      return Error{name + ": header says POINTS " + std::to_string(points) + " (" + std::to_string(need) +
                   " bytes of data) but " + std::to_string(have) + " bytes follow offset " + std::to_string(pos)};
    for (long long k = 0; k < points; ++k) {
      const char* r = bytes.data() + pos + record * static_cast<size_t>(k);
      const auto value = [&](int i) { return load_number(r + fields[i].offset, fields[i].type, fields[i].size); };
      const double in = ii >= 0 ? value(ii) : 0.0;
      auto s = add(value(ix), value(iy), value(iz), in,
                   "offset", pos + record * static_cast<size_t>(k));
      if (!s) return Error{s.error()};
    }
    return cloud;
  }
  if (data_kind == "ascii") {
    size_t values_per_point = 0;
    std::vector<size_t> first_value(fields.size());
    for (size_t i = 0; i < fields.size(); ++i) { first_value[i] = values_per_point; values_per_point += fields[i].count; }
    std::vector<double> v(values_per_point);
    long long k = 0;
    while (pos < bytes.size() || k < points) {
      if (pos >= bytes.size())
        return Error{name + ": truncated: header promises " + std::to_string(points) + " points but the data has " +
                     std::to_string(k)};
      size_t eol = bytes.find('\n', pos);
      if (eol == std::string::npos) eol = bytes.size();
      const char* b = bytes.data() + pos;
      const char* e = bytes.data() + eol;
      pos = eol + 1;
      ++line_no;
      if (e > b && e[-1] == '\r') --e;
      size_t got = 0;
      bool blank = true;
      while (b < e) {
        while (b < e && (*b == ' ' || *b == '\t')) ++b;
        if (b == e) break;
        blank = false;
        const char* t = b;
        while (t < e && *t != ' ' && *t != '\t') ++t;
        if (got >= values_per_point) return err("more than " + std::to_string(values_per_point) + " values");
        // "nan" and "inf" parse as numbers here and are rejected below as non-finite.
        if (!parse_double(b, t, &v[got])) return err("'" + std::string(b, t) + "' is not a number");
        ++got;
        b = t;
      }
      if (blank) continue;
      if (k >= points) return err("data has more points than the header's POINTS " + std::to_string(points));
      if (got != values_per_point)
        return err(std::to_string(got) + " values where the header declares " + std::to_string(values_per_point));
      auto s = add(v[first_value[ix]], v[first_value[iy]], v[first_value[iz]], ii >= 0 ? v[first_value[ii]] : 0.0,
                   "line", static_cast<size_t>(line_no));
      if (!s) return Error{s.error()};
      ++k;
    }
    return cloud;
  }
  if (data_kind == "binary_compressed")
    return err("DATA binary_compressed is not supported; convert with pcl_convert_pcd_ascii_binary to binary");
  return err("unknown DATA kind '" + data_kind + "'");
}

}  // namespace segmap::io
