#pragma once
// A robot's segment batch (core/pipeline/localizer.hpp) as the DDS type
// segmap_wire::SegmentBatch (dds/segmap_wire.idl) and back: what an edge
// publishes and a server takes in place of the robot thread's SPSC queue.
// Received batches are checked before anything of them is used: version,
// descriptor identity fields, sizes, finite values, a rigid odometry pose;
// a refusal names the robot, the batch and the view.
#include <cstdint>
#include <string>
#include <vector>

#include "core/common/result.hpp"
#include "core/description/descriptor_identity.hpp"
#include "core/io/batch_file.hpp"
#include "core/pipeline/localizer.hpp"
#include "core/pipeline/robot.hpp"
#include "segmap_wire.h"

namespace segmap::wire {

// The fleet's DDS topics (docs/fleet.md).
inline constexpr const char* kBatchTopic = "segmap_batches";
inline constexpr const char* kCorrectionTopic = "segmap_corrections";
inline constexpr const char* kAckTopic = "segmap_acks";

struct WireOptions {
  // Descriptors (and aligned descriptors) as int8 with one scale each (value
  // = q * scale, the largest magnitude at 127): a quarter of the bytes;
  // retrieval then works on the rounded values. false: float, as the edge
  // computed them.
  bool int8_descriptors = false;
  // Each view's point sample (verification refines closures on it); without,
  // a closure rests on the segment centroids alone.
  bool samples = true;
};

// Longest robot name the type holds (string<64>).
inline constexpr size_t kMaxRobotName = 64;
// Limits a received batch must keep (a full batch is far below them).
inline constexpr uint32_t kMaxViews = 4096, kMaxSample = 4096, kMaxDescriptor = 1024, kMaxEvents = 1 << 16;

// A batch ready for dds_write: the generated struct points into buffers this
// object owns, so it lives as long as the write.
class OutgoingBatch {
 public:
  OutgoingBatch() = default;
  OutgoingBatch(const OutgoingBatch&) = delete;
  OutgoingBatch& operator=(const OutgoingBatch&) = delete;
  const segmap_wire_SegmentBatch& message() const { return msg_; }

 private:
  friend Status to_wire(const SegmentBatch&, const std::string&, uint64_t, const DescriptorIdentity&,
                        const WireOptions&, OutgoingBatch*);
  friend Status end_of_stream(const std::string&, uint64_t, const DescriptorIdentity&, OutgoingBatch*);
  friend Status to_wire(const BatchRecord&, const std::string&, const DescriptorIdentity&, const WireOptions&,
                        OutgoingBatch*);
  segmap_wire_SegmentBatch msg_{};
  std::vector<segmap_wire_View> views_;
  std::vector<std::vector<float>> floats_;
  std::vector<std::vector<uint8_t>> bytes_;
  std::vector<std::vector<segmap_wire_Vec3>> samples_;
  std::vector<segmap_wire_Merge> merges_;
  std::vector<int64_t> retired_;
};

// Fills `out` with batch `seq` of the robot `robot_name`; segment ids go as
// ids within batch.robot's range (core/pipeline/robot.hpp). Refused when the
// name does not fit the type.
Status to_wire(const SegmentBatch& batch, const std::string& robot_name, uint64_t seq, const DescriptorIdentity& identity,
               const WireOptions& options, OutgoingBatch* out);

// A held batch record (daemon/outbox.hpp) as the message: its seq, follows
// and end of stream travel with it.
Status to_wire(const BatchRecord& record, const std::string& robot_name, const DescriptorIdentity& identity,
               const WireOptions& options, OutgoingBatch* out);

// A robot's last message, `seq`: it sends nothing after it.
Status end_of_stream(const std::string& robot_name, uint64_t seq, const DescriptorIdentity& identity, OutgoingBatch* out);

// The message's bytes as DDS serialises it (XCDR1, the payload of its RTPS
// DATA submessages, before their headers of some 60 bytes).
size_t cdr_bytes(const segmap_wire_SegmentBatch& m);

// A pose as the wire's double[12] (the top 3x4 of its matrix, row-major), and back.
void pose_to_wire(const Eigen::Isometry3d& T, double out[12]);
Eigen::Isometry3d pose_from_wire(const double in[12]);

// What made a received batch's descriptors.
DescriptorIdentity identity_of(const segmap_wire_SegmentBatch& m);

// The batch a received message carries, for the robot the receiver numbers
// `robot` (its segment ids moved into that robot's range); an error naming
// what is wrong, and nothing filled, otherwise. An end-of-stream message
// gives an empty batch.
Status from_wire(const segmap_wire_SegmentBatch& m, int robot, SegmentBatch* out);

}  // namespace segmap::wire
