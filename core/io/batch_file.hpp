#pragma once
// A robot's segment batches as self-checking records, one after another in a
// file: what an edge keeps on disk until a server has them (daemon/outbox.hpp)
// and a recorded batch stream. A record is a u32 length of what follows, then
// the shared envelope ("SMBT", version 1, CRC-32; segmap/format/envelope.hpp)
// around: seq, follows, end of stream, robot, time, odometry (3x4), views
// (id, centroid, descriptor, aligned descriptor, semantic, points, sample,
// alignment), merges, retirements.
#include <cstdint>
#include <string>
#include <vector>

#include "core/common/result.hpp"
#include "core/pipeline/localizer.hpp"

namespace segmap {

struct BatchRecord {
  uint64_t seq = 0;      // the robot's batches in order, from 1
  uint64_t follows = 0;  // the seq of the batch before it in the stream: any between are lost for good
  bool end_of_stream = false;
  SegmentBatch batch;
};

// The whole record, its length prefix included.
std::string encode_batch_record(const BatchRecord& r);
std::string encode_batch_record(uint64_t seq, uint64_t follows, bool end_of_stream, const SegmentBatch& batch);
// The record at `offset` of `bytes`; on success `*next` is the offset after it.
// Every value is checked (sizes against the record's extent, finite numbers);
// errors name `name` and the offset.
Status decode_batch_record(const std::string& bytes, size_t offset, const std::string& name, BatchRecord* out,
                           size_t* next);

// A recorded batch stream (an edge's `dds_record_batches`): its records, one
// after another. Every whole record before a cut or damaged one is read into
// `out`; the error then names the file and the offset where reading stopped
// (a recorder killed mid-write leaves a cut last record).
Status read_batch_file(const std::string& path, std::vector<BatchRecord>* out);

// Appends records to a recorded stream: each one written whole with one
// write(2), so a crash cuts at most the last; fsync on close.
class BatchFileWriter {
 public:
  BatchFileWriter() = default;
  BatchFileWriter(const BatchFileWriter&) = delete;
  BatchFileWriter& operator=(const BatchFileWriter&) = delete;
  ~BatchFileWriter();
  Status open(const std::string& path);  // created, or emptied
  Status append(const BatchRecord& r);
  // A whole stream in order: each batch the next seq (from 1, following the
  // one before), then its end of stream, and the file closed.
  Status record(const SegmentBatch& batch);
  Status end();
  Status close();
  bool is_open() const { return fd_ >= 0; }
  const std::string& path() const { return path_; }

 private:
  Status write(uint64_t seq, const std::string& bytes);
  int fd_ = -1;
  uint64_t next_seq_ = 1;
  std::string path_;
};

}  // namespace segmap
