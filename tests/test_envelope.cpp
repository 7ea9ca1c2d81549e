// The envelope every segmap format shares (segmap/format/envelope.hpp): on
// random bodies, what it seals opens, and what is damaged is refused with one
// wording; and the four formats (map, dataset, model, frame) really carry it.
#include "segmap/format/envelope.hpp"

#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/common/files.hpp"
#include "core/io/batch_file.hpp"
#include "core/pipeline/localizer.hpp"
#include "daemon/frame.hpp"
#include "segmap/kernels/model.hpp"
#include "test_support.hpp"
#include "tools/dataset/dataset.hpp"

namespace segmap {
namespace {

using ::testing::HasSubstr;

TEST(Envelope, Crc32IsTheIeeeCheckValue) {
  EXPECT_EQ(format::crc32("123456789", 9), 0xCBF43926u);  // the CRC-32 catalogue's check value
  // Chained over pieces as over the whole.
  EXPECT_EQ(format::crc32("6789", 4, format::crc32("12345", 5)), 0xCBF43926u);
}

// The eight-table loop against the definition, bit by bit, at every length and alignment.
TEST(Envelope, Crc32EqualsTheBitwiseDefinition) {
  auto bitwise = [](const std::string& s, size_t from, size_t n) {
    uint32_t crc = ~0u;
    for (size_t i = from; i < from + n; ++i) {
      crc ^= static_cast<uint8_t>(s[i]);
      for (int k = 0; k < 8; ++k) crc = (crc & 1) ? 0xEDB88320u ^ (crc >> 1) : crc >> 1;
    }
    return ~crc;
  };
  std::mt19937 rng(5);
  std::string bytes(4096, '\0');
  for (char& c : bytes) c = static_cast<char>(rng());
  for (int trial = 0; trial < 500; ++trial) {
    const size_t from = rng() % 16, n = trial < 64 ? static_cast<size_t>(trial) : rng() % 4000;
    ASSERT_EQ(format::crc32(bytes.data() + from, n), bitwise(bytes, from, n)) << "from " << from << " n " << n;
  }
}

TEST(Envelope, SealsOpensAndRefusesEveryDamage) {
  std::mt19937 rng(11);
  constexpr format::Envelope kWide{"TESTFILE", 4, 2, 5, "test"};
  constexpr format::Envelope kNarrow{"TSTF", 2, 1, 1, "test"};
  for (int trial = 0; trial < 300; ++trial) {
    const format::Envelope& e = trial % 2 ? kWide : kNarrow;
    std::string b;
    format::begin(&b, e);
    const size_t body = rng() % 200;
    for (size_t i = 0; i < body; ++i) b.push_back(static_cast<char>(rng()));
    format::seal(&b);
    ASSERT_EQ(b.size(), e.min_bytes() + body);
    uint32_t version = 0;
    std::string error;
    ASSERT_TRUE(format::open(b, e, "f.bin", &version, &error)) << error;
    EXPECT_EQ(version, e.newest);

    // Any one byte changed is refused: the magic, the version or the checksum says so.
    std::string flipped = b;
    const size_t at = rng() % b.size();
    flipped[at] ^= static_cast<char>(1 + rng() % 255);
    ASSERT_FALSE(format::open(flipped, e, "f.bin", &version, &error));
    if (at < e.magic.size()) EXPECT_THAT(error, HasSubstr("f.bin: not a segmap test file (bad magic at offset 0"));
    else if (at >= e.header_bytes()) EXPECT_EQ(error, "f.bin: checksum mismatch (file truncated or corrupt)");
    else EXPECT_THAT(error, ::testing::AnyOf(HasSubstr("test format version"), HasSubstr("checksum mismatch")));

    // Any truncation is refused.
    const size_t cut = rng() % b.size();
    EXPECT_FALSE(format::open(std::string_view(b).substr(0, cut), e, "f.bin", &version, &error)) << cut;
  }
}

TEST(Envelope, NamesTheVersionsItReads) {
  constexpr format::Envelope kRange{"TESTFILE", 4, 2, 5, "test"};
  EXPECT_EQ(format::version_refusal(9, kRange), "test format version 9 (this build reads versions 2 to 5)");
  EXPECT_FALSE(format::readable_version(1, kRange));
  EXPECT_TRUE(format::readable_version(2, kRange));
  constexpr format::Envelope kOne{"TSTF", 2, 1, 1, "frame"};
  EXPECT_EQ(format::version_refusal(3, kOne), "frame format version 3 (this build reads version 1)");
  // A version written by a newer build, resealed so that only the version is wrong.
  std::string b;
  format::begin(&b, kRange);
  b[8] = 6;
  format::seal(&b);
  uint32_t version = 0;
  std::string error;
  EXPECT_FALSE(format::open(b, kRange, "new.bin", &version, &error));
  EXPECT_EQ(error, "new.bin: test format version 6 (this build reads versions 2 to 5)");
}

// Each format's bytes open as the envelope with its own magic; none opens as another's.
TEST(Envelope, EveryFormatCarriesIt) {
  const std::string dir = test::temp_dir("envelope");
  std::map<std::string, std::string> files;
  files["map"] = Localizer{LocalizerParams{}}.serialize();
  std::string error;
  ASSERT_TRUE(kernels::save_model(kernels::random_model(3), dir + "/m.segmapnn", &error)) << error;
  files["model"] = *read_file(dir + "/m.segmapnn");
  dataset::Dataset d;
  d.sources = {"run"};
  d.observations.resize(1);
  d.observations[0].points = {Eigen::Vector3f(1, 2, 3)};
  ASSERT_TRUE(dataset::save_dataset(d, dir + "/d.ds").ok());
  files["dataset"] = *read_file(dir + "/d.ds");
  daemon::Frame f;
  f.points.push_back(1, 2, 3, 0.5f);
  files["frame"] = daemon::encode_frame(f);
  BatchRecord record;
  record.seq = 1;
  files["batch record"] = encode_batch_record(record).substr(4);  // after its length prefix

  const std::map<std::string, format::Envelope> envelopes = {
      {"map", {"SEGMAPMP", 4, 1, 5, "map"}},
      {"batch record", {"SMBT", 2, 1, 1, "batch record"}},
      {"model", {"SEGMAPNN", 4, 1, 1, "model"}},
      {"dataset", {"SEGMAPDS", 4, 1, 2, "dataset"}},
      {"frame", daemon::kFrameEnvelope}};
  for (const auto& [name, bytes] : files) {
    for (const auto& [as, e] : envelopes) {
      uint32_t version = 0;
      EXPECT_EQ(format::open(bytes, e, name, &version, &error), name == as) << name << " as " << as << ": " << error;
      if (name == as) {
        EXPECT_EQ(version, e.newest) << name;
      }
    }
  }
}

}  // namespace
}  // namespace segmap
