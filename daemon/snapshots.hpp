#pragma once
// The daemon's map snapshots in its state directory: snapshot-<seq>.segmap,
// each the back end's map file (versioned, CRC-32), written atomically (temp
// file, fsync, rename, fsync of the folder). The newest `keep` stay. On start
// the newest one that loads wins; a corrupt newer one is reported and skipped,
// so a crash while writing (or a damaged disk block) costs at most one period.
#include <cstdint>
#include <string>
#include <vector>

#include "core/common/result.hpp"
#include "core/pipeline/localizer.hpp"

namespace segmap::daemon {

struct SnapshotFile {
  uint64_t seq = 0;
  std::string path;
  bool made_directory = false;  // write(): the state directory was gone (removed while running) and was made again
};

struct LoadedSnapshot {
  bool found = false;                 // false: no valid snapshot (a first start)
  SnapshotFile file;
  std::vector<std::string> rejected;  // newer ones that did not load, with the reason
  // The newest intact snapshot holds descriptors another method or model file
  // made (identity_mismatch with the localizer's): nothing was
  // loaded and no older one tried. Starting anyway would match new segments
  // against them silently worse, and later snapshots would push this map out.
  std::string foreign;
};

class SnapshotStore {
 public:
  SnapshotStore(std::string dir, int keep);
  // Creates the folder and removes temp files a killed writer left behind.
  Status open();
  // Newest first.
  std::vector<SnapshotFile> list() const;
  // Writes `map_bytes` (Localizer::serialize()) as the next snapshot, then
  // removes all but the newest `keep`.
  Result<SnapshotFile> write(const std::string& map_bytes);
  // Loads the newest valid snapshot into `localizer` (unchanged if none, or
  // if the newest intact one is foreign).
  LoadedSnapshot load_newest(Localizer* localizer);

 private:
  std::string dir_;
  int keep_;
  uint64_t next_seq_ = 1;
};

}  // namespace segmap::daemon
