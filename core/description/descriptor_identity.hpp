#pragma once
// What made a map's descriptors. Descriptors are only comparable when one
// method and one model file made them all: a map described by other weights
// loads and matches, just silently worse. The map file records this (version
// 4 on) and loading refuses a mismatch with the process's own. The turn count
// is recorded but does not part descriptors: the mean over K turns estimates
// the same turn-free descriptor for every K, and views described with
// different counts retrieve each other as well as the average of the two
// (evaluation world, per sequence a random count: 1 and 8 turns 0.9193 between
// 0.9074 and 0.9273; 4 and 8 0.9261-0.9275 against 0.9204 and 0.9273), so
// a service may change description.turns and keep its map.
#include <cstdint>
#include <string>

namespace segmap {

struct DescriptorIdentity {
  std::string method;      // "eigen" or "cnn"; empty: unknown (maps before version 4; tests)
  uint32_t model_crc = 0;  // cnn: CRC-32 of the model file's bytes
  int size = 0;            // values per descriptor
  int turns = 1;           // cnn: description.turns of the process that wrote it (informative); 1 for eigen
  bool known() const { return !method.empty(); }
  // "cnn, 64 values, model crc 0x1a2b3c4d, 8 turns" / "eigen features, 7 values" / "unknown".
  std::string describe() const;
};

// Empty when descriptors of `a` and `b` may be compared (one method, size and
// model file, or either unknown); else what differs. Neither the turn count
// (above) nor fp32 vs int8 inference of one model (AUC difference 0.0000,
// models/segmap64.eval.json) parts them.
std::string identity_mismatch(const DescriptorIdentity& a, const DescriptorIdentity& b);
// Empty when compatible; else "NAME: its descriptors were made by MADE_BY,
// OURS_ARE describes with OURS (what differs)", the refusal every loader gives.
std::string identity_refusal(const std::string& name, const DescriptorIdentity& made_by, const DescriptorIdentity& ours,
                             const char* ours_are);

}  // namespace segmap
