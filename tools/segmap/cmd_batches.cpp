// segmap batches: what a recorded batch stream (an edge's dds_record_batches,
// core/io/batch_file.hpp) holds, checked record by record.
#include <cstdio>
#include <set>

#include "core/common/json.hpp"
#include "core/io/batch_file.hpp"
#include "tools/segmap/cli.hpp"

namespace segmap::cli {
namespace {

int run_batches(const std::vector<std::string>& files, const std::map<std::string, std::string>& opt) {
  if (files.empty()) return usage_error("batches", "no recorded stream given");
  JsonWriter j;
  j.begin_object().key("streams").begin_array();
  int rc = 0;
  for (const auto& path : files) {
    std::vector<BatchRecord> records;
    const Status read = read_batch_file(path, &records);
    if (!read) {
      std::fprintf(stderr, "segmap batches: %s\n", read.error().c_str());
      rc = 1;
    }
    uint64_t views = 0, merges = 0, retired = 0, lost = 0, out_of_order = 0, samples = 0;
    std::set<SegmentId> segments;
    bool ended = false;
    for (size_t i = 0; i < records.size(); ++i) {
      const BatchRecord& r = records[i];
      if (i > 0 && r.seq <= records[i - 1].seq) ++out_of_order;
      if (i > 0 && r.follows > records[i - 1].seq) ++out_of_order;
      lost += i == 0 ? r.seq - 1 : (r.seq > records[i - 1].seq + 1 ? r.seq - records[i - 1].seq - 1 : 0);
      ended = r.end_of_stream;
      views += r.batch.described.size();
      merges += r.batch.merges.size();
      retired += r.batch.retired.size();
      for (const auto& v : r.batch.described) {
        segments.insert(v.id);
        samples += v.sample.size();
      }
    }
    const double span = records.size() > 1 ? records[records.size() - (ended ? 2 : 1)].batch.time - records.front().batch.time : 0;
    j.begin_object().key("file").value(path).key("whole").value(read.ok());
    if (!read) j.key("error").value(read.error());
    j.key("records").value(static_cast<uint64_t>(records.size()));
    if (!records.empty()) {
      j.key("first_seq").value(records.front().seq).key("last_seq").value(records.back().seq);
      j.key("robot_id").value(static_cast<int64_t>(records.front().batch.robot));
    }
    j.key("lost").value(lost).key("out_of_order").value(out_of_order).key("end_of_stream").value(ended);
    j.key("time_span_s").value(span).key("views").value(views).key("segments").value(static_cast<uint64_t>(segments.size()));
    j.key("merges").value(merges).key("retired").value(retired).key("sample_points").value(samples);
    j.end_object();
    std::fprintf(stderr, "segmap batches: %s: %zu batches over %.1f s, %llu views of %zu segments, %llu lost%s%s\n",
                 path.c_str(), records.size(), span, static_cast<unsigned long long>(views), segments.size(),
                 static_cast<unsigned long long>(lost), ended ? ", ended" : ", not ended",
                 out_of_order ? ", OUT OF ORDER" : "");
    if (out_of_order) rc = 1;
  }
  j.end_array().end_object();
  if (!emit_report("batches", opt, j.str() + "\n")) return 1;
  return rc;
}

}  // namespace

const Command& batches_command() {
  static const Command cmd{
      "batches",
      "batches FILE.smbt... [--json out.json]",
      "What recorded batch streams (an edge's `daemon.dds_record_batches`) hold: batches, their seq and\n"
      "losses, whether the stream ended, views, segments, merges, retirements. Every record is checked\n"
      "(envelope, CRC, values); a cut or damaged one is named with its offset and ends that file (exit 1).",
      {{"--json", true, "write the report here"}},
      run_batches};
  return cmd;
}

}  // namespace segmap::cli
