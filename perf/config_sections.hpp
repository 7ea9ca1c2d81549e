#pragma once
// The benchmarks' configurations written as TOML, section by section: the
// descriptor's ("eigen", "fp32", "int8", the CNN ones with "xK" for
// description.turns = K) and what a run adds ("section.key = value" lines).
#include <map>
#include <string>
#include <vector>

namespace segmap::perf {

using Sections = std::map<std::string, std::vector<std::string>>;

inline void add_descriptor(const std::string& d, const std::string& model, Sections* s) {
  if (d == "eigen") return;
  const size_t x = d.find('x');
  auto& lines = (*s)["description"];
  lines.push_back("descriptor = \"cnn\"");
  lines.push_back("model = \"" + model + "\"");
  lines.push_back(std::string("int8 = ") + (d.substr(0, x) == "int8" ? "true" : "false"));
  lines.push_back("turns = " + (x == std::string::npos ? std::string("1") : d.substr(x + 1)));
}

// --set's "section.key=value": "" when it is one, else why not.
inline std::string check_set(const std::string& kv) {
  return kv.find('.') < kv.find('=') && kv.find('=') != std::string::npos ? std::string{}
                                                                          : "expects section.key=value, not '" + kv + "'";
}
inline void add_set(const std::string& kv, Sections* s) {
  const size_t dot = kv.find('.'), eq = kv.find('=');
  (*s)[kv.substr(0, dot)].push_back(kv.substr(dot + 1, eq - dot - 1) + " = " + kv.substr(eq + 1));
}

inline std::string to_toml(const Sections& s) {
  std::string out;
  for (const auto& [name, lines] : s) {
    out += "[" + name + "]\n";
    for (const auto& l : lines) out += l + "\n";
  }
  return out;
}

}  // namespace segmap::perf
