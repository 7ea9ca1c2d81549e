#include "dds/transport.hpp"

#include <cmath>

namespace segmap::wire {
namespace {

std::string dds_error(const std::string& what, dds_return_t rc) { return what + ": " + dds_strretcode(rc); }

// Cyclone DDS's configuration for one interface, discovery by unicast to it.
std::string config_xml(const DdsParams& p) {
  std::string x = "<CycloneDDS><Domain id=\"any\"><General><Interfaces><NetworkInterface address=\"" + p.interface +
                  "\"/></Interfaces><AllowMulticast>false</AllowMulticast></General>"
                  "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>100</MaxAutoParticipantIndex>"
                  "<Peers><Peer address=\"" + p.interface + "\"/></Peers></Discovery></Domain></CycloneDDS>";
  if (!p.extra_config.empty()) x += "," + p.extra_config;
  return x;
}

}  // namespace

bool DdsParams::IsValid(std::string* error) const {
  if (domain < 0 || domain > 232) { *error = "dds.domain must be in 0..232"; return false; }
  if (interface.empty()) { *error = "dds.interface must name an address or an interface"; return false; }
  if (interface.find_first_of("<>\"&") != std::string::npos) { *error = "dds.interface holds a character XML cannot"; return false; }
  if (!(max_blocking_s > 0 && max_blocking_s <= 60)) { *error = "dds.max_blocking_s must be in (0, 60]"; return false; }
  return true;
}

Result<Participant> Participant::create(const DdsParams& params) {
  std::string why;
  if (!params.IsValid(&why)) return Error{why};
  const dds_entity_t domain = dds_create_domain(static_cast<dds_domainid_t>(params.domain), config_xml(params).c_str());
  // An existing domain of this id in this process is shared (its first configuration holds).
  if (domain < 0 && domain != DDS_RETCODE_PRECONDITION_NOT_MET)
    return Error{dds_error("DDS domain " + std::to_string(params.domain) + " on " + params.interface, domain)};
  const dds_entity_t p = dds_create_participant(static_cast<dds_domainid_t>(params.domain), nullptr, nullptr);
  if (p < 0) return Error{dds_error("DDS participant on domain " + std::to_string(params.domain), p)};
  return Participant(p, params);
}

Participant::~Participant() {
  if (handle_ > 0) dds_delete(handle_);
}

Result<Endpoint> Endpoint::create(const Participant& p, const dds_topic_descriptor_t* type, const std::string& topic,
                                  Kind kind) {
  const dds_entity_t t = dds_create_topic(p.handle(), type, topic.c_str(), nullptr, nullptr);
  if (t < 0) return Error{dds_error("DDS topic " + topic, t)};
  dds_qos_t* qos = dds_create_qos();
  // Reliable and keep-all: a batch is never replaced by a newer one; the
  // writer blocks (bounded) when a reader's history is full.
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, static_cast<dds_duration_t>(p.params().max_blocking_s * 1e9));
  dds_qset_history(qos, DDS_HISTORY_KEEP_ALL, 0);
  dds_qset_destination_order(qos, DDS_DESTINATIONORDER_BY_SOURCE_TIMESTAMP);
  const dds_entity_t e = kind == Kind::kWriter ? dds_create_writer(p.handle(), t, qos, nullptr)
                                               : dds_create_reader(p.handle(), t, qos, nullptr);
  dds_delete_qos(qos);
  if (e < 0) return Error{dds_error("DDS " + std::string(kind == Kind::kWriter ? "writer" : "reader") + " of " + topic, e)};
  const dds_entity_t ws = dds_create_waitset(p.handle());
  if (ws < 0) return Error{dds_error("DDS waitset for " + topic, ws)};
  dds_return_t rc = 0;
  if (kind == Kind::kWriter) {
    rc = dds_set_status_mask(e, DDS_PUBLICATION_MATCHED_STATUS);
    if (rc >= 0) rc = dds_waitset_attach(ws, e, e);
  } else {
    const dds_entity_t cond = dds_create_readcondition(e, DDS_ANY_STATE);
    rc = cond < 0 ? cond : dds_waitset_attach(ws, cond, e);
  }
  if (rc < 0) return Error{dds_error("DDS waitset for " + topic, rc)};
  return Endpoint(t, e, ws, topic);
}

Endpoint::Endpoint(Endpoint&& o) noexcept : topic_(o.topic_), entity_(o.entity_), waitset_(o.waitset_), name_(std::move(o.name_)) {
  o.topic_ = o.entity_ = o.waitset_ = 0;
}

Endpoint::~Endpoint() {
  if (waitset_ > 0) dds_delete(waitset_);
  if (entity_ > 0) dds_delete(entity_);
  if (topic_ > 0) dds_delete(topic_);
}

Status Endpoint::write(const void* sample) {
  const dds_return_t rc = dds_write(entity_, sample);
  if (rc < 0) return Error{dds_error("DDS write on " + name_, rc)};
  return Status::Ok();
}

bool Endpoint::wait_for_readers(int n, double timeout_s) {
  const dds_time_t until = dds_time() + static_cast<dds_duration_t>(timeout_s * 1e9);
  while (true) {
    dds_publication_matched_status_t s{};
    if (dds_get_publication_matched_status(entity_, &s) < 0) return false;
    if (static_cast<int>(s.current_count) >= n) return true;
    if (dds_time() >= until) return false;
    dds_waitset_wait_until(waitset_, nullptr, 0, until);
  }
}

size_t Endpoint::take(const std::function<void(const void*)>& use) {
  constexpr size_t kAtOnce = 16;
  size_t total = 0;
  while (true) {
    void* samples[kAtOnce] = {};
    dds_sample_info_t infos[kAtOnce];
    const dds_return_t n = dds_take(entity_, samples, infos, kAtOnce, kAtOnce);
    if (n <= 0) break;
    for (dds_return_t i = 0; i < n; ++i)
      if (infos[i].valid_data) {
        use(samples[i]);
        ++total;
      }
    dds_return_loan(entity_, samples, n);
  }
  return total;
}

bool Endpoint::wait_for_data(double timeout_s) {
  return dds_waitset_wait(waitset_, nullptr, 0, static_cast<dds_duration_t>(timeout_s * 1e9)) > 0;
}

}  // namespace segmap::wire
