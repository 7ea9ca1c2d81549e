#pragma once
// Cyclone DDS endpoints for segmapd's roles: one participant per process on
// a domain, and reliable, ordered topics of the wire types (dds/segmap_wire.idl).
// Thin RAII over the C API: what the daemon's threads call is write() and
// take(); waiting blocks on a DDS waitset, never polls.
#include <cstdint>
#include <functional>
#include <string>

#include <dds/dds.h>

#include "core/common/result.hpp"

namespace segmap::wire {

struct DdsParams {
  int domain = 0;  // DDS domain id (0..232)
  // The network interface (address or name) DDS speaks on; "127.0.0.1":
  // this machine only, discovery by unicast to it (no multicast).
  std::string interface = "127.0.0.1";
  // More Cyclone DDS configuration (an XML fragment or file:// URI), applied after the above.
  std::string extra_config;
  // How long a write may wait for room in a reader's history (reliable, keep-all).
  double max_blocking_s = 1.0;
  bool IsValid(std::string* error) const;
};

class Participant {
 public:
  static Result<Participant> create(const DdsParams& params);
  Participant(Participant&& o) noexcept : handle_(o.handle_), params_(o.params_) { o.handle_ = 0; }
  Participant& operator=(Participant&&) = delete;
  Participant(const Participant&) = delete;
  ~Participant();
  dds_entity_t handle() const { return handle_; }
  const DdsParams& params() const { return params_; }

 private:
  Participant(dds_entity_t h, const DdsParams& p) : handle_(h), params_(p) {}
  dds_entity_t handle_ = 0;
  DdsParams params_;
};

// A reliable, ordered, keep-all writer or reader of one topic of one type.
class Endpoint {
 public:
  enum class Kind { kWriter, kReader };
  static Result<Endpoint> create(const Participant& p, const dds_topic_descriptor_t* type, const std::string& topic, Kind kind);
  Endpoint(Endpoint&& o) noexcept;
  Endpoint& operator=(Endpoint&&) = delete;
  Endpoint(const Endpoint&) = delete;
  ~Endpoint();

  // Writer: one sample of the type (a pointer to the generated struct).
  Status write(const void* sample);
  // Writer: until at least `n` readers are matched, at most `timeout_s`.
  bool wait_for_readers(int n, double timeout_s);
  // Reader: every sample that has arrived, in order, each handed to `use`
  // (valid only during the call); how many.
  size_t take(const std::function<void(const void*)>& use);
  // Reader: until a sample has arrived or `timeout_s` has passed.
  bool wait_for_data(double timeout_s);
  dds_entity_t handle() const { return entity_; }

 private:
  Endpoint(dds_entity_t topic, dds_entity_t entity, dds_entity_t waitset, std::string name)
      : topic_(topic), entity_(entity), waitset_(waitset), name_(std::move(name)) {}
  dds_entity_t topic_ = 0, entity_ = 0, waitset_ = 0;
  std::string name_;
};

}  // namespace segmap::wire
