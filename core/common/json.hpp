#pragma once
// The JSON the tools, benchmarks and the daemon write: keys and values
// appended in order, in the call style of a streaming writer, into an
// nlohmann-json document (nlohmann::ordered_json: insertion order kept) that
// str() prints. nlohmann does the escaping, UTF-8 and number formatting.
// Reals are rounded to 6 significant digits (the figures' precision, and
// files that stay readable); non-finite ones are null.
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

namespace segmap {

class JsonWriter {
 public:
  JsonWriter();
  ~JsonWriter();
  JsonWriter(JsonWriter&&) noexcept;
  JsonWriter& operator=(JsonWriter&&) noexcept;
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
  // The document as compact JSON; invalid UTF-8 in strings is replaced (U+FFFD), never thrown.
  const std::string& str() const;

 private:
  struct Document;
  std::unique_ptr<Document> doc_;
};

}  // namespace segmap
