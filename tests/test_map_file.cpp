// The map file (Localizer::save / load): what decodes survives the file, and
// a map of another descriptor is told from a damaged one.
#include <cstring>
#include <fstream>
#include <random>

#include "segmap/format/envelope.hpp"
#include "core/common/files.hpp"
#include "core/pipeline/localizer.hpp"
#include "segmap/kernels/model.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {
// Map format 3: a segment described as the mean over turns keeps its
// descriptor as aligned beside it, and that one is what decodes, after a save
// and a load too; a segment without one decodes from its map descriptor; an
// aligned descriptor of another size than the map's is refused on load.
TEST(MapFile, AlignedDescriptorsSurviveTheFileAndAreWhatDecodes) {
  std::mt19937 rng(5);
  std::normal_distribution<float> g;
  auto random_values = [&](size_t n) {
    std::vector<float> v(n);
    for (auto& x : v) x = g(rng);
    return v;
  };
  auto build = [&](size_t aligned_size) {
    Localizer loc{LocalizerParams{}};
    std::map<SegmentId, std::vector<float>> decodes;
    for (int i = 0; i < 6; ++i) {
      SegmentBatch b;
      b.time = 0.1 * i;
      b.odometry.translation() = Eigen::Vector3d(i, 0, 0);
      SegmentObservation o;
      o.id = 100 + i;
      o.centroid = Eigen::Vector3f(10.f * i, 5.f, 1.f);
      o.points = 200;
      o.descriptor = random_values(8);
      if (i % 2 == 0) o.aligned_descriptor = random_values(aligned_size);
      o.alignment.fit = Eigen::Vector3f(4, 4, 2);
      o.alignment.min_corner = o.centroid - Eigen::Vector3f(2, 2, 1);
      decodes[o.id] = o.aligned_descriptor.empty() ? o.descriptor : o.aligned_descriptor;
      b.described.push_back(o);
      loc.process(b);
    }
    return std::pair{loc.serialize(), decodes};
  };
  const auto [bytes, decodes] = build(8);
  Localizer loc{LocalizerParams{}};
  ASSERT_TRUE(loc.deserialize(bytes, "turns.segmap").ok());
  const auto decodable = loc.decodable();
  ASSERT_EQ(decodable.size(), decodes.size());
  for (const auto& d : decodable) EXPECT_EQ(*d.descriptor, decodes.at(d.id)) << "segment " << d.id;

  const auto bad = build(5).first;
  Localizer other{LocalizerParams{}};
  ASSERT_TRUE(other.deserialize(bytes, "turns.segmap").ok());
  auto s = other.deserialize(bad, "bad.segmap");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error(), ::testing::HasSubstr("bad.segmap: segment 100 has an aligned descriptor of 5 values beside one of 8"));
  EXPECT_EQ(other.map().size(), decodes.size());  // the map it held is kept
}

// A map of `size`-value descriptors made by `made_by`.
std::string map_described_by(const DescriptorIdentity& made_by, size_t size, std::mt19937* rng) {
  std::normal_distribution<float> g;
  Localizer loc{LocalizerParams{}, made_by};
  for (int i = 0; i < 4; ++i) {
    SegmentBatch b;
    b.time = 0.1 * i;
    SegmentObservation o;
    o.id = 10 + i;
    o.centroid = Eigen::Vector3f(3.f * i, 1.f, 0.f);
    o.descriptor.resize(size);
    for (auto& x : o.descriptor) x = g(*rng);
    b.described.push_back(o);
    loc.process(b);
  }
  return loc.serialize();
}

TEST(MapFile, DescriptorIdentityIsRecordedAndAMapOfAnotherIsRefused) {
  std::mt19937 rng(11);
  const DescriptorIdentity shipped{"cnn", 0x5e6a0064u, 8, 8};
  const std::string bytes = map_described_by(shipped, 8, &rng);
  auto read = read_map_descriptor(bytes, "m.segmap");
  ASSERT_TRUE(read.ok()) << read.error();
  EXPECT_EQ(read->describe(), "cnn, 8 values, model crc 0x5e6a0064, 8 turns");

  // Unknown takes the file's and writes it again.
  Localizer any{LocalizerParams{}};
  ASSERT_TRUE(any.deserialize(bytes, "m.segmap").ok());
  EXPECT_EQ(any.descriptor().describe(), shipped.describe());
  EXPECT_EQ(read_map_descriptor(any.serialize(), "again")->describe(), shipped.describe());

  // Random identities near the shipped one: a load succeeds exactly when
  // identity_mismatch is empty, and a refusal names both and keeps the map held.
  std::uniform_int_distribution<int> pick(0, 3);
  size_t refused = 0;
  for (int trial = 0; trial < 60; ++trial) {
    DescriptorIdentity ours = shipped;
    switch (pick(rng)) {
      case 0: ours.model_crc ^= 1u << pick(rng); break;
      case 1: ours.turns = 1 + pick(rng) * 5; break;
      case 2: ours.size = 8 * (1 + pick(rng) % 2); break;
      default: if (pick(rng) == 0) ours = {"eigen", 0, 7, 1};
    }
    const std::string why = identity_mismatch(shipped, ours);
    EXPECT_EQ(why.empty(), identity_mismatch(ours, shipped).empty());
    Localizer loc{LocalizerParams{}, ours};
    ASSERT_TRUE(loc.deserialize(map_described_by(ours, static_cast<size_t>(ours.size), &rng), "held.segmap").ok());
    auto s = loc.deserialize(bytes, "m.segmap");
    ASSERT_EQ(s.ok(), why.empty()) << ours.describe() << ": " << s.error();
    if (!s.ok()) {
      ++refused;
      EXPECT_THAT(s.error(), ::testing::HasSubstr("m.segmap: its descriptors were made by " + shipped.describe() +
                                                  ", this process describes with " + ours.describe() + " (" + why + ")"));
      EXPECT_EQ(loc.map().size(), 4u);  // the held map, not a mix
      EXPECT_EQ(loc.map().segments().begin()->second.descriptor.size(), static_cast<size_t>(ours.size));
    } else {
      EXPECT_EQ(loc.descriptor().describe(), ours.describe());  // the process's own (turns too) goes on
    }
  }
  EXPECT_GT(refused, 10u);
  EXPECT_LT(refused, 50u);
  // Turn counts describe alike (descriptor_identity.hpp): not a mismatch.
  EXPECT_EQ(identity_mismatch(shipped, {"cnn", 0x5e6a0064u, 8, 1}), "");
  EXPECT_THAT(identity_mismatch(shipped, {"cnn", 1, 8, 8}), ::testing::HasSubstr("another model file"));
  EXPECT_THAT(identity_mismatch(shipped, {"eigen", 0, 7, 1}), ::testing::HasSubstr("method cnn vs eigen; descriptor size 8 vs 7"));

  // A map of version 3 (no identity, no streams) loads under any; its descriptors are taken to be ours.
  std::string v3 = bytes.substr(0, 8) + std::string("\x03\0\0\0", 4) + bytes.substr(12 + 13, bytes.size() - 25 - 8) +
                   std::string(4, '\0');
  const uint32_t crc = format::crc32(v3.data(), v3.size() - 4);
  std::memcpy(v3.data() + v3.size() - 4, &crc, 4);
  Localizer other{LocalizerParams{}, {"cnn", 7, 8, 1}};
  ASSERT_TRUE(other.deserialize(v3, "v3.segmap").ok());
  EXPECT_EQ(other.map().size(), 4u);
  EXPECT_FALSE(read_map_descriptor(v3, "v3.segmap")->known());

  // Descriptors that disagree with the file's own identity are a damaged file.
  const std::string lying = map_described_by({"cnn", 3, 16, 1}, 8, &rng);
  auto s = Localizer{LocalizerParams{}}.deserialize(lying, "lying.segmap");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error(), ::testing::HasSubstr("lying.segmap: segment 10 has a descriptor of 8 values in a map of cnn, 16 values"));
}

// Version 5: a fleet server's stream positions travel with the map; a file
// without them (version 4) loads with none; damaged ones are refused by name.
TEST(MapFile, StreamPositionsSurviveTheFileAndBadOnesAreRefused) {
  std::mt19937 rng(3);
  const DescriptorIdentity made_by{"cnn", 9, 8, 1};
  Localizer loc{LocalizerParams{}, made_by};
  ASSERT_TRUE(loc.deserialize(map_described_by(made_by, 8, &rng), "m").ok());
  EXPECT_TRUE(loc.streams().empty());
  std::uniform_int_distribution<uint64_t> seq(0, 1ull << 40);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<StreamPosition> streams;
    const int n = trial % 6;
    for (int k = 0; k < n; ++k) streams.push_back({"robot_" + std::string(1 + k * 11, 'a' + k), k * 3 + trial % 2, seq(rng)});
    Localizer back{LocalizerParams{}, made_by};
    const std::string bytes = loc.serialize(streams);
    ASSERT_TRUE(back.deserialize(bytes, "s.segmap").ok());
    EXPECT_EQ(back.streams(), streams);
    EXPECT_EQ(back.map().size(), loc.map().size());
  }
  // The same robot twice, and a name longer than the wire's 64 bytes (cut to 64 on writing).
  auto s = Localizer{LocalizerParams{}, made_by}.deserialize(loc.serialize({{"r", 1, 5}, {"r", 2, 6}}), "twice.segmap");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error(), ::testing::HasSubstr("twice.segmap: stream of robot 'r' twice"));
  Localizer cut{LocalizerParams{}, made_by};
  ASSERT_TRUE(cut.deserialize(loc.serialize({{std::string(80, 'x'), 1, 5}}), "cut").ok());
  EXPECT_EQ(cut.streams().at(0).robot, std::string(64, 'x'));
  // Cut anywhere in the streams: refused with the offset, the map held kept.
  const std::string whole = loc.serialize({{"robot_0", 0, 77}, {"robot_1", 1, 78}});
  for (size_t cut_at = whole.size() - 4 - 40; cut_at < whole.size() - 4; cut_at += 3) {
    std::string b = whole.substr(0, cut_at);
    b.resize(b.size() + 4);
    const uint32_t crc = format::crc32(b.data(), b.size() - 4);
    std::memcpy(b.data() + b.size() - 4, &crc, 4);
    Localizer held{LocalizerParams{}, made_by};
    ASSERT_TRUE(held.deserialize(whole, "whole").ok());
    auto r = held.deserialize(b, "cut.segmap");
    ASSERT_FALSE(r.ok()) << cut_at;
    EXPECT_THAT(r.error(), ::testing::HasSubstr("cut.segmap"));
    EXPECT_EQ(held.streams().size(), 2u);
  }
}

}  // namespace
}  // namespace segmap
