// The roles' DDS threads (docs/fleet.md). An edge's uplink takes its robots'
// batches where the localization thread would, holds each robot's in its
// outbox until a server has them for good, and publishes them in order, each
// robot's stream closed by an end of stream; a restarted server says what it
// holds and is sent the rest again; corrections come back. A server's
// downlink takes the edges' batches into its remote robots' queues, where
// their robot threads would have put them, in each stream's order (repeats
// dropped, a batch ahead of a missing one dropped until the edge sends the
// gap, losses the edge declares taken as such), acknowledges what its
// snapshots hold, and publishes corrections.
#include <dds/dds.h>

#include <deque>
#include <random>

#include "core/description/descriptor_identity.hpp"
#include "daemon/daemon_impl.hpp"
#include "daemon/outbox.hpp"
#include "dds/samples.hpp"

namespace segmap::daemon {
namespace {

using wire::kAckTopic;
using wire::kBatchTopic;
using wire::kCorrectionTopic;
// A server acknowledges as its snapshots advance and at least this often, so
// that an edge that joins (or a stream that waits) learns where it stands.
constexpr int64_t kAckPeriodNs = 500'000'000;
// An edge matched to a server that has not acknowledged one of its robots
// (one it has not seen yet: its first batch announces it) publishes that
// robot's batches after this long anyway (the server then takes them, or
// names what it refuses).
constexpr int64_t kUnacknowledgedNs = 2'000'000'000;

// A name an edge may announce a robot by: it becomes a metric label and a
// log field, so printable, without quotes or backslashes.
bool announceable(const char* name) {
  if (name[0] == '\0') return false;
  for (const char* c = name; *c; ++c)
    if (*c < 0x21 || *c > 0x7e || *c == '"' || *c == '\\') return false;
  return true;
}

// 1, 2, 4, 8, ...: log the first of a repeated event and then ever more rarely.
bool power_of_two(uint64_t n) { return n != 0 && (n & (n - 1)) == 0; }

// An edge's publish time (its system clock) on this process's steady clock.
// Ages outside [0, 10 s] are the two clocks disagreeing, not the wire (a batch
// sent again is stamped again): then the batch counts from its arrival.
int64_t sent_on_this_clock(int64_t sent_unix_ns, int64_t arrived_ns) {
  const int64_t unix_now =
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
  const int64_t age = unix_now - sent_unix_ns;
  return sent_unix_ns > 0 && age >= 0 && age <= 10'000'000'000 ? arrived_ns - age : arrived_ns;
}

}  // namespace

Status Daemon::Impl::open_fleet() {
  wire::DdsParams p;
  p.domain = config.daemon.dds_domain;
  p.interface = config.daemon.dds_interface;
  auto participant = wire::Participant::create(p);
  if (!participant) return Error{"daemon.role " + std::string(is_edge() ? "edge" : "server") + ": " + participant.error()};
  using Kind = wire::Endpoint::Kind;
  const Kind out = is_edge() ? Kind::kWriter : Kind::kReader, in = is_edge() ? Kind::kReader : Kind::kWriter;
  auto batches = wire::Endpoint::create(*participant, &segmap_wire_SegmentBatch_desc, kBatchTopic, out);
  if (!batches) return Error{batches.error()};
  auto corrections = wire::Endpoint::create(*participant, &segmap_wire_Correction_desc, kCorrectionTopic, in);
  if (!corrections) return Error{corrections.error()};
  auto acks = wire::Endpoint::create(*participant, &segmap_wire_Ack_desc, kAckTopic, in);
  if (!acks) return Error{acks.error()};
  fleet.reset(new FleetLink{std::move(*participant), std::move(*batches), std::move(*corrections), std::move(*acks)});
  if (is_server()) {
    std::random_device rd;
    while (incarnation == 0) incarnation = (static_cast<uint64_t>(rd()) << 32) ^ rd();
  }
  log->info("DDS domain {} on {}: {} {}", p.domain, p.interface, is_edge() ? "publishing batches to" : "taking batches from",
            is_edge() ? "a server" : "edges");
  return Status::Ok();
}

void Daemon::Impl::expect_edge(Robot& r) {
  for (const auto& st : loaded_streams)
    if (st.robot == r.input.name) {
      r.id = st.id;
      r.wire_seq = r.applied_seq = st.seq;
      r.persisted_seq.store(st.seq);
      log->info("{}: the map holds its stream through batch {}: taken on from there", r.input.name, st.seq);
    }
  r.connections.store(1);
  r.finished.store(true);
}

Robot* Daemon::Impl::announce_robot(const std::string& name) {
  // Full: refused before a robot (its queues) is made, for every batch of it that comes.
  if (robots.size() == robots.capacity()) return nullptr;
  RobotInput in;
  in.name = name;
  auto r = std::make_unique<Robot>(in, next_robot_id, config.daemon);
  r->remote = true;
  expect_edge(*r);
  r->heartbeat_ns.store(now_ns());
  Robot* added = r.get();
  robots.add(std::move(r));
  if (added->id == next_robot_id) ++next_robot_id;  // not when the map gave it its own
  log->info("{}: announced by its edge over DDS (robot id {}, {} of {} robots)", name, added->id, robots.size(),
            robots.capacity());
  return added;
}

void Daemon::Impl::uplink_loop() {
  wire::WireOptions options;
  options.int8_descriptors = config.daemon.dds_int8_descriptors;
  options.samples = config.daemon.dds_samples;
  const size_t n = robots.size();
  std::vector<std::unique_ptr<Outbox>> boxes;
  for (const auto& r : robots) {
    OutboxParams p;
    p.memory_batches = static_cast<size_t>(config.daemon.dds_outbox_batches);
    p.disk_bytes = static_cast<uint64_t>(config.daemon.dds_outbox_disk_mb) << 20;
    if (p.disk_bytes > 0) p.spool_path = (fs::path(config.daemon.state_dir) / ("outbox-" + r->input.name + ".spool")).string();
    boxes.push_back(std::make_unique<Outbox>(p));
    if (auto s = boxes.back()->open(); !s) {
      log->error("{}: {}; its batches beyond {} held in memory are lost while no server takes them", r->input.name,
                 s.error(), p.memory_batches);
      p.spool_path.clear();
      boxes.back() = std::make_unique<Outbox>(p);
    }
  }
  // The recorded streams: every batch, whatever the outbox could hold.
  std::vector<std::unique_ptr<BatchFileWriter>> recorders(n);
  for (size_t k = 0; k < n && config.daemon.dds_record_batches; ++k) {
    recorders[k] = std::make_unique<BatchFileWriter>();
    const std::string path = (fs::path(config.daemon.state_dir) / ("batches-" + robots[k]->input.name + ".smbt")).string();
    if (auto s = recorders[k]->open(path); !s) log->error("{}: {}: not recorded", robots[k]->input.name, s.error());
  }
  auto record = [&](size_t k, const SegmentBatch& batch, bool end_of_stream) {
    BatchFileWriter* w = recorders[k].get();
    if (w == nullptr || !w->is_open()) return;
    if (const Status s = end_of_stream ? w->end() : w->record(batch); !s) {
      log->error("{}: {}; its recording stops here", robots[k]->input.name, s.error());
      (void)w->close();
    }
  };
  std::vector<wire::SampleThinning> thinning(n);
  const bool thin = config.daemon.dds_samples && config.daemon.dds_samples_once;
  std::vector<bool> ended(n, false), synced(n, false);
  std::vector<uint64_t> incarnation_of(n, 0), published_through(n, 0);
  std::vector<std::string> refusal_of(n);
  wire::OutgoingBatch out;
  BatchMsg msg;
  std::string error;
  bool matched = false;
  int64_t matched_since = 0, progress_ns = now_ns();
  undelivered = 0;
  auto find = [&](const char* name) -> int {
    for (size_t k = 0; k < n; ++k)
      if (robots[k]->input.name == name) return static_cast<int>(k);
    return -1;
  };
  log->info("DDS: waiting for a server to take the batches");
  while (true) {
    const int64_t now = now_ns();
    fleet_heartbeat.store(now, std::memory_order_relaxed);
    const bool stopping = stop_fleet.load(std::memory_order_acquire);
    bool moved = false;
    // Every batch goes into its robot's outbox at once, server or not: the robots' queues stay free.
    for (size_t k = 0; k < n; ++k) {
      Robot& r = *robots[k];
      Outbox& box = *boxes[k];
      while (r.out.try_pop(&msg)) {
        r.wake.ring();  // room for the robot thread
        if (thin) thinning[k].apply(&msg.batch);
        record(k, msg.batch, false);
        if (!box.keep(std::move(msg.batch), false, &error) && power_of_two(box.lost()))
          log->error("{}: {} ({} lost so far)", r.input.name, error, box.lost());
        moved = true;
        progress_ns = now;
      }
      // A replay that has ended, or every robot once the daemon stops: its stream is closed.
      const bool done = (!r.is_live() && r.finished.load(std::memory_order_acquire)) || stopping;
      if (!ended[k] && done && r.out.size() == 0) {
        record(k, SegmentBatch{}, true);
        if (!box.keep(SegmentBatch{}, true, &error)) log->error("{}: {}", r.input.name, error);
        ended[k] = true;
        log->info("{}: end of stream after {} batches", r.input.name, box.last_seq() - 1);
      }
    }
    // What the server holds: forgotten here; a new server's first word rewinds the stream to it.
    fleet->acks.take([&](const void* sample) {
      const auto& a = *static_cast<const segmap_wire_Ack*>(sample);
      const int k = find(a.robot);
      if (k < 0) return;
      Outbox& box = *boxes[static_cast<size_t>(k)];
      // A server that refuses the robot's batches is no progress: they wait for one that takes them.
      if (a.refusal[0] != '\0') {
        if (refusal_of[static_cast<size_t>(k)] != a.refusal) log->error("{}: the server refuses its batches: {}", a.robot, a.refusal);
        refusal_of[static_cast<size_t>(k)] = a.refusal;
        return;
      }
      refusal_of[static_cast<size_t>(k)].clear();
      // A server that acknowledges is alive and has the robot: waiting for it is progress.
      progress_ns = now;
      if (a.incarnation != incarnation_of[static_cast<size_t>(k)]) {
        box.resend_after(a.seq);
        log->info("{}: a server holds its batches through {}: publishing the {} held after them ({} from the spool)",
                  a.robot, a.seq, box.held(), box.on_disk());
        incarnation_of[static_cast<size_t>(k)] = a.incarnation;
        synced[static_cast<size_t>(k)] = true;
        // A new server has none of the samples sent before: each segment's next view brings its own again.
        thinning[static_cast<size_t>(k)] = wire::SampleThinning{};
      } else {
        box.acknowledged(a.seq);
      }
    });
    const bool matched_now = fleet->batches.wait_for_readers(1, 0);
    if (matched_now != matched) {
      log->info(matched_now ? "DDS: a server is taking the batches" : "DDS: no server takes the batches: holding them");
      matched_since = now;
      matched = matched_now;
    }
    if (matched) {
      bool failed = false;
      for (size_t k = 0; k < n && !failed; ++k) {
        Robot& r = *robots[k];
        Outbox& box = *boxes[k];
        if (!synced[k] && now - matched_since > kUnacknowledgedNs) {
          synced[k] = true;
          log->warn("{}: no acknowledgement from the server: publishing from its oldest batch held", r.input.name);
        }
        if (!synced[k]) continue;
        error.clear();
        while (const BatchRecord* rec = box.next(&error)) {
          if (auto s = wire::to_wire(*rec, r.input.name, model.identity, options, &out); !s) {
            log->error("{}: {}", r.input.name, s.error());
            box.published();  // never publishable: skipped (the server takes the next as following a lost one)
            continue;
          }
          // A write waits (bounded) for room at the server; one that fails is tried again.
          if (auto s = fleet->batches.write(&out.message()); !s) {
            log->warn("{}: {}: held, published again later", r.input.name, s.error());
            failed = true;
            break;
          }
          if (rec->seq > published_through[k]) {
            published_through[k] = rec->seq;
            if (!rec->end_of_stream) r.batches.fetch_add(1, std::memory_order_relaxed);
          }
          box.published();
          moved = true;
        }
        if (!error.empty()) log->error("{}: {}", r.input.name, error);
      }
    }
    fleet->corrections.take([&](const void* sample) {
      const auto& c = *static_cast<const segmap_wire_Correction*>(sample);
      for (auto& r : robots)
        if (r->input.name == c.robot) r->corrections.push(Correction{wire::pose_from_wire(c.world_T_odometry), c.time});
    });
    bool delivered = true;
    size_t unacknowledged = 0;
    for (size_t k = 0; k < n; ++k) {
      delivered = delivered && ended[k] && boxes[k]->held() == 0;
      unacknowledged += boxes[k]->held();
    }
    // A replay edge is done when a server holds all of its streams, or when
    // no server has taken any more of them for dds_ack_wait_s.
    const bool all_ended = std::all_of(ended.begin(), ended.end(), [](bool e) { return e; });
    const bool given_up = (stopping || (all_ended && !socket)) && !delivered &&
                          seconds_between(progress_ns, now) > config.daemon.dds_ack_wait_s;
    if (given_up && !undelivered) {
      undelivered = unacknowledged;
      log->error("DDS: {} batches were not acknowledged by a server within {} s: not delivered", unacknowledged,
                 config.daemon.dds_ack_wait_s);
    }
    if ((delivered || given_up) && !socket) localization_idle_done.store(true, std::memory_order_release);
    if (stopping && (delivered || given_up)) break;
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
  // Views an edge sent without their sample (dds_samples_once) get their segment's last one.
  std::vector<wire::SampleCache> samples(robots.size());
  std::vector<bool> ended(robots.size(), false);
  auto find = [&](const char* name) -> int {
    for (size_t k = 0; k < robots.size(); ++k)
      if (robots[k]->remote && robots[k]->input.name == name) return static_cast<int>(k);
    return -1;
  };
  // A robot that is neither a [[robot]] nor announced yet: announced now, where there is room.
  auto find_or_announce = [&](const char* name) -> int {
    if (const int k = find(name); k >= 0) return k;
    if (!announceable(name) || !announce_robot(name)) return -1;
    pending.emplace_back();
    samples.emplace_back();
    ended.push_back(false);
    return static_cast<int>(robots.size() - 1);
  };
  int64_t last_acks = 0;
  while (!stop_fleet.load(std::memory_order_acquire)) {
    fleet_heartbeat.store(now_ns(), std::memory_order_relaxed);
    if (now_ns() - last_acks >= kAckPeriodNs) {
      publish_acks();
      last_acks = now_ns();
    }
    fleet->batches.wait_for_data(0.02);
    fleet->batches.take([&](const void* sample) {
      const auto& m = *static_cast<const segmap_wire_SegmentBatch*>(sample);
      const int k = find_or_announce(m.robot);
      if (k < 0) {
        wire_unknown_robot.fetch_add(1, std::memory_order_relaxed);
        if (std::find(unknown_logged.begin(), unknown_logged.end(), m.robot) == unknown_logged.end()) {
          unknown_logged.emplace_back(m.robot);
          log->warn("DDS: batches of robot '{}', which this server has no [[robot]] for and cannot announce "
                    "(a name of printable characters without quotes or backslashes, within daemon.dds_max_robots {}): "
                    "ignored", m.robot, config.daemon.dds_max_robots);
        }
        return;
      }
      Robot& r = *robots[static_cast<size_t>(k)];
      if (const std::string why = identity_refusal("robot '" + r.input.name + "'", wire::identity_of(m), model.identity,
                                                   "this server");
          !why.empty()) {
        if (wire_refused.fetch_add(1, std::memory_order_relaxed) == 0) log->error("DDS: {}", why);
        r.refusal = why;
        return;
      }
      r.refusal.clear();
      // The stream's order: a repeat (an edge resending, or replaying again
      // after its restart) is dropped; so is a batch ahead of one still
      // coming (the edge sends again from the gap after a server restart);
      // batches the edge says are gone are counted lost.
      if (m.seq <= r.wire_seq) {
        wire_repeats.fetch_add(1, std::memory_order_relaxed);
        return;
      }
      if (m.seq != r.wire_seq + 1) {
        if (m.follows > r.wire_seq) {
          if (power_of_two(wire_ahead.fetch_add(1, std::memory_order_relaxed) + 1))
            log->info("{}: batch {} ahead of {} still coming: dropped until its edge sends from there", r.input.name,
                      m.seq, r.wire_seq + 1);
          return;
        }
        const uint64_t gone = m.seq - r.wire_seq - 1;
        wire_lost.fetch_add(gone, std::memory_order_relaxed);
        log->warn("{}: batches {} to {} are lost (its edge could not hold them)", r.input.name, r.wire_seq + 1, m.seq - 1);
      }
      // Taken, whatever follows: one refused below would be refused again.
      const uint64_t before = r.wire_seq;
      r.wire_seq = m.seq;
      if (m.end_of_stream) {
        ended[static_cast<size_t>(k)] = true;
        r.end_seq = m.seq;
        r.end_after = before;
        log->info("{}: end of stream after {} batches", r.input.name, m.seq - 1);
        return;
      }
      BatchMsg msg;
      msg.wire_seq = m.seq;
      if (auto s = wire::from_wire(m, r.id, &msg.batch); !s) {
        wire_refused.fetch_add(1, std::memory_order_relaxed);
        log->error("DDS: {}", s.error());
        return;
      }
      samples[static_cast<size_t>(k)].fill(&msg.batch);
      ended[static_cast<size_t>(k)] = false;  // a stream that goes on after its end (its edge began again)
      r.end_seq = 0;
      r.connections.store(1, std::memory_order_relaxed);
      msg.arrived_ns = msg.enqueued_ns = now_ns();
      msg.sent_ns = sent_on_this_clock(m.sent_unix_ns, msg.arrived_ns);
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

std::vector<StreamPosition> Daemon::Impl::stream_positions() const {
  std::vector<StreamPosition> out;
  for (const auto& r : robots)
    if (r->remote) out.push_back({r->input.name, r->id, r->applied_seq});
  return out;
}

void Daemon::Impl::publish_acks() {
  const bool snapshots_kept = config.daemon.snapshot_interval_s > 0;
  for (const auto& r : robots) {
    if (!r->remote) continue;
    segmap_wire_Ack a{};
    std::snprintf(a.robot, sizeof a.robot, "%s", r->input.name.c_str());
    a.incarnation = incarnation;
    a.seq = snapshots_kept ? r->persisted_seq.load(std::memory_order_acquire) : r->wire_seq;
    std::snprintf(a.refusal, sizeof a.refusal, "%s", r->refusal.c_str());
    // Every batch before its end of stream held: the end too.
    if (r->end_seq != 0 && a.seq >= r->end_after) a.seq = r->end_seq;
    if (auto s = fleet->acks.write(&a); !s) log->warn("{}: {}", r->input.name, s.error());
  }
}

}  // namespace segmap::daemon
