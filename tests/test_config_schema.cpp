// The configuration schema (core/config/schema.hpp): every key parses into
// its field and is refused out of range or of the wrong type, naming file,
// line and key; the live keys are what SIGHUP applies; docs/configuration.md
// is the schema's.
#include "core/common/files.hpp"
#include "core/config/schema.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

using ::testing::HasSubstr;
using Type = ConfigKey::Type;

// A value of `k` other than the default and inside its range, as TOML.
std::string other_value(const ConfigKey& k, const Config& defaults) {
  Config& d = const_cast<Config&>(defaults);
  switch (k.type) {
    case Type::kNumber: {
      const double v = *k.number(d);
      const double x = v + 0.5 * (std::min(k.hi, v + 1.0) - v);  // between the default and the top of the range
      return x == v ? std::to_string(0.5 * (k.lo + v)) : std::to_string(x);
    }
    case Type::kInteger: {
      const int v = *k.integer(d);
      return std::to_string(v + 1 <= k.hi ? v + 1 : v - 1);
    }
    case Type::kBoolean: return *k.boolean(d) ? "false" : "true";
    case Type::kString: return "\"changed/" + k.key + "\"";
    case Type::kChoice: return "\"" + k.choices[static_cast<size_t>(k.get_choice(defaults) + 1) % k.choices.size()] + "\"";
    case Type::kIntegers: return "[" + std::to_string(static_cast<int>(k.lo)) + ", " + std::to_string(static_cast<int>(k.lo) + 1) + "]";
  }
  return "";
}

// Keys whose change another key must accompany to be valid.
std::string companions(const ConfigKey& k) {
  if (k.name() == "description.descriptor") return "model = \"m.segmapnn\"\n";
  return "";
}

TEST(ConfigSchema, EveryKeyParsesIntoItsFieldAndNothingElse) {
  const Config defaults;
  ASSERT_GT(config_schema().size(), 60u);
  for (const ConfigKey& k : config_schema()) {
    const std::string toml = "[" + k.section + "]\n" + k.key + " = " + other_value(k, defaults) + "\n" + companions(k);
    auto c = parse_config(toml, "one.toml");
    ASSERT_TRUE(c.ok()) << k.name() << ": " << c.error() << "\n" << toml;
    EXPECT_NE(config_value_text(k, *c), config_value_text(k, defaults)) << k.name() << " did not reach its field";
    EXPECT_EQ(c->set_keys.count(k.name()), 1u) << k.name();
    // Every other key keeps its default (no two keys share a field).
    for (const ConfigKey& o : config_schema()) {
      if (o.name() == k.name() || !companions(k).empty()) continue;
      EXPECT_EQ(config_value_text(o, *c), config_value_text(o, defaults)) << "setting " << k.name() << " moved " << o.name();
    }
    // copy_config_value carries it over.
    Config copy;
    copy_config_value(k, *c, &copy);
    EXPECT_EQ(config_value_text(k, copy), config_value_text(k, *c)) << k.name();
  }
}

TEST(ConfigSchema, OutOfRangeAndWrongTypesAreRefusedWithFileLineAndKey) {
  for (const ConfigKey& k : config_schema()) {
    std::vector<std::string> bad;
    switch (k.type) {
      case Type::kNumber: bad = {std::to_string(k.hi) + " + 1", "\"x\""}; break;
      case Type::kInteger: bad = {std::to_string(static_cast<long long>(k.hi) + 1), "1.5"}; break;
      case Type::kBoolean: bad = {"1"}; break;
      case Type::kString: bad = {"3"}; break;
      case Type::kChoice: bad = {"\"no-such-value\"", "2"}; break;
      case Type::kIntegers: bad = {"[" + std::to_string(static_cast<long long>(k.hi) + 1) + "]", "3"}; break;
    }
    if (k.type == Type::kNumber) bad[0] = k.hi >= 1e9 ? "1e300" : std::to_string(k.hi + 1.0);
    for (const std::string& v : bad) {
      auto c = parse_config("\n[" + k.section + "]\n" + k.key + " = " + v + "\n", "bad.toml");
      ASSERT_FALSE(c.ok()) << k.name() << " took " << v;
      EXPECT_THAT(c.error(), HasSubstr("bad.toml:3: " + k.name() + ": ")) << v;
    }
  }
}

TEST(ConfigSchema, LiveKeysAreTheReloadableOnes) {
  size_t live = 0;
  for (const ConfigKey& k : config_schema()) {
    EXPECT_EQ(reloadable_key(k.name()), k.live) << k.name();
    live += k.live;
  }
  EXPECT_GE(live, 10u);
  EXPECT_TRUE(reloadable_key("recognition.icp_min_inlier_fraction"));
  EXPECT_FALSE(reloadable_key("daemon.socket"));
  EXPECT_FALSE(reloadable_key("no.such_key"));
}

TEST(ConfigSchema, TheReferencePageIsTheSchemas) {
  auto page = read_file(std::string(SEGMAP_SOURCE_DIR) + "/docs/configuration.md");
  ASSERT_TRUE(page.ok()) << page.error();
  EXPECT_TRUE(*page == config_reference_markdown())
      << "docs/configuration.md is stale: build/tools/segmap config-reference > docs/configuration.md";
  for (const ConfigKey& k : config_schema()) EXPECT_THAT(*page, HasSubstr("| `" + k.key + "` |")) << k.name();
}

}  // namespace
}  // namespace segmap
