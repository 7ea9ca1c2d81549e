#include "core/common/json.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <nlohmann/json.hpp>

namespace segmap {

struct JsonWriter::Document {
  nlohmann::ordered_json root;
  std::vector<nlohmann::ordered_json*> open;  // the containers being filled, innermost last
  std::string key;                            // the key the next value goes under
  bool has_key = false;
  mutable std::string text;

  // Where the next value goes: the root, after a key into the open object, or appended to the open array.
  nlohmann::ordered_json& place(nlohmann::ordered_json v) {
    if (open.empty()) return root = std::move(v);
    nlohmann::ordered_json& c = *open.back();
    if (c.is_object()) {
      has_key = false;
      return c[key] = std::move(v);
    }
    c.push_back(std::move(v));
    return c.back();
  }
};

JsonWriter::JsonWriter() : doc_(std::make_unique<Document>()) {}
JsonWriter::~JsonWriter() = default;
JsonWriter::JsonWriter(JsonWriter&&) noexcept = default;
JsonWriter& JsonWriter::operator=(JsonWriter&&) noexcept = default;

JsonWriter& JsonWriter::begin_object() {
  doc_->open.push_back(&doc_->place(nlohmann::ordered_json::object()));
  return *this;
}
JsonWriter& JsonWriter::end_object() { doc_->open.pop_back(); return *this; }
JsonWriter& JsonWriter::begin_array() {
  doc_->open.push_back(&doc_->place(nlohmann::ordered_json::array()));
  return *this;
}
JsonWriter& JsonWriter::end_array() { doc_->open.pop_back(); return *this; }

JsonWriter& JsonWriter::key(std::string_view k) {
  doc_->key.assign(k);
  doc_->has_key = true;
  return *this;
}

JsonWriter& JsonWriter::value(double v) {
  if (!std::isfinite(v)) { doc_->place(nullptr); return *this; }
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  doc_->place(std::strtod(buf, nullptr));
  return *this;
}
JsonWriter& JsonWriter::value(int64_t v) { doc_->place(v); return *this; }
JsonWriter& JsonWriter::value(uint64_t v) { doc_->place(v); return *this; }
JsonWriter& JsonWriter::value(bool v) { doc_->place(v); return *this; }
JsonWriter& JsonWriter::value(std::string_view v) { doc_->place(std::string(v)); return *this; }

const std::string& JsonWriter::str() const {
  doc_->text = doc_->root.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace);
  return doc_->text;
}

}  // namespace segmap
