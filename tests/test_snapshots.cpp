// The daemon's snapshot store (daemon/snapshots.hpp): the newest intact
// snapshot loads past damaged ones, the numbering goes on, a corrupt map is
// refused, and a state directory removed while running is made again.
#include <cstring>
#include <filesystem>
#include <fstream>

#include "segmap/format/envelope.hpp"
#include "core/common/files.hpp"
#include "daemon/snapshots.hpp"
#include "segmap/kernels/model.hpp"
#include "snapshot_support.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

using test::small_map;

TEST(Snapshots, KeepTheNewestAndFallBackPastCorruptOnes) {
  const std::string dir = test::temp_dir("snapshots");
  daemon::SnapshotStore store(dir, 3);
  ASSERT_TRUE(store.open().ok());
  for (int i = 1; i <= 5; ++i) ASSERT_TRUE(store.write(small_map(i)).ok());
  auto files = store.list();
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(files[0].seq, 5u);
  EXPECT_EQ(files[2].seq, 3u);

  Localizer loc{LocalizerParams{}};
  auto loaded = store.load_newest(&loc);
  ASSERT_TRUE(loaded.found);
  EXPECT_EQ(loaded.file.seq, 5u);
  EXPECT_EQ(loc.graph().keyframes(0), 5u);

  // Newest: one flipped byte; next: truncated. The third still loads.
  auto bytes = read_file(files[0].path);
  (*bytes)[bytes->size() / 2] ^= 0x40;
  ASSERT_TRUE(write_file_atomically(files[0].path, *bytes).ok());
  auto second = read_file(files[1].path);
  ASSERT_TRUE(write_file_atomically(files[1].path, second->substr(0, second->size() - 9)).ok());
  // A temp file a killed writer left behind.
  ASSERT_TRUE(write_file_atomically(dir + "/.snapshot-00000006.segmap.tmp-1-2", "partial", false).ok());
  std::ofstream(dir + "/.snapshot-00000006.segmap.tmp-99-1") << "partial";

  daemon::SnapshotStore again(dir, 3);
  ASSERT_TRUE(again.open().ok());
  EXPECT_FALSE(std::filesystem::exists(dir + "/.snapshot-00000006.segmap.tmp-99-1"));
  Localizer loc2{LocalizerParams{}};
  loaded = again.load_newest(&loc2);
  ASSERT_TRUE(loaded.found);
  EXPECT_EQ(loaded.file.seq, 3u);
  EXPECT_EQ(loc2.graph().keyframes(0), 3u);
  ASSERT_EQ(loaded.rejected.size(), 2u);
  EXPECT_THAT(loaded.rejected[0], testing::HasSubstr("snapshot-00000005.segmap: checksum mismatch"));
  EXPECT_THAT(loaded.rejected[1], testing::HasSubstr("snapshot-00000004.segmap"));
  // Numbering goes on after the newest file, valid or not.
  auto next = again.write(small_map(2));
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(next->seq, 6u);
}

// Found by fuzz_map: a map whose robots name each other as component roots
// (with a matching CRC) hung the daemon's start in an endless union-find walk.
TEST(Snapshots, ACycleOfComponentRootsIsRefusedNotFollowed) {
  Localizer loc{LocalizerParams{}};
  for (int robot : {0, 1}) {
    SegmentBatch b;
    b.robot = robot;
    loc.process(b);
  }
  std::string bytes = loc.serialize();
  // magic 8, version 4, descriptor identity 13 (method 1, model crc 4, size 4, turns 4), robot count 4;
  // per robot: id, root, keyframe count, 160 bytes per keyframe.
  const size_t robot0 = 29, robot1 = robot0 + 12 + 160;
  int32_t id0, id1, one = 1, zero = 0;
  std::memcpy(&id0, bytes.data() + robot0, 4);
  std::memcpy(&id1, bytes.data() + robot1, 4);
  ASSERT_EQ(id0, 0);
  ASSERT_EQ(id1, 1);
  std::memcpy(bytes.data() + robot0 + 4, &one, 4);
  std::memcpy(bytes.data() + robot1 + 4, &zero, 4);
  const uint32_t crc = format::crc32(bytes.data(), bytes.size() - 4);
  std::memcpy(bytes.data() + bytes.size() - 4, &crc, 4);
  Localizer other{LocalizerParams{}};
  auto s = other.deserialize(bytes, "cycle.segmap");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error(), testing::HasSubstr("component root 1 is not a root"));
}

TEST(Snapshots, AStateDirectoryRemovedWhileRunningIsMadeAgain) {
  const std::string dir = test::temp_dir("snapshots_removed") + "/state";
  daemon::SnapshotStore store(dir, 2);
  ASSERT_TRUE(store.open().ok());
  auto first = store.write(small_map(1));
  ASSERT_TRUE(first.ok());
  EXPECT_FALSE(first->made_directory);
  std::filesystem::remove_all(dir);
  auto written = store.write(small_map(3));
  ASSERT_TRUE(written.ok()) << written.error();
  EXPECT_TRUE(written->made_directory);  // what the daemon logs
  EXPECT_EQ(written->seq, 2u);  // the numbering goes on
  Localizer loc{LocalizerParams{}};
  auto loaded = store.load_newest(&loc);
  ASSERT_TRUE(loaded.found);
  EXPECT_EQ(loc.graph().keyframes(0), 3u);
}

// What a writer killed mid-write leaves beside an output (an export, the
// events file): its temp files go at the next start, the output and other
// files' temps stay.
TEST(Snapshots, StaleTempFilesOfAnOutputAreRemovedAndNothingElse) {
  namespace fs = std::filesystem;
  const std::string dir = test::temp_dir("stale_temps");
  ASSERT_TRUE(write_file_atomically(dir + "/map.ply", "done").ok());
  for (const char* name : {".map.ply.tmp-123-456", ".map.ply.tmp-77-1", ".other.ply.tmp-123-456", "map.ply.tmp-9"})
    std::ofstream(dir + "/" + name) << "half";
  EXPECT_EQ(remove_stale_temp_files(dir + "/map.ply"), 2u);
  EXPECT_TRUE(fs::exists(dir + "/map.ply"));
  EXPECT_TRUE(fs::exists(dir + "/.other.ply.tmp-123-456"));
  EXPECT_TRUE(fs::exists(dir + "/map.ply.tmp-9"));
  EXPECT_FALSE(fs::exists(dir + "/.map.ply.tmp-123-456"));
  EXPECT_EQ(remove_stale_temp_files(dir + "/map.ply"), 0u);
  EXPECT_EQ(remove_stale_temp_files(dir + "/missing/map.ply"), 0u);
}

}  // namespace
}  // namespace segmap
