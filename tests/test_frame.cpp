// The live input's frames: round trip of a real scan, pieces of any size,
// damage of every kind refused and counted while the stream goes on, and
// oversized counts refused from the header alone.
#include <cstring>
#include <random>

#include "segmap/format/envelope.hpp"
#include "core/io/scan_source.hpp"
#include "daemon/frame.hpp"
#include "segmap/kernels/model.hpp"
#include "test_support.hpp"

namespace segmap::daemon {
namespace {

Frame random_frame(std::mt19937_64& rng, uint16_t robot, size_t points) {
  Frame f;
  f.robot = robot;
  f.time = std::uniform_real_distribution<double>(0, 1e4)(rng);
  f.pose = Eigen::Translation3d(Eigen::Vector3d::Random() * 100) *
           Eigen::AngleAxisd(std::uniform_real_distribution<double>(-3, 3)(rng), Eigen::Vector3d::Random().normalized());
  std::normal_distribution<float> g(0.f, 20.f);
  for (size_t i = 0; i < points; ++i) f.points.push_back(g(rng), g(rng), g(rng), std::abs(g(rng)));
  return f;
}

void expect_same(const Frame& a, const Frame& b) {
  EXPECT_EQ(a.robot, b.robot);
  EXPECT_EQ(a.time, b.time);
  EXPECT_TRUE(a.pose.matrix().isApprox(b.pose.matrix(), 1e-15));
  ASSERT_EQ(a.points.size(), b.points.size());
  EXPECT_EQ(a.points.x, b.points.x);
  EXPECT_EQ(a.points.z, b.points.z);
  EXPECT_EQ(a.points.intensity, b.points.intensity);
}

TEST(Frame, RealScanRoundTripsInPiecesOfAnySize) {
  SEGMAP_REQUIRE_SHARED("data/mulls_demo_16scans/demo_data/pcd/000000.pcd");
  auto scan = io::load_scan(test::shared_path("data/mulls_demo_16scans/demo_data/pcd/000000.pcd"));
  ASSERT_TRUE(scan.ok()) << scan.error();
  Frame f;
  f.robot = 4;
  f.time = 12.5;
  f.points = *scan;
  const std::string bytes = encode_frame(f);
  EXPECT_EQ(bytes.size(), kFrameHeaderBytes + 16 * scan->size() + 4);
  std::mt19937_64 rng(1);
  FrameParser parser;
  std::vector<Frame> got;
  for (size_t at = 0; at < bytes.size();) {
    const size_t n = std::min(bytes.size() - at, size_t(1 + rng() % 70000));
    parser.feed(bytes.data() + at, n, &got);
    at += n;
  }
  ASSERT_EQ(got.size(), 1u);
  expect_same(got[0], f);
  EXPECT_EQ(parser.buffered(), 0u);
}

TEST(Frame, DamagedFramesAreRefusedAndCountedAndTheStreamGoesOn) {
  std::mt19937_64 rng(2);
  for (int trial = 0; trial < 200; ++trial) {
    const Frame good1 = random_frame(rng, 1, rng() % 300), bad = random_frame(rng, 2, 1 + rng() % 300),
                good2 = random_frame(rng, 3, rng() % 300);
    std::string b = encode_frame(bad, trial % 2 == 0);
    int kind = trial % 5;
    FrameStats want;
    switch (kind) {
      case 0: b[10 + rng() % (b.size() - 14)] ^= static_cast<char>(1 + rng() % 255); want.bad_checksum = 1; break;
      case 1: b[4] = 9; want.bad_version = 1; break;
      case 2: b = b.substr(0, b.size() / 2); break;  // truncated: the next frame's bytes are taken as its rest
      case 3: b = std::string(1 + rng() % 50, 'x') + b; break;  // garbage before a good frame
      case 4: { const double nan = NAN; std::memcpy(b.data() + 16, &nan, 8);  // NaN pose, valid checksum
                const uint32_t crc = format::crc32(b.data(), b.size() - 4);
                std::memcpy(b.data() + b.size() - 4, &crc, 4);
                want.bad_values = 1; break; }
    }
    // A truncated frame takes what follows as its rest until its length is
    // reached: the frames after it are found once that much has arrived.
    const std::string padding = kind == 2 ? encode_frame(random_frame(rng, 7, 400)) : std::string();
    const std::string stream = encode_frame(good1) + b + encode_frame(good2) + padding + encode_frame(good1);
    FrameParser parser;
    std::vector<Frame> got;
    for (size_t at = 0; at < stream.size();) {
      const size_t n = std::min(stream.size() - at, size_t(1 + rng() % 3000));
      parser.feed(stream.data() + at, n, &got);
      at += n;
    }
    ASSERT_GE(got.size(), 2u) << "trial " << trial << " kind " << kind;
    expect_same(got.front(), good1);
    expect_same(got.back(), good1);
    if (kind == 3) {
      EXPECT_EQ(got.size(), 4u);
      EXPECT_GE(parser.stats().bad_magic, 1u);
    } else if (kind != 2) {
      EXPECT_EQ(got.size(), 3u) << "kind " << kind;
      expect_same(got[1], good2);
      EXPECT_EQ(parser.stats().bad_checksum, want.bad_checksum);
      EXPECT_EQ(parser.stats().bad_version, want.bad_version);
      EXPECT_EQ(parser.stats().bad_values, want.bad_values);
      EXPECT_FALSE(parser.last_error().empty());
    }
    EXPECT_GE(parser.stats().rejected(), 1u) << "kind " << kind;
  }
}

TEST(Frame, OversizedCountsAreRefusedFromTheHeader) {
  std::mt19937_64 rng(3);
  FrameParser parser(1000);
  std::string header = encode_frame(random_frame(rng, 0, 0)).substr(0, kFrameHeaderBytes);
  const uint32_t huge = 0xFFFFFFF0u;
  std::memcpy(header.data() + 112, &huge, 4);
  std::vector<Frame> got;
  parser.feed(header.data(), header.size(), &got);  // no payload follows: refused at once
  EXPECT_EQ(parser.stats().too_large, 1u);
  EXPECT_THAT(parser.last_error(), ::testing::HasSubstr("4294967280 points (the limit is 1000)"));
  const std::string ok = encode_frame(random_frame(rng, 5, 999));
  parser.feed(ok.data(), ok.size(), &got);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].robot, 5);
  const std::string big = encode_frame(random_frame(rng, 6, 1001));
  parser.feed(big.data(), big.size(), &got);
  EXPECT_EQ(got.size(), 1u);
  EXPECT_EQ(parser.stats().too_large, 2u);
}

}  // namespace
}  // namespace segmap::daemon
