#pragma once
// A small streaming JSON writer for summaries and benchmark results: keys and
// values are appended in order; commas and escaping are handled here.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace segmap {

class JsonWriter {
 public:
  JsonWriter& begin_object();
  JsonWriter& end_object();
  JsonWriter& begin_array();
  JsonWriter& end_array();
  JsonWriter& key(std::string_view k);
  JsonWriter& value(double v);
  JsonWriter& value(int64_t v);
  JsonWriter& value(uint64_t v);
  JsonWriter& value(int v) { return value(static_cast<int64_t>(v)); }
  JsonWriter& value(bool v);
  JsonWriter& value(std::string_view v);
  JsonWriter& value(const char* v) { return value(std::string_view(v)); }
  template <typename It>
  JsonWriter& array(It begin, It end) {
    begin_array();
    for (; begin != end; ++begin) value(*begin);
    return end_array();
  }
  const std::string& str() const { return out_; }

 private:
  void separate();
  std::string out_;
  std::vector<bool> first_;  // per open container: nothing written yet
  bool after_key_ = false;
};

}  // namespace segmap
