#pragma once
// Every configuration key in one table: section, name, type and range, its
// meaning, whether a running daemon applies it on SIGHUP, and where it lives
// in a Config (its default is that field of a default Config). parse_config
// binds a TOML file through it, the daemon's reload copies the live keys
// through it, and docs/configuration.md is made from it
// (`segmap config-reference`).
#include <string>
#include <vector>

#include "core/config/config.hpp"

namespace segmap {

struct ConfigKey {
  enum class Type { kNumber, kInteger, kBoolean, kString, kChoice, kIntegers };
  std::string section, key;  // "filter", "decimate"
  Type type = Type::kNumber;
  double lo = 0, hi = 0;             // kNumber, kInteger, kIntegers: the accepted range
  std::vector<std::string> choices;  // kChoice: the values, in the order of the field's enum
  std::string doc;
  bool live = false;                 // applied by SIGHUP while running
  // The field (the one of its type): a pointer to it in a Config, or for a
  // choice the index of its value and the setter of an index.
  double* (*number)(Config&) = nullptr;
  int* (*integer)(Config&) = nullptr;
  bool* (*boolean)(Config&) = nullptr;
  std::string* (*string)(Config&) = nullptr;
  std::vector<int>* (*integers)(Config&) = nullptr;
  int (*get_choice)(const Config&) = nullptr;
  void (*set_choice)(Config&, int) = nullptr;

  std::string name() const { return section + "." + key; }
};

// In the order of docs/configuration.md: sections in data-flow order.
const std::vector<ConfigKey>& config_schema();
// "section.key" -> its entry; null when there is none.
const ConfigKey* find_config_key(const std::string& section_key);
// The value of `k` in `c` as TOML writes it ("0.1", "true", "\"cnn\"", "[0, 1]").
std::string config_value_text(const ConfigKey& k, const Config& c);
// Copies the value of `k` from one Config to another.
void copy_config_value(const ConfigKey& k, const Config& from, Config* to);
// docs/configuration.md: every key with its default, range, meaning and whether it is live.
std::string config_reference_markdown();

}  // namespace segmap
