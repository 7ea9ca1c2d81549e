// The roles' DDS threads (docs/fleet.md). An edge's uplink takes its robots'
// batches where the localization thread would and publishes them in order,
// each robot's stream closed by an end of stream; corrections come back. A
// server's downlink takes the edges' batches into its remote robots' queues,
// where their robot threads would have put them, and publishes corrections.
#include <dds/dds.h>

#include <deque>

#include "core/description/descriptor_identity.hpp"
#include "daemon/daemon_impl.hpp"

namespace segmap::daemon {
namespace {

constexpr const char* kBatchTopic = "segmap_batches";
constexpr const char* kCorrectionTopic = "segmap_corrections";

}  // namespace

Status Daemon::Impl::open_fleet() {
  wire::DdsParams p;
  p.domain = config.daemon.dds_domain;
  p.interface = config.daemon.dds_interface;
  auto participant = wire::Participant::create(p);
  if (!participant) return Error{"daemon.role " + std::string(is_edge() ? "edge" : "server") + ": " + participant.error()};
  using Kind = wire::Endpoint::Kind;
  auto batches = wire::Endpoint::create(*participant, &segmap_wire_SegmentBatch_desc, kBatchTopic,
                                        is_edge() ? Kind::kWriter : Kind::kReader);
  if (!batches) return Error{batches.error()};
  auto corrections = wire::Endpoint::create(*participant, &segmap_wire_Correction_desc, kCorrectionTopic,
                                            is_edge() ? Kind::kReader : Kind::kWriter);
  if (!corrections) return Error{corrections.error()};
  fleet.reset(new FleetLink{std::move(*participant), std::move(*batches), std::move(*corrections)});
  log->info("DDS domain {} on {}: {} {}", p.domain, p.interface, is_edge() ? "publishing batches to" : "taking batches from",
            is_edge() ? "a server" : "edges");
  return Status::Ok();
}

void Daemon::Impl::uplink_loop() {
  wire::WireOptions options;
  options.int8_descriptors = config.daemon.dds_int8_descriptors;
  options.samples = config.daemon.dds_samples;
  std::vector<bool> ended(robots.size(), false);
  wire::OutgoingBatch out;
  BatchMsg msg;
  uint64_t failed = 0;
  auto publish = [&] {
    const auto s = fleet->batches.write(&out.message());
    // A write waits (bounded) for room at the server; what still fails is lost and said so.
    if (!s) {
      ++failed;
      if ((failed & (failed - 1)) == 0) log->error("{} ({} batches lost so far)", s.error(), failed);
    }
    return s.ok();
  };
  bool acked = false, matched = false;
  log->info("DDS: waiting for a server to take the batches");
  while (true) {
    fleet_heartbeat.store(now_ns(), std::memory_order_relaxed);
    const bool stopping = stop_fleet.load(std::memory_order_acquire);
    // Batches written before a server is matched would reach nobody: they wait in the robots' queues.
    if (!matched && !stopping) {
      matched = fleet->batches.wait_for_readers(1, 0.02);
      if (matched) log->info("DDS: a server is taking the batches");
      continue;
    }
    bool moved = false;
    for (size_t k = 0; k < robots.size(); ++k) {
      Robot& r = *robots[k];
      while (r.out.try_pop(&msg)) {
        r.wake.ring();  // room for the robot thread
        if (auto s = wire::to_wire(msg.batch, r.input.name, ++r.wire_seq, model.identity, options, &out); !s) {
          log->error("{}: {}", r.input.name, s.error());
          continue;
        }
        if (publish()) r.batches.fetch_add(1, std::memory_order_relaxed);
        moved = true;
      }
      // A replay that has ended, or every robot once the daemon stops: its stream is closed.
      const bool done = (!r.is_live() && r.finished.load(std::memory_order_acquire)) || stopping;
      if (!ended[k] && done && r.out.size() == 0) {
        if (wire::end_of_stream(r.input.name, ++r.wire_seq, model.identity, &out).ok()) publish();
        ended[k] = true;
        log->info("{}: end of stream after {} batches", r.input.name, r.wire_seq - 1);
      }
    }
    fleet->corrections.take([&](const void* sample) {
      const auto& c = *static_cast<const segmap_wire_Correction*>(sample);
      for (auto& r : robots)
        if (r->input.name == c.robot) r->corrections.push(Correction{wire::pose_from_wire(c.world_T_odometry), c.time});
    });
    const bool all_ended = std::all_of(ended.begin(), ended.end(), [](bool e) { return e; });
    if (all_ended && !acked) {
      // Reliable delivery: what the server has not acknowledged is still in the writer.
      const dds_return_t rc = dds_wait_for_acks(fleet->batches.handle(), DDS_SECS(30));
      if (rc < 0) log->warn("DDS: not every batch was acknowledged within 30 s: {}", dds_strretcode(rc));
      acked = true;
      if (!socket) localization_idle_done.store(true, std::memory_order_release);
    }
    if (stopping && all_ended) break;
    if (!moved) localization_wake.wait_for(kHeartbeatPeriod);
  }
}

void Daemon::Impl::downlink_loop() {
  const bool fast = config.daemon.rate == DaemonParams::Rate::kFast;
  const size_t capacity = static_cast<size_t>(config.daemon.queue_capacity);
  std::vector<std::string> unknown_logged;
  // Fast: what a robot's full queue cannot take yet waits here, never blocking
  // the other robots' batches (localization may be waiting for one of them).
  std::vector<std::deque<BatchMsg>> pending(robots.size());
  std::vector<bool> ended(robots.size(), false);
  auto find = [&](const char* name) -> int {
    for (size_t k = 0; k < robots.size(); ++k)
      if (robots[k]->remote && robots[k]->input.name == name) return static_cast<int>(k);
    return -1;
  };
  while (!stop_fleet.load(std::memory_order_acquire)) {
    fleet_heartbeat.store(now_ns(), std::memory_order_relaxed);
    fleet->batches.wait_for_data(0.02);
    fleet->batches.take([&](const void* sample) {
      const auto& m = *static_cast<const segmap_wire_SegmentBatch*>(sample);
      const int k = find(m.robot);
      if (k < 0) {
        wire_unknown_robot.fetch_add(1, std::memory_order_relaxed);
        if (std::find(unknown_logged.begin(), unknown_logged.end(), m.robot) == unknown_logged.end()) {
          unknown_logged.emplace_back(m.robot);
          log->warn("DDS: batches of robot '{}', which this server has no [[robot]] for: ignored", m.robot);
        }
        return;
      }
      Robot& r = *robots[static_cast<size_t>(k)];
      if (const std::string why = identity_refusal("robot '" + r.input.name + "'", wire::identity_of(m), model.identity,
                                                   "this server");
          !why.empty()) {
        if (wire_refused.fetch_add(1, std::memory_order_relaxed) == 0) log->error("DDS: {}", why);
        return;
      }
      if (m.seq != r.wire_seq + 1)
        log->warn("{}: batch {} after {}: {} missing", r.input.name, m.seq, r.wire_seq,
                  m.seq > r.wire_seq ? m.seq - r.wire_seq - 1 : 0);
      r.wire_seq = m.seq;
      if (m.end_of_stream) {
        ended[static_cast<size_t>(k)] = true;
        log->info("{}: end of stream after {} batches", r.input.name, m.seq - 1);
        return;
      }
      BatchMsg msg;
      if (auto s = wire::from_wire(m, r.id, &msg.batch); !s) {
        wire_refused.fetch_add(1, std::memory_order_relaxed);
        log->error("DDS: {}", s.error());
        return;
      }
      ended[static_cast<size_t>(k)] = false;  // a stream begun again (the edge restarted)
      r.connections.store(1, std::memory_order_relaxed);
      msg.arrived_ns = msg.enqueued_ns = now_ns();
      if (fast) {
        pending[static_cast<size_t>(k)].push_back(std::move(msg));
      } else {
        if (!r.out.push(std::move(msg))) log->warn("{}: localization queue full, batch {} dropped", r.input.name, m.seq);
        localization_wake.ring();
      }
    });
    for (size_t k = 0; k < robots.size(); ++k) {
      Robot& r = *robots[k];
      bool moved = false;
      while (!pending[k].empty() && r.out.size() < capacity) {
        r.out.push(std::move(pending[k].front()));
        pending[k].pop_front();
        moved = true;
      }
      // The end of a stream counts once its batches are all queued.
      if (ended[k] && pending[k].empty() && r.connections.load(std::memory_order_relaxed) != 0) {
        r.connections.store(0, std::memory_order_relaxed);
        moved = true;
      }
      if (moved) localization_wake.ring();
    }
    for (auto& r : robots) {
      if (!r->remote) continue;
      Correction c;
      while (r->corrections.try_pop(&c)) {
        segmap_wire_Correction w{};
        std::snprintf(w.robot, sizeof w.robot, "%s", r->input.name.c_str());
        w.time = c.time;
        wire::pose_to_wire(c.world_T_odometry, w.world_T_odometry);
        if (auto s = fleet->corrections.write(&w); !s) log->warn("{}: {}", r->input.name, s.error());
      }
    }
  }
}

}  // namespace segmap::daemon
