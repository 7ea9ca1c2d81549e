#pragma once
// Binding one TOML table to a Params struct, key by key, with every error
// placed as "file:line: section.key: reason" and every key nobody asked for
// reported as unknown. The configuration (config.cpp) and the simulator's
// sensor descriptions (tools/sim/sensor.cpp) share it. Include only from
// .cpp files that link toml++.
#include <toml++/toml.h>

#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace segmap::toml_binding {

inline std::string line_of(const toml::source_region& src) { return std::to_string(src.begin.line); }

// Binds the keys of one TOML table to fields of a Params struct and collects
// errors; whatever it has not bound is an unknown key.
class Section {
 public:
  Section(const std::string& file, const std::string& name, const toml::table* table,
          std::vector<std::string>* errors)
      : file_(file), name_(name), table_(table), errors_(errors) {}

  void number(const char* key, double* out, double lo, double hi) {
    const toml::node* n = take(key);
    if (!n) return;
    if (!n->is_number()) return fail(n, key, "expected a number, got " + type_name(*n));
    const double v = n->is_integer() ? static_cast<double>(n->as_integer()->get()) : n->as_floating_point()->get();
    if (!(v >= lo && v <= hi)) return fail(n, key, range(lo, hi, v));
    *out = v;
  }
  void integer(const char* key, int* out, long long lo, long long hi) {
    const toml::node* n = take(key);
    if (!n) return;
    if (!n->is_integer()) return fail(n, key, "expected an integer, got " + type_name(*n));
    const long long v = n->as_integer()->get();
    if (v < lo || v > hi) return fail(n, key, range(static_cast<double>(lo), static_cast<double>(hi), static_cast<double>(v)));
    *out = static_cast<int>(v);
  }
  void boolean(const char* key, bool* out) {
    const toml::node* n = take(key);
    if (!n) return;
    if (!n->is_boolean()) return fail(n, key, "expected true or false, got " + type_name(*n));
    *out = n->as_boolean()->get();
  }
  void string(const char* key, std::string* out) {
    const toml::node* n = take(key);
    if (!n) return;
    if (!n->is_string()) return fail(n, key, "expected a string, got " + type_name(*n));
    *out = n->as_string()->get();
  }
  // A string that must be one of `choices`; returns the index chosen, or -1 if absent/bad.
  int choice(const char* key, const std::vector<std::string>& choices) {
    const toml::node* n = take(key);
    if (!n) return -1;
    if (!n->is_string()) return fail(n, key, "expected a string, got " + type_name(*n)), -1;
    const std::string v = n->as_string()->get();
    for (size_t i = 0; i < choices.size(); ++i)
      if (choices[i] == v) return static_cast<int>(i);
    std::string all;
    for (const auto& c : choices) all += (all.empty() ? "" : ", ") + ("\"" + c + "\"");
    fail(n, key, "\"" + v + "\" is not one of " + all);
    return -1;
  }
  void integers(const char* key, std::vector<int>* out, long long lo, long long hi) {
    array_of(key, out, static_cast<double>(lo), static_cast<double>(hi), true);
  }
  void numbers(const char* key, std::vector<double>* out, double lo, double hi) { array_of(key, out, lo, hi, false); }
  // Whether the table sets `key` (without binding it).
  bool has(const char* key) const { return table_ && table_->get(key); }
  // Reports keys of the table that no binder asked for.
  void finish() {
    if (!table_) return;
    for (auto&& [k, v] : *table_)
      if (!bound_.count(std::string(k.str())))
        errors_->push_back(file_ + ":" + line_of(k.source()) + ": " + name_ + "." + std::string(k.str()) +
                           ": unknown key");
  }
  // Every key this section's table set, as "section.key" -> its value's text.
  void record(std::map<std::string, std::string>* out, std::map<std::string, std::string>* lines) const {
    if (!table_) return;
    for (auto&& [k, v] : *table_) {
      std::ostringstream text;
      v.visit([&](auto&& x) { text << x; });
      (*out)[name_ + "." + std::string(k.str())] = text.str();
      (*lines)[name_ + "." + std::string(k.str())] = line_of(k.source());
    }
  }
  // A Params::IsValid message ("section.key: reason") placed on that key's line.
  void invalid(const std::string& message) {
    const std::string key = message.substr(0, message.find(':'));
    const std::string leaf = key.substr(key.find('.') + 1);
    const toml::node* n = table_ ? table_->get(leaf) : nullptr;
    const std::string line = n ? line_of(n->source()) : (table_ ? line_of(table_->source()) : "1");
    errors_->push_back(file_ + ":" + line + ": " + message);
  }

 private:
  // An array whose every element is an integer (or any number) in [lo, hi].
  template <typename T>
  void array_of(const char* key, std::vector<T>* out, double lo, double hi, bool integers_only) {
    const toml::node* n = take(key);
    if (!n) return;
    const std::string kind = integers_only ? "integers" : "numbers";
    const toml::array* a = n->as_array();
    if (!a) return fail(n, key, "expected an array of " + kind + ", got " + type_name(*n));
    std::vector<T> v;
    for (const toml::node& e : *a) {
      if (integers_only ? !e.is_integer() : !e.is_number()) return fail(&e, key, "expected an array of " + kind + ", found " + type_name(e));
      const double x = e.is_integer() ? static_cast<double>(e.as_integer()->get()) : e.as_floating_point()->get();
      if (!(x >= lo && x <= hi)) return fail(&e, key, range(lo, hi, x));
      v.push_back(static_cast<T>(x));
    }
    *out = std::move(v);
  }
  const toml::node* take(const char* key) {
    bound_.insert(key);
    return table_ ? table_->get(key) : nullptr;
  }
  void fail(const toml::node* n, const char* key, const std::string& why) {
    errors_->push_back(file_ + ":" + line_of(n->source()) + ": " + name_ + "." + key + ": " + why);
  }
  static std::string type_name(const toml::node& n) {
    std::ostringstream s;
    s << n.type();
    return s.str();
  }
  static std::string range(double lo, double hi, double v) {
    std::ostringstream s;
    s << v << " is outside [" << lo << ", " << hi << "]";
    return s.str();
  }

  std::string file_, name_;
  const toml::table* table_;
  std::vector<std::string>* errors_;
  std::set<std::string> bound_;
};

}  // namespace segmap::toml_binding
