#include "daemon/snapshots.hpp"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <system_error>

#include "core/common/files.hpp"

namespace segmap::daemon {
namespace fs = std::filesystem;
namespace {

constexpr const char* kPrefix = "snapshot-";
constexpr const char* kSuffix = ".segmap";

// "snapshot-00000012.segmap" -> 12; false for anything else.
bool parse_name(const std::string& name, uint64_t* seq) {
  const std::string p = kPrefix, s = kSuffix;
  if (name.size() <= p.size() + s.size() || name.compare(0, p.size(), p) != 0 ||
      name.compare(name.size() - s.size(), s.size(), s) != 0)
    return false;
  const char* b = name.data() + p.size();
  const char* e = name.data() + name.size() - s.size();
  auto [ptr, ec] = std::from_chars(b, e, *seq);
  return ec == std::errc() && ptr == e;
}

}  // namespace

SnapshotStore::SnapshotStore(std::string dir, int keep) : dir_(std::move(dir)), keep_(std::max(1, keep)) {}

Status SnapshotStore::open() {
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec) return Error{dir_ + ": cannot create the state directory: " + ec.message()};
  for (const auto& e : fs::directory_iterator(dir_, ec)) {
    const std::string name = e.path().filename().string();
    // write_file_atomically's temp files: ".<target>.tmp-<pid>-<tid>".
    if (name.rfind(std::string(".") + kPrefix, 0) == 0 && name.find(".tmp-") != std::string::npos)
      fs::remove(e.path(), ec);
  }
  if (ec) return Error{dir_ + ": " + ec.message()};
  const auto files = list();
  if (!files.empty()) next_seq_ = files.front().seq + 1;
  return Status::Ok();
}

std::vector<SnapshotFile> SnapshotStore::list() const {
  std::vector<SnapshotFile> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir_, ec)) {
    uint64_t seq = 0;
    if (e.is_regular_file(ec) && parse_name(e.path().filename().string(), &seq)) out.push_back({seq, e.path().string()});
  }
  std::sort(out.begin(), out.end(), [](const SnapshotFile& a, const SnapshotFile& b) { return a.seq > b.seq; });
  return out;
}

Result<SnapshotFile> SnapshotStore::write(const std::string& map_bytes) {
  char name[64];
  std::snprintf(name, sizeof name, "%s%08llu%s", kPrefix, static_cast<unsigned long long>(next_seq_), kSuffix);
  SnapshotFile f{next_seq_, (fs::path(dir_) / name).string()};
  // The state directory removed while running: made again, so writing resumes.
  std::string why;
  if (!ensure_parent_directory(f.path, &why, &f.made_directory)) return Error{why};
  auto s = write_file_atomically(f.path, map_bytes, true);
  if (!s) return Error{s.error()};
  ++next_seq_;
  // Only after the new one is durable do old ones go.
  const auto files = list();
  std::error_code ec;
  for (size_t i = static_cast<size_t>(keep_); i < files.size(); ++i) fs::remove(files[i].path, ec);
  return f;
}

LoadedSnapshot SnapshotStore::load_newest(Localizer* localizer) {
  LoadedSnapshot out;
  for (const auto& f : list()) {
    auto bytes = read_file(f.path);
    if (!bytes) {
      out.rejected.push_back(bytes.error());
      continue;
    }
    auto s = localizer->deserialize(*bytes, f.path);
    if (s) {
      out.found = true;
      out.file = f;
      return out;
    }
    // Only a refused load asks whether another descriptor made it (a start checksums each file once).
    if (auto made_by = read_map_descriptor(*bytes, f.path); made_by) {
      out.foreign = identity_refusal(f.path, *made_by, localizer->descriptor(), "this configuration");
      if (!out.foreign.empty()) return out;
    }
    out.rejected.push_back(s.error());
  }
  return out;
}

}  // namespace segmap::daemon
