// The DDS wire (dds/): segment batches to the IDL type and back on many
// random batches, exactly in float and within half a step in int8; received
// batches that are wrong refused with the robot, batch and view named; and
// batches through a real Cyclone DDS writer and reader on this machine's
// loopback, all of them, in order, intact.
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "dds/samples.hpp"
#include "dds/transport.hpp"
#include "dds/wire.hpp"
#include "batch_support.hpp"

namespace segmap {
namespace {

DescriptorIdentity cnn_identity() { return {"cnn", 0x1a2b3c4du, 64, 8}; }


TEST(Wire, RandomBatchesComeBackAsTheyWentInEveryEncoding) {
  std::mt19937_64 rng(11);
  for (int trial = 0; trial < 400; ++trial) {
    const SegmentBatch b = random_batch(rng, 3);
    wire::WireOptions options;
    options.int8_descriptors = trial % 2;
    options.samples = trial % 3 != 0;
    wire::OutgoingBatch out;
    ASSERT_TRUE(wire::to_wire(b, "robot_" + std::to_string(trial), static_cast<uint64_t>(trial + 1), cnn_identity(), options, &out).ok());
    EXPECT_EQ(std::string(out.message().robot), "robot_" + std::to_string(trial));
    EXPECT_EQ(out.message().seq, static_cast<uint64_t>(trial + 1));
    const auto unix_now = std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
    EXPECT_LE(out.message().sent_unix_ns, unix_now);
    EXPECT_GT(out.message().sent_unix_ns, unix_now - 5'000'000'000) << "stamped when it is encoded, that is, published";
    const DescriptorIdentity id = wire::identity_of(out.message());
    EXPECT_EQ(id.method, "cnn");
    EXPECT_EQ(id.model_crc, 0x1a2b3c4du);
    EXPECT_EQ(id.size, 64);
    EXPECT_EQ(id.turns, 8);
    SegmentBatch back;
    auto s = wire::from_wire(out.message(), 3, &back);
    ASSERT_TRUE(s.ok()) << s.error();
    expect_same(b, back, options.samples, options.int8_descriptors);
    // The serialised size: a header, then per view at least its descriptor's bytes.
    const size_t per_value = options.int8_descriptors ? 1 : 4;
    EXPECT_GE(wire::cdr_bytes(out.message()), 100 + b.described.size() * 64 * per_value);
    if (options.int8_descriptors) {  // at most a byte a value and a few for each sequence's length and padding
      EXPECT_LE(wire::cdr_bytes(out.message()),
                200 + b.described.size() * (2 * 64 + 160 + 12 * 256) + 16 * (b.merges.size() + b.retired.size()));
    }
  }
}

// An outbox's record goes out with the seq and follows it was kept with: a
// follows below seq - 1 is how the server learns of batches the edge lost.
TEST(Wire, RecordsGoOutWithTheirSeqAndFollows) {
  std::mt19937_64 rng(15);
  for (int trial = 0; trial < 50; ++trial) {
    BatchRecord r;
    r.seq = 1 + rng() % 1000;
    r.follows = rng() % r.seq;
    r.end_of_stream = trial % 5 == 0;
    if (!r.end_of_stream) r.batch = random_batch(rng, 0);
    wire::OutgoingBatch out;
    ASSERT_TRUE(wire::to_wire(r, "scout", cnn_identity(), {}, &out).ok());
    EXPECT_EQ(out.message().seq, r.seq);
    EXPECT_EQ(out.message().follows, r.follows);
    EXPECT_EQ(out.message().end_of_stream, r.end_of_stream);
    SegmentBatch back;
    auto s = wire::from_wire(out.message(), 0, &back);
    ASSERT_TRUE(s.ok()) << s.error();
    if (!r.end_of_stream) expect_same(r.batch, back, true, false);
  }
  wire::OutgoingBatch plain;
  ASSERT_TRUE(wire::to_wire(random_batch(rng, 0), "scout", 9, cnn_identity(), {}, &plain).ok());
  EXPECT_EQ(plain.message().follows, 8u) << "a batch with no record follows the one before it";
}

// A server numbers the robots it hears of itself: the ids an edge's robot 0
// gave its segments arrive in the server's range for that robot.
TEST(Wire, SegmentIdsMoveIntoTheReceiversRangeForTheRobot) {
  std::mt19937_64 rng(14);
  SegmentBatch b = random_batch(rng, 0);
  while (b.described.empty() || b.merges.empty() || b.retired.empty()) b = random_batch(rng, 0);
  wire::OutgoingBatch out;
  ASSERT_TRUE(wire::to_wire(b, "scout", 1, cnn_identity(), {}, &out).ok());
  SegmentBatch back;
  ASSERT_TRUE(wire::from_wire(out.message(), 5, &back).ok());
  EXPECT_EQ(back.robot, 5);
  for (size_t i = 0; i < b.described.size(); ++i) EXPECT_EQ(back.described[i].id, b.described[i].id + segment_id_base(5));
  EXPECT_EQ(back.merges[0].before, b.merges[0].before + segment_id_base(5));
  EXPECT_EQ(back.retired[0], b.retired[0] + segment_id_base(5));

  wire::OutgoingBatch last;
  ASSERT_TRUE(wire::end_of_stream("scout", 2, cnn_identity(), &last).ok());
  EXPECT_TRUE(last.message().end_of_stream);
  SegmentBatch none;
  ASSERT_TRUE(wire::from_wire(last.message(), 5, &none).ok());
  EXPECT_TRUE(none.described.empty() && none.merges.empty() && none.retired.empty());
}

TEST(Wire, WrongBatchesAreRefusedWithRobotBatchAndView) {
  std::mt19937_64 rng(12);
  SegmentBatch b = random_batch(rng, 0);
  while (b.described.size() < 2) b = random_batch(rng, 0);
  auto refusal = [&](auto&& spoil, const SegmentBatch& batch) {
    wire::OutgoingBatch out;
    EXPECT_TRUE(wire::to_wire(batch, "scout", 7, cnn_identity(), {}, &out).ok());
    segmap_wire_SegmentBatch m = out.message();
    spoil(m);
    SegmentBatch back;
    back.robot = 99;
    auto s = wire::from_wire(m, 0, &back);
    if (!s.ok()) {
      EXPECT_EQ(back.robot, 99) << "nothing filled on a refusal";
    }
    return s.ok() ? std::string("accepted") : s.error();
  };
  using testing::HasSubstr;
  EXPECT_THAT(refusal([](auto& m) { m.version = 1; }, b), HasSubstr("robot 'scout' batch 7: wire version 1; this build reads version 2"));
  EXPECT_THAT(refusal([](auto& m) { m.follows = 7; }, b), HasSubstr("batch 7: follows 7: not a batch before it"));
  EXPECT_THAT(refusal([](auto& m) { m.seq = 0; }, b), HasSubstr("not a batch before it"));
  EXPECT_EQ(refusal([](auto& m) { m.follows = 2; }, b), "accepted") << "a declared gap (batches 3 to 6 lost) is the receiver's to count";
  EXPECT_THAT(refusal([](auto& m) { m.descriptor_size = 32; }, b), HasSubstr("view 0 (segment"));
  EXPECT_THAT(refusal([](auto& m) { m.descriptor_size = 0; }, b), HasSubstr("descriptor size 0"));
  EXPECT_THAT(refusal([](auto& m) { m.odometry[0] = 2; }, b), HasSubstr("not a rigid transform"));
  EXPECT_THAT(refusal([](auto& m) { m.odometry[3] = NAN; }, b), HasSubstr("not a rigid transform"));
  EXPECT_THAT(refusal([](auto& m) { m.time = INFINITY; }, b), HasSubstr("time is not finite"));
  EXPECT_THAT(refusal([](auto& m) { m.described._buffer[1].centroid.y = NAN; }, b), HasSubstr("view 1 (segment"));
  EXPECT_THAT(refusal([](auto& m) { m.described._buffer[1].descriptor._length = 0; }, b), HasSubstr("as float or as int8"));
  EXPECT_THAT(refusal([](auto& m) { m.described._length = wire::kMaxViews + 1; }, b), HasSubstr("more views"));
  EXPECT_THAT(refusal([](auto& m) { m.described._buffer[0].id = -1; }, b), HasSubstr("view 0 (segment -1): id outside"));
  EXPECT_THAT(refusal([](auto& m) { m.end_of_stream = true; }, b), HasSubstr("an end of stream carries no views"));
  SegmentBatch with_bad_sample = b;
  with_bad_sample.described[0].sample.assign(3, Eigen::Vector3f(1, INFINITY, 2));
  EXPECT_THAT(refusal([](auto&) {}, with_bad_sample), HasSubstr("view 0 (segment"));
  EXPECT_EQ(refusal([](auto&) {}, b), "accepted");
  wire::OutgoingBatch out;
  EXPECT_THAT(wire::to_wire(b, std::string(65, 'r'), 1, cnn_identity(), {}, &out).error(), HasSubstr("does not fit"));
}

// Samples once per segment: on random streams of growing, merging and retiring
// segments, every view the server hands on has a sample — its own when the
// edge sent it, else the one its segment last came with — the edge sends a
// segment's first view's and every one at twice the points, and forgets (as
// the server does) the segments that are gone.
TEST(Wire, SamplesOncePerSegmentReachEveryViewOnTheServer) {
  for (int seed = 0; seed < 20; ++seed) {
    std::mt19937_64 rng(100 + seed);
    wire::SampleThinning edge;
    wire::SampleCache server;
    std::map<SegmentId, size_t> points, sent_points;   // the edge's segments and the points of their last sample sent
    std::map<SegmentId, std::vector<Eigen::Vector3f>> last_sent;
    SegmentId next = 1;
    size_t views = 0, with_sample = 0;
    for (int scan = 0; scan < 300; ++scan) {
      SegmentBatch b;
      if (points.size() < 30 || rng() % 3 == 0) points[next++] = 100 + rng() % 200;  // born
      // The oldest merged into the newest (it has no view then), and one retired (after its last view).
      if (points.size() > 3 && rng() % 10 == 0) b.merges.push_back({points.begin()->first, points.rbegin()->first});
      if (points.size() > 3 && rng() % 10 == 0) b.retired.push_back(std::next(points.begin(), 2)->first);
      for (auto& [id, n] : points) {
        if (rng() % 2 || (!b.merges.empty() && id == b.merges[0].before)) continue;
        n += n * (rng() % 30) / 100;  // grown by up to 30 %
        SegmentObservation v;
        v.id = id;
        v.points = n;
        v.sample.assign(1 + rng() % 256, Eigen::Vector3f(static_cast<float>(scan), static_cast<float>(id), 0.f));
        b.described.push_back(v);
      }
      for (const auto& m : b.merges) points.erase(m.before);
      for (SegmentId id : b.retired) points.erase(id);
      const SegmentBatch sent_view = b;
      edge.apply(&b);
      for (size_t i = 0; i < b.described.size(); ++i) {
        const auto& v = b.described[i];
        const bool first = !sent_points.count(v.id), doubled = !first && v.points >= 2 * sent_points[v.id];
        EXPECT_EQ(!v.sample.empty(), first || doubled) << "seed " << seed << " scan " << scan << " segment " << v.id;
        if (!v.sample.empty()) {
          EXPECT_EQ(v.sample, sent_view.described[i].sample);
          sent_points[v.id] = v.points;
          last_sent[v.id] = v.sample;
        }
        with_sample += !v.sample.empty();
      }
      views += b.described.size();
      server.fill(&b);
      for (const auto& v : b.described) EXPECT_EQ(v.sample, last_sent.at(v.id)) << "seed " << seed << " segment " << v.id;
      for (const auto& m : b.merges) sent_points.erase(m.before), last_sent.erase(m.before);
      for (SegmentId id : b.retired) sent_points.erase(id), last_sent.erase(id);
      EXPECT_LE(server.segments(), points.size());
    }
    EXPECT_LT(with_sample * 3, views) << "most views go without their sample";
  }
}

// A domain of this process alone (its pid), so parallel test runs do not meet.
wire::DdsParams loopback() {
  wire::DdsParams p;
  p.domain = static_cast<int>(::getpid() % 200) + 1;
  return p;
}

TEST(Wire, BatchesCrossALoopbackDdsLinkAllInOrderAndIntact) {
  auto participant = wire::Participant::create(loopback());
  ASSERT_TRUE(participant.ok()) << participant.error();
  auto writer = wire::Endpoint::create(*participant, &segmap_wire_SegmentBatch_desc, "segmap_test_batches", wire::Endpoint::Kind::kWriter);
  ASSERT_TRUE(writer.ok()) << writer.error();
  auto reader = wire::Endpoint::create(*participant, &segmap_wire_SegmentBatch_desc, "segmap_test_batches", wire::Endpoint::Kind::kReader);
  ASSERT_TRUE(reader.ok()) << reader.error();
  ASSERT_TRUE(writer->wait_for_readers(1, 10.0));
  std::mt19937_64 rng(13);
  std::vector<SegmentBatch> sent;
  std::vector<SegmentBatch> got;
  std::vector<uint64_t> seqs;
  auto take = [&] {
    reader->take([&](const void* sample) {
      const auto& m = *static_cast<const segmap_wire_SegmentBatch*>(sample);
      SegmentBatch b;
      auto s = wire::from_wire(m, 0, &b);
      ASSERT_TRUE(s.ok()) << s.error();
      seqs.push_back(m.seq);
      got.push_back(std::move(b));
    });
  };
  for (uint64_t seq = 1; seq <= 300; ++seq) {
    sent.push_back(random_batch(rng, 0));
    wire::OutgoingBatch out;
    ASSERT_TRUE(wire::to_wire(sent.back(), "scout", seq, cnn_identity(), {}, &out).ok());
    ASSERT_TRUE(writer->write(&out.message()).ok());
    if (seq % 50 == 0) take();
  }
  for (int i = 0; i < 100 && got.size() < sent.size(); ++i) {
    reader->wait_for_data(0.1);
    take();
  }
  ASSERT_EQ(got.size(), sent.size());
  for (size_t i = 0; i < sent.size(); ++i) {
    EXPECT_EQ(seqs[i], i + 1);
    expect_same(sent[i], got[i], true, false);
  }
}

TEST(Wire, DdsSettingsAreChecked) {
  std::string why;
  wire::DdsParams p;
  EXPECT_TRUE(p.IsValid(&why));
  p.domain = 233;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_THAT(why, testing::HasSubstr("dds.domain"));
  p = {};
  p.interface = "lo\"><x";
  EXPECT_FALSE(p.IsValid(&why));
  p = {};
  p.max_blocking_s = 0;
  EXPECT_FALSE(p.IsValid(&why));
}

}  // namespace
}  // namespace segmap
