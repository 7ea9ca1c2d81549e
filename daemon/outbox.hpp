#pragma once
// An edge robot's batches until a server has them (docs/fleet.md): every
// batch is numbered and kept, in memory up to a bound and beyond it in a
// spool file, until a server acknowledges it; a server that (re)starts says
// what it holds and the batches after that are published again. What neither
// memory nor the spool can take is lost, counted, and the next batch says so
// (`follows`), so that a server never waits for a batch that is gone.
#include <cstdint>
#include <deque>
#include <optional>
#include <string>

#include "core/common/result.hpp"
#include "core/io/batch_file.hpp"

namespace segmap::daemon {

struct OutboxParams {
  size_t memory_batches = 600;         // held in memory (60 s at 10 Hz); beyond, in the spool file
  uint64_t disk_bytes = 1ull << 30;    // the spool file's bound; beyond, batches are lost
  std::string spool_path;              // empty: no spool (beyond memory, lost)
};

class Outbox {
 public:
  explicit Outbox(OutboxParams params) : params_(std::move(params)) {}
  ~Outbox();
  Outbox(const Outbox&) = delete;
  Outbox& operator=(const Outbox&) = delete;
  // Creates the spool file empty (one an earlier process left is not resumed:
  // its robot's stream began again with this process).
  Status open();

  // Numbers the robot's next batch (or its end of stream) and holds it; false
  // when neither memory nor the spool has room: lost (counted), `*error` says why.
  bool keep(SegmentBatch&& batch, bool end_of_stream, std::string* error);
  // The next batch to publish, or null when all held are published; its
  // `follows` is lowered to what the server holds when the batches between are gone.
  const BatchRecord* next(std::string* error);
  void published();  // the batch next() gave went out
  // The server holds everything through `seq` for good: forgotten.
  void acknowledged(uint64_t seq);
  // A server that holds everything through `seq` (a restarted one: perhaps
  // less than it acknowledged before): what is held after it goes out again.
  void resend_after(uint64_t seq);

  size_t held() const { return held_.size(); }
  size_t on_disk() const { return disk_entries_; }
  uint64_t lost() const { return lost_; }
  uint64_t last_seq() const { return next_seq_ - 1; }

 private:
  struct Entry {
    uint64_t seq = 0;
    std::optional<BatchRecord> memory;  // or on disk at [offset, offset + length)
    uint64_t offset = 0;
    uint32_t length = 0;
  };
  void forget_front();

  OutboxParams params_;
  std::deque<Entry> held_;  // ascending seq
  size_t cursor_ = 0;       // index of the next to publish
  uint64_t next_seq_ = 1, last_kept_ = 0, lost_ = 0, acked_ = 0;
  size_t in_memory_ = 0, disk_entries_ = 0;
  int fd_ = -1;
  uint64_t file_bytes_ = 0;
  BatchRecord from_disk_;  // next()'s record when it was read from the spool
};

}  // namespace segmap::daemon
