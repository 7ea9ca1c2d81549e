#include "core/description/descriptor_identity.hpp"

#include <cstdio>

namespace segmap {

std::string DescriptorIdentity::describe() const {
  if (!known()) return "unknown";
  if (method != "cnn") return method + " features, " + std::to_string(size) + " values";
  char crc[16];
  std::snprintf(crc, sizeof crc, "0x%08x", model_crc);
  return "cnn, " + std::to_string(size) + " values, model crc " + crc + ", " + std::to_string(turns) +
         (turns == 1 ? " turn" : " turns");
}

std::string identity_mismatch(const DescriptorIdentity& a, const DescriptorIdentity& b) {
  if (!a.known() || !b.known()) return {};
  std::string why;
  const auto add = [&](const std::string& what) { why += (why.empty() ? "" : "; ") + what; };
  if (a.method != b.method) add("method " + a.method + " vs " + b.method);
  if (a.size != b.size) add("descriptor size " + std::to_string(a.size) + " vs " + std::to_string(b.size));
  if (a.method == "cnn" && b.method == "cnn" && a.model_crc != b.model_crc) add("another model file");
  return why;
}

std::string identity_refusal(const std::string& name, const DescriptorIdentity& made_by, const DescriptorIdentity& ours,
                             const char* ours_are) {
  const std::string why = identity_mismatch(made_by, ours);
  if (why.empty()) return {};
  return name + ": its descriptors were made by " + made_by.describe() + ", " + ours_are + " describes with " +
         ours.describe() + " (" + why + ")";
}

}  // namespace segmap
