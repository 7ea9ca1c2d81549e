#pragma once
// MCAP, the ROS 2 recording format (rosbag2's default; the spec: mcap.dev/spec):
// records of (opcode u8, length u64, content), little-endian, between two
// magics. Messages lie in the data section, loose or in chunks compressed
// with lz4 (frame format) or zstd. A recording is indexed in one pass over
// its data section, every CRC the writer set is checked, and a message is read
// on demand, so a recording larger than memory replays. Every refusal names
// the file and the byte offset of the record at fault.
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/common/result.hpp"

namespace segmap::io::mcap {

struct Schema {
  std::string name;      // "sensor_msgs/msg/PointCloud2"
  std::string encoding;  // "ros2msg", ...
};

struct Channel {
  uint16_t schema_id = 0;  // 0: no schema
  std::string topic;
  std::string message_encoding;  // "cdr" for ROS 2
};

// Where one message's bytes are: in the file (chunk < 0) or in the
// decompressed records of chunk `chunk`.
struct MessageRef {
  uint16_t channel = 0;
  uint64_t log_time_ns = 0;
  int64_t chunk = -1;
  uint64_t offset = 0;  // of the message data
  uint64_t size = 0;
  uint64_t record_offset = 0;  // in the file: the message record, or its chunk's
};

struct Chunk {
  uint64_t record_offset = 0;   // of the chunk record in the file
  uint64_t records_offset = 0;  // of its (compressed) records in the file
  uint64_t records_size = 0;
  uint64_t uncompressed_size = 0;
  uint32_t uncompressed_crc = 0;  // 0: not set by the writer
  std::string compression;        // "", "lz4" or "zstd"
};

struct OpenFile;  // the descriptor and one decompressed chunk, cached

// An indexed recording. Copies share the open file; one reader thread per
// copy's cache (a robot's thread reads its own Recording).
struct File {
  std::string path;
  std::string profile;  // the header's profile: "ros2", ...
  std::map<uint16_t, Schema> schemas;
  std::map<uint16_t, Channel> channels;
  std::vector<MessageRef> messages;  // in the order they were written
  std::vector<Chunk> chunks;
  std::shared_ptr<OpenFile> open;

  // The schema name of a channel ("" when it has none).
  std::string schema_of(uint16_t channel) const;
};

Result<File> open(const std::string& path);

// The message's bytes (its CDR payload for ROS 2). Decompresses its chunk
// unless it is the one read last.
Result<std::string> read_message(const File& file, const MessageRef& message);

}  // namespace segmap::io::mcap
