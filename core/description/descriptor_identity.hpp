#pragma once
// What made a map's descriptors. Descriptors are only comparable when one
// method, one model file and one turn count made them all: a map described by
// other weights (or the mean over another number of turns) loads and matches,
// just silently worse. The map file records this (version 4 on) and loading
// refuses a mismatch with the process's own.
#include <cstdint>
#include <string>

namespace segmap {

struct DescriptorIdentity {
  std::string method;      // "eigen" or "cnn"; empty: unknown (maps before version 4; tests)
  uint32_t model_crc = 0;  // cnn: CRC-32 of the model file's bytes
  int size = 0;            // values per descriptor
  int turns = 1;           // cnn: description.turns; 1 for eigen (the features do not depend on the turn)
  bool known() const { return !method.empty(); }
  // "cnn, 64 values, model crc 0x1a2b3c4d, 8 turns" / "eigen features, 7 values" / "unknown".
  std::string describe() const;
};

// Empty when descriptors of `a` and `b` may be compared (equal, or either
// unknown); else what differs. fp32 and int8 inference of one model agree
// (models/MODEL_CARD.md: AUC difference 0.0000) and are not told apart.
std::string identity_mismatch(const DescriptorIdentity& a, const DescriptorIdentity& b);

}  // namespace segmap
