// JsonWriter: what it builds is what nlohmann reads back, on many random
// documents (nesting, every value kind, keys in order, strings with control
// characters and broken UTF-8), reals to 6 significant digits, non-finite null.
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/common/json.hpp"

namespace segmap {
namespace {

using Json = nlohmann::ordered_json;

double six_digits(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return std::strtod(buf, nullptr);
}

std::string random_string(std::mt19937_64& rng) {
  std::string s(rng() % 12, ' ');
  for (char& c : s) c = static_cast<char>(rng() % 4 == 0 ? rng() % 32 : 32 + rng() % 95);  // control characters too
  return s;
}

// Writes a random value into `w` and returns what a reader must see.
Json write_random(JsonWriter& w, std::mt19937_64& rng, int depth) {
  switch (depth > 3 ? rng() % 5 : rng() % 7) {
    case 0: { const double v = std::ldexp(std::uniform_real_distribution<double>(-1, 1)(rng), static_cast<int>(rng() % 80) - 40);
              w.value(v); return six_digits(v); }
    case 1: { const int64_t v = static_cast<int64_t>(rng()); w.value(v); return v; }
    case 2: { const uint64_t v = rng(); w.value(v); return v; }
    case 3: { const bool v = rng() % 2; w.value(v); return v; }
    case 4: { const std::string v = random_string(rng); w.value(v); return v; }
    case 5: {
      Json a = Json::array();
      w.begin_array();
      for (size_t n = rng() % 5, i = 0; i < n; ++i) a.push_back(write_random(w, rng, depth + 1));
      w.end_array();
      return a;
    }
    default: {
      Json o = Json::object();
      w.begin_object();
      for (size_t n = rng() % 5, i = 0; i < n; ++i) {
        const std::string k = "k" + std::to_string(i) + random_string(rng);  // distinct keys
        w.key(k);
        o[k] = write_random(w, rng, depth + 1);
      }
      w.end_object();
      return o;
    }
  }
}

TEST(JsonWriter, RandomDocumentsReadBackAsWritten) {
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 500; ++trial) {
    JsonWriter w;
    const Json expected = write_random(w, rng, 0);
    const Json got = Json::parse(w.str());
    ASSERT_EQ(got, expected) << w.str();
    ASSERT_EQ(got.dump(), expected.dump());  // keys in the order written
  }
}

TEST(JsonWriter, NonFiniteRealsAreNullAndBrokenUtf8IsReplaced) {
  JsonWriter w;
  w.begin_object().key("nan").value(std::numeric_limits<double>::quiet_NaN());
  w.key("inf").value(-std::numeric_limits<double>::infinity());
  w.key("name").value(std::string("caf\xc3") + "\xa9 \xff end");  // a valid é, then a lone 0xff
  w.key("pi").value(3.14159265358979).end_object();
  const Json j = Json::parse(w.str());
  EXPECT_TRUE(j["nan"].is_null());
  EXPECT_TRUE(j["inf"].is_null());
  EXPECT_EQ(j["name"].get<std::string>(), "caf\xc3\xa9 \xef\xbf\xbd end");
  EXPECT_EQ(j["pi"].get<double>(), 3.14159);
}

}  // namespace
}  // namespace segmap
