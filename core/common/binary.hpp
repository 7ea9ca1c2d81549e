#pragma once
// Little-endian byte streams for our own file formats: a writer that appends
// plain values, and a reader that checks every read against the end and says
// at which offset a file stops making sense.
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>

namespace segmap {

class ByteWriter {
 public:
  template <typename T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    out_.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  void put_bytes(const void* p, size_t n) { out_.append(static_cast<const char*>(p), n); }
  std::string& str() { return out_; }

 private:
  std::string out_;
};

class ByteReader {
 public:
  ByteReader(const std::string& bytes, size_t end, std::string name) : b_(bytes), end_(end), name_(std::move(name)) {}
  template <typename T>
  bool get(T* v, const char* what) {
    static_assert(std::is_trivially_copyable_v<T>);
    if (pos_ + sizeof(T) > end_) return fail(what);
    std::memcpy(v, b_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  bool get_bytes(void* p, size_t n, const char* what) {
    if (n > end_ - pos_) return fail(what);
    if (n > 0) std::memcpy(p, b_.data() + pos_, n);  // an empty vector's data() may be null (fuzz_map)
    pos_ += n;
    return true;
  }
  bool skip(size_t n, const char* what) {
    if (n > end_ - pos_) return fail(what);
    pos_ += n;
    return true;
  }
  // A count that must fit the remaining bytes at `min_item_bytes` each.
  bool get_count(uint32_t* n, size_t min_item_bytes, const char* what) {
    if (!get(n, what)) return false;
    if (static_cast<size_t>(*n) * min_item_bytes > end_ - pos_) return fail(what);
    return true;
  }
  size_t offset() const { return pos_; }
  const std::string& error() const { return error_; }
  bool fail(const std::string& what) {
    if (error_.empty()) error_ = name_ + ": corrupt or truncated at offset " + std::to_string(pos_) + " (" + what + ")";
    return false;
  }

 private:
  const std::string& b_;
  size_t end_;
  std::string name_;
  size_t pos_ = 0;
  std::string error_;
};

}  // namespace segmap
