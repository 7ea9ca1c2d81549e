#include "daemon/outbox.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "core/common/files.hpp"

namespace segmap::daemon {

Outbox::~Outbox() {
  if (fd_ >= 0) {
    ::close(fd_);
    ::unlink(params_.spool_path.c_str());
  }
}

Status Outbox::open() {
  if (params_.spool_path.empty()) return Status::Ok();
  std::string why;
  if (!ensure_parent_directory(params_.spool_path, &why, nullptr)) return Error{why};
  fd_ = ::open(params_.spool_path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd_ < 0) return Error{params_.spool_path + ": cannot create the outbox spool: " + std::strerror(errno)};
  return Status::Ok();
}

bool Outbox::keep(SegmentBatch&& batch, bool end_of_stream, std::string* error) {
  BatchRecord r;
  r.seq = next_seq_++;
  r.follows = last_kept_;
  r.end_of_stream = end_of_stream;
  r.batch = std::move(batch);
  Entry e;
  e.seq = r.seq;
  if (in_memory_ < params_.memory_batches) {
    e.memory = std::move(r);
    ++in_memory_;
  } else {
    const std::string bytes = encode_batch_record(r);
    if (fd_ < 0 || file_bytes_ + bytes.size() > params_.disk_bytes) {
      ++lost_;
      *error = "outbox full (" + std::to_string(in_memory_) + " batches in memory" +
               (fd_ < 0 ? std::string(", no spool") : ", " + std::to_string(file_bytes_) + " bytes spooled") +
               "): batch " + std::to_string(r.seq) + " lost";
      return false;
    }
    // Written at the file's end; a short write (a full disk) loses this batch only.
    if (::pwrite(fd_, bytes.data(), bytes.size(), static_cast<off_t>(file_bytes_)) != static_cast<ssize_t>(bytes.size())) {
      ++lost_;
      *error = params_.spool_path + ": cannot spool batch " + std::to_string(r.seq) + ": " + std::strerror(errno);
      return false;
    }
    e.offset = file_bytes_;
    e.length = static_cast<uint32_t>(bytes.size());
    file_bytes_ += bytes.size();
    ++disk_entries_;
  }
  last_kept_ = e.seq;
  held_.push_back(std::move(e));
  return true;
}

const BatchRecord* Outbox::next(std::string* error) {
  if (cursor_ >= held_.size()) return nullptr;
  Entry& e = held_[cursor_];
  const BatchRecord* r = nullptr;
  if (e.memory) {
    r = &*e.memory;
  } else {
    std::string bytes(e.length, '\0');
    if (::pread(fd_, bytes.data(), e.length, static_cast<off_t>(e.offset)) != static_cast<ssize_t>(e.length)) {
      *error = params_.spool_path + ": batch " + std::to_string(e.seq) + " cannot be read back at offset " +
               std::to_string(e.offset) + ": " + (errno ? std::strerror(errno) : "cut off");
      return nullptr;
    }
    size_t end = 0;
    // The spool's own record at offset 0 of what was read: errors name the file and the batch.
    if (auto s = decode_batch_record(bytes, 0, params_.spool_path + " (batch " + std::to_string(e.seq) + ")", &from_disk_, &end);
        !s) {
      *error = s.error();
      return nullptr;
    }
    r = &from_disk_;
  }
  // The oldest held: whatever came before it is at the server or gone.
  if (cursor_ == 0 && r->follows > acked_) {
    if (r != &from_disk_) from_disk_ = *r;
    from_disk_.follows = acked_;
    r = &from_disk_;
  }
  return r;
}

void Outbox::published() {
  if (cursor_ < held_.size()) ++cursor_;
}

void Outbox::forget_front() {
  Entry& e = held_.front();
  if (e.memory) {
    --in_memory_;
  } else if (--disk_entries_ == 0 && fd_ >= 0) {
    // Nothing left on disk: the spool starts over (it only ever grows otherwise).
    if (::ftruncate(fd_, 0) == 0) file_bytes_ = 0;
  }
  held_.pop_front();
  if (cursor_ > 0) --cursor_;
}

void Outbox::acknowledged(uint64_t seq) {
  acked_ = std::max(acked_, seq);
  while (!held_.empty() && held_.front().seq <= seq) forget_front();
}

void Outbox::resend_after(uint64_t seq) {
  acked_ = seq;
  while (!held_.empty() && held_.front().seq <= seq) forget_front();
  cursor_ = 0;
}

}  // namespace segmap::daemon
