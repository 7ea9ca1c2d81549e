// An edge's batches until a server has them: batch records read back exactly
// and damaged ones refused with the offset; the outbox, against a simulated
// server that persists, acknowledges and restarts at random, delivers every
// batch it kept exactly once and in order, whether held in memory or spooled,
// and says which ones it lost so that the server never waits for them.
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "batch_support.hpp"
#include "core/common/files.hpp"
#include "core/io/batch_file.hpp"
#include "daemon/outbox.hpp"

namespace segmap {
namespace {

void expect_identical(const SegmentBatch& a, const SegmentBatch& b) { expect_same(a, b, true, false); }

TEST(BatchRecord, RandomBatchesReadBackExactlyOneAfterAnother) {
  std::mt19937_64 rng(21);
  std::vector<BatchRecord> records;
  std::string file;
  for (uint64_t seq = 1; seq <= 300; ++seq) {
    BatchRecord r;
    r.seq = seq;
    r.follows = seq - 1 - (rng() % 4 == 0 ? std::min<uint64_t>(seq - 1, rng() % 3) : 0);
    r.end_of_stream = seq == 300;
    r.batch = random_batch(rng, static_cast<int>(rng() % 5));
    file += encode_batch_record(r);
    records.push_back(std::move(r));
  }
  size_t at = 0;
  for (const auto& want : records) {
    BatchRecord got;
    size_t next = 0;
    const auto s = decode_batch_record(file, at, "stream.batches", &got, &next);
    ASSERT_TRUE(s.ok()) << s.error();
    EXPECT_EQ(got.seq, want.seq);
    EXPECT_EQ(got.follows, want.follows);
    EXPECT_EQ(got.end_of_stream, want.end_of_stream);
    expect_identical(got.batch, want.batch);
    at = next;
  }
  EXPECT_EQ(at, file.size());
}

TEST(BatchRecord, CutAndDamagedRecordsAreRefusedWithTheOffset) {
  std::mt19937_64 rng(5);
  BatchRecord r;
  r.seq = 9;
  r.follows = 8;
  while (r.batch.described.size() < 3) r.batch = random_batch(rng, 1);
  const std::string first = encode_batch_record(r), bytes = first + first;
  BatchRecord out;
  size_t next = 0;
  for (size_t cut = first.size(); cut < bytes.size(); cut += 1 + rng() % 40) {
    const auto s = decode_batch_record(bytes.substr(0, cut), first.size(), "spool", &out, &next);
    ASSERT_FALSE(s.ok()) << cut;
    EXPECT_THAT(s.error(), ::testing::HasSubstr("spool: record at offset " + std::to_string(first.size())));
  }
  for (int trial = 0; trial < 200; ++trial) {
    std::string bad = bytes;
    const size_t k = first.size() + 4 + rng() % (first.size() - 4);
    bad[k] = static_cast<char>(bad[k] ^ (1 + rng() % 255));
    EXPECT_FALSE(decode_batch_record(bad, first.size(), "spool", &out, &next).ok()) << k;
  }
  // A record whose follows is not before its seq is not a stream.
  r.follows = 9;
  EXPECT_THAT(decode_batch_record(encode_batch_record(r), 0, "spool", &out, &next).error(),
              ::testing::HasSubstr("follows (9 of batch 9) out of range"));
}

// A recorded stream as an edge writes it: read back whole; cut anywhere (the
// recorder killed mid-write), every record before the cut still read, and the
// cut named with its offset.
TEST(BatchRecord, ARecordedStreamReadsBackAndACutOneKeepsWhatWasWhole) {
  const std::string dir = ::testing::TempDir() + "/segmap_batch_file_" + std::to_string(::getpid());
  const std::string path = dir + "/batches-scout.smbt";
  std::mt19937_64 rng(31);
  std::vector<BatchRecord> records;
  std::vector<size_t> ends;  // each record's end offset in the file
  BatchFileWriter w;
  ASSERT_TRUE(w.open(path).ok()) << "its folder is made";
  size_t bytes = 0;
  for (uint64_t seq = 1; seq <= 60; ++seq) {
    BatchRecord r;
    r.seq = seq;
    r.follows = seq - 1;
    r.end_of_stream = seq == 60;
    if (!r.end_of_stream) r.batch = random_batch(rng, 2);
    ASSERT_TRUE(w.append(r).ok());
    bytes += encode_batch_record(r).size();
    ends.push_back(bytes);
    records.push_back(std::move(r));
  }
  ASSERT_TRUE(w.close().ok());
  std::vector<BatchRecord> back;
  ASSERT_TRUE(read_batch_file(path, &back).ok());
  ASSERT_EQ(back.size(), records.size());
  for (size_t i = 0; i < back.size(); ++i) {
    EXPECT_EQ(back[i].seq, records[i].seq);
    expect_identical(back[i].batch, records[i].batch);
  }
  const std::string whole = *read_file(path);
  for (int trial = 0; trial < 30; ++trial) {
    const size_t cut = 1 + rng() % (whole.size() - 1);
    ASSERT_TRUE(write_file_atomically(path, std::string_view(whole).substr(0, cut), false).ok());
    std::vector<BatchRecord> part;
    const auto s = read_batch_file(path, &part);
    const size_t whole_records = static_cast<size_t>(std::upper_bound(ends.begin(), ends.end(), cut) - ends.begin());
    EXPECT_EQ(part.size(), whole_records) << "cut at " << cut;
    if (whole_records == ends.size() || (whole_records > 0 && ends[whole_records - 1] == cut)) continue;
    ASSERT_FALSE(s.ok()) << "cut at " << cut;
    EXPECT_THAT(s.error(), ::testing::HasSubstr(path + ": record at offset " +
                                                std::to_string(whole_records ? ends[whole_records - 1] : 0)));
  }
  EXPECT_THAT(read_batch_file(dir + "/none.smbt", &back).error(), ::testing::HasSubstr("none.smbt"));
  std::filesystem::remove_all(dir);
}

// A server as the fleet protocol has it: applies a robot's batch when it is
// the next, or when everything before it that it lacks is gone (follows);
// drops a repeat; holds what it persisted across a restart.
struct SimulatedServer {
  uint64_t expected = 0, persisted = 0;
  std::vector<uint64_t> applied, applied_at_persist;
  uint64_t losses_seen = 0, losses_at_persist = 0;
  struct Snapshot {
    uint64_t persisted;
    std::vector<uint64_t> applied;
    uint64_t losses;
  };
  std::vector<Snapshot> older;
  void receive(const BatchRecord& r) {
    if (r.seq <= expected) return;  // a repeat
    if (r.seq != expected + 1 && r.follows > expected) return;  // one before it is still coming
    losses_seen += r.seq - expected - 1;
    applied.push_back(r.seq);
    expected = r.seq;
  }
  void persist() {
    older.push_back({persisted, applied_at_persist, losses_at_persist});
    persisted = expected;
    applied_at_persist = applied;
    losses_at_persist = losses_seen;
  }
  void restart() {
    expected = persisted;
    applied = applied_at_persist;
    losses_seen = losses_at_persist;
  }
  // Restarts from an older snapshot (the newest ones damaged): what the
  // edge forgot since is gone for good.
  void fall_back(size_t k) {
    const Snapshot& s = older[k];
    persisted = s.persisted;
    applied_at_persist = s.applied;
    losses_at_persist = s.losses;
    older.resize(k);
    restart();
  }
};

TEST(Outbox, DeliversEveryKeptBatchOnceInOrderThroughServerRestarts) {
  const std::string dir = ::testing::TempDir() + "outbox_" + std::to_string(::getpid());
  for (uint64_t seed = 1; seed <= 40; ++seed) {
    std::mt19937_64 rng(seed);
    daemon::OutboxParams p;
    p.memory_batches = 1 + rng() % 12;
    p.spool_path = seed % 5 == 0 ? "" : dir + "/robot.spool";
    // A spool of a few records at most for some seeds, so that batches are lost too.
    p.disk_bytes = seed % 3 == 0 ? 40000 : 1ull << 30;
    daemon::Outbox box(p);
    ASSERT_TRUE(box.open().ok());
    SimulatedServer server;
    std::vector<uint64_t> kept;
    std::map<uint64_t, double> time_of;
    std::string error;
    uint64_t lost = 0, acked = 0, gone_through = 0;
    size_t peak_disk = 0;
    const bool fallbacks = seed % 4 == 1;
    for (int step = 0; step < 600; ++step) {
      const int op = static_cast<int>(rng() % 10);
      if (op < 4 && step < 450) {
        SegmentBatch b = random_batch(rng, 0);
        b.time = step;
        const uint64_t seq = box.last_seq() + 1;
        if (box.keep(std::move(b), false, &error)) {
          kept.push_back(seq);
          time_of[seq] = step;
        } else {
          ++lost;
          EXPECT_THAT(error, ::testing::HasSubstr("batch " + std::to_string(seq) + " lost"));
        }
      } else if (op < 7) {
        // Publishing, sometimes cut short (the link went away).
        for (int n = static_cast<int>(rng() % 6); n > 0; --n) {
          error.clear();
          const BatchRecord* r = box.next(&error);
          ASSERT_TRUE(r || error.empty()) << error;
          if (!r) break;
          EXPECT_EQ(r->batch.time, time_of.at(r->seq));
          if (rng() % 8) server.receive(*r);  // or lost on the way: a restart brings it back
          box.published();
        }
      } else if (op == 7) {
        server.persist();
        box.acknowledged(server.persisted);
        acked = std::max(acked, server.persisted);
      } else if (op == 8 && rng() % 3 == 0) {
        if (fallbacks && !server.older.empty() && rng() % 2) {
          server.fall_back(rng() % server.older.size());
          gone_through = std::max(gone_through, acked);
          acked = server.persisted;
        } else {
          server.restart();
        }
        box.resend_after(server.persisted);
      }
      peak_disk = std::max(peak_disk, box.on_disk());
      EXPECT_LE(box.held(), box.last_seq());
    }
    // The link stays up: everything held goes out and is acknowledged.
    server.restart();
    box.resend_after(server.persisted);
    error.clear();
    while (const BatchRecord* r = box.next(&error)) {
      server.receive(*r);
      box.published();
    }
    ASSERT_TRUE(error.empty()) << error;
    server.persist();
    box.acknowledged(server.persisted);
    EXPECT_EQ(box.held(), 0u) << "seed " << seed << ": the server waits for a batch that is gone";
    if (!fallbacks) {
      EXPECT_EQ(server.applied, kept) << "seed " << seed;
    } else {
      // Every kept batch the edge still held at the last fall-back arrives; the rest may be gone.
      EXPECT_TRUE(std::is_sorted(server.applied.begin(), server.applied.end()));
      for (uint64_t seq : kept) {
        if (seq <= gone_through) continue;
        EXPECT_TRUE(std::binary_search(server.applied.begin(), server.applied.end(), seq)) << seq;
      }
      continue;
    }
    EXPECT_EQ(box.on_disk(), 0u);
    EXPECT_EQ(box.lost(), lost);
    // The server learns of a loss from the next batch kept: those after the last are not seen yet.
    const uint64_t last_kept = kept.empty() ? 0 : kept.back();
    EXPECT_EQ(server.losses_seen, last_kept - kept.size()) << "seed " << seed;
    if (seed % 5 != 0 && seed % 3 != 0) {
      EXPECT_EQ(lost, 0u) << "seed " << seed;  // a roomy spool loses nothing
    }
    if (seed == 1) {
      EXPECT_GT(peak_disk, 0u);
    }
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace segmap
