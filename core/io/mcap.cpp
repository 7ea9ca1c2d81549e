#include "core/io/mcap.hpp"

#include <fcntl.h>
#include <lz4frame.h>
#include <unistd.h>
#include <zstd.h>

#include <cerrno>
#include <cstring>
#include <string_view>

#include "segmap/format/envelope.hpp"

namespace segmap::io::mcap {

struct OpenFile {
  int fd = -1;
  uint64_t size = 0;
  int64_t cached_chunk = -1;
  std::string cached;  // that chunk's decompressed records
  ~OpenFile() {
    if (fd >= 0) ::close(fd);
  }
};

namespace {

constexpr char kMagic[] = "\x89MCAP0\r\n";
constexpr size_t kMagicBytes = 8;
constexpr size_t kRecordHeaderBytes = 9;  // opcode u8, length u64
// A chunk claiming more than this is corrupt rather than large: rosbag2 and
// the MCAP writers cut chunks at a few MB.
constexpr uint64_t kMaxChunkBytes = 1ull << 30;

enum Opcode : uint8_t {
  kHeader = 0x01, kFooter = 0x02, kSchema = 0x03, kChannel = 0x04, kMessage = 0x05, kChunk = 0x06, kDataEnd = 0x0F,
};

std::string at(const std::string& path, uint64_t offset) { return path + ": offset " + std::to_string(offset) + ": "; }

// Reads the fields of one record's content, refusing to run past it.
struct Fields {
  std::string_view bytes;
  size_t pos = 0;
  bool ok = true;

  bool take(void* out, size_t n) {
    if (!ok || bytes.size() - pos < n) return ok = false;
    std::memcpy(out, bytes.data() + pos, n);
    pos += n;
    return true;
  }
  template <typename T>
  T number() {
    T v{};
    take(&v, sizeof v);  // MCAP is little-endian, as every x86-64 host
    return v;
  }
  std::string_view view(uint64_t n) {
    if (!ok || bytes.size() - pos < n) { ok = false; return {}; }
    std::string_view v = bytes.substr(pos, n);
    pos += n;
    return v;
  }
  std::string string() { return std::string(view(number<uint32_t>())); }
  std::string_view rest() { return view(bytes.size() - pos); }
};

Status read_at(const OpenFile& f, const std::string& path, uint64_t offset, uint64_t n, std::string* out) {
  out->resize(n);
  uint64_t done = 0;
  while (done < n) {
    const ssize_t got = ::pread(f.fd, out->data() + done, n - done, static_cast<off_t>(offset + done));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0)
      return Error{at(path, offset + done) + (got < 0 ? std::strerror(errno) : std::string("unexpected end of file"))};
    done += static_cast<uint64_t>(got);
  }
  return {};
}

Status decompress(const Chunk& c, std::string_view in, const std::string& path, std::string* out) {
  const std::string where = at(path, c.record_offset) + "chunk: ";
  const auto claimed = [&](uint64_t n) {
    return where + "uncompressed records of " + std::to_string(n) + " bytes, the chunk says " +
           std::to_string(c.uncompressed_size);
  };
  // Sizes are checked before anything is allocated: a damaged size field
  // must not cost a gigabyte.
  if (c.compression.empty()) {
    if (in.size() != c.uncompressed_size) return Error{claimed(in.size())};
    out->assign(in);
    return {};
  }
  if (c.compression == "zstd") {
    const unsigned long long framed = ZSTD_getFrameContentSize(in.data(), in.size());
    if (framed == ZSTD_CONTENTSIZE_ERROR) return Error{where + "zstd: not a zstd frame"};
    if (framed != ZSTD_CONTENTSIZE_UNKNOWN && framed != c.uncompressed_size) return Error{claimed(framed)};
    out->resize(c.uncompressed_size);
    const size_t n = ZSTD_decompress(out->data(), out->size(), in.data(), in.size());
    if (ZSTD_isError(n)) return Error{where + "zstd: " + ZSTD_getErrorName(n)};
    if (n != c.uncompressed_size) return Error{claimed(n)};
    return {};
  }
  // LZ4 compresses at most 255:1.
  if (c.compression == "lz4" && c.uncompressed_size > 255 * static_cast<uint64_t>(in.size()) + 65536)
    return Error{where + "lz4 records of " + std::to_string(in.size()) + " bytes cannot hold the " +
                 std::to_string(c.uncompressed_size) + " bytes the chunk says"};
  if (c.compression == "lz4") {
    out->resize(c.uncompressed_size);
    LZ4F_dctx* dctx = nullptr;
    if (LZ4F_isError(LZ4F_createDecompressionContext(&dctx, LZ4F_VERSION))) return Error{where + "lz4: out of memory"};
    size_t src_done = 0, dst_done = 0, hint = 1;
    while (hint != 0 && src_done < in.size()) {
      size_t dst_n = out->size() - dst_done, src_n = in.size() - src_done;
      hint = LZ4F_decompress(dctx, out->data() + dst_done, &dst_n, in.data() + src_done, &src_n, nullptr);
      if (LZ4F_isError(hint)) {
        const std::string why = LZ4F_getErrorName(hint);
        LZ4F_freeDecompressionContext(dctx);
        return Error{where + "lz4: " + why};
      }
      if (dst_n == 0 && src_n == 0) break;  // the output is full but the frame goes on
      src_done += src_n;
      dst_done += dst_n;
    }
    LZ4F_freeDecompressionContext(dctx);
    if (hint != 0 || dst_done != c.uncompressed_size)
      return Error{where + "lz4 frame " + (hint != 0 ? "cut short" : "of the wrong size") + ": " +
                   std::to_string(dst_done) + " bytes, the chunk says " + std::to_string(c.uncompressed_size)};
    return {};
  }
  return Error{where + "compression '" + c.compression + "' (this build reads lz4, zstd and uncompressed chunks)"};
}

// Schema, Channel and Message records, loose or inside a chunk. `chunk` < 0:
// loose, and `data_offset` is the content's offset in the file; else the
// offset within the chunk's records.
Status index_record(File& f, uint8_t op, std::string_view content, uint64_t record_offset, int64_t chunk,
                    uint64_t data_offset) {
  Fields r{content};
  const std::string where = at(f.path, record_offset);
  switch (op) {
    case kSchema: {
      const auto id = r.number<uint16_t>();
      Schema s{r.string(), r.string()};
      r.view(r.number<uint32_t>());
      if (!r.ok) return Error{where + "schema record cut short"};
      if (id == 0) return Error{where + "schema id 0 (reserved for 'no schema')"};
      f.schemas[id] = std::move(s);
      return {};
    }
    case kChannel: {
      const auto id = r.number<uint16_t>();
      Channel c;
      c.schema_id = r.number<uint16_t>();
      c.topic = r.string();
      c.message_encoding = r.string();
      r.view(r.number<uint32_t>());  // metadata
      if (!r.ok) return Error{where + "channel record cut short"};
      if (c.schema_id != 0 && !f.schemas.count(c.schema_id))
        return Error{where + "channel '" + c.topic + "' names schema " + std::to_string(c.schema_id) +
                     ", which no schema record defined before it"};
      f.channels[id] = std::move(c);
      return {};
    }
    case kMessage: {
      MessageRef m;
      m.channel = r.number<uint16_t>();
      r.number<uint32_t>();  // sequence
      m.log_time_ns = r.number<uint64_t>();
      r.number<uint64_t>();  // publish time
      if (!r.ok) return Error{where + "message record cut short"};
      if (!f.channels.count(m.channel))
        return Error{where + "message on channel " + std::to_string(m.channel) +
                     ", which no channel record defined before it"};
      m.chunk = chunk;
      m.offset = data_offset + r.pos;
      m.size = content.size() - r.pos;
      m.record_offset = record_offset;
      f.messages.push_back(m);
      return {};
    }
    default:
      return {};  // indexes, attachments, metadata, and opcodes of later versions: skipped, as the spec asks
  }
}

Status index_chunk(File& f, std::string_view content, uint64_t record_offset) {
  Fields r{content};
  Chunk c;
  c.record_offset = record_offset;
  r.number<uint64_t>();  // message start time
  r.number<uint64_t>();  // message end time
  c.uncompressed_size = r.number<uint64_t>();
  c.uncompressed_crc = r.number<uint32_t>();
  c.compression = r.string();
  c.records_size = r.number<uint64_t>();
  const size_t records_at = r.pos;
  const std::string_view records = r.view(c.records_size);
  const std::string where = at(f.path, record_offset);
  if (!r.ok) return Error{where + "chunk record cut short"};
  if (c.uncompressed_size > kMaxChunkBytes)
    return Error{where + "chunk of " + std::to_string(c.uncompressed_size) + " bytes uncompressed (corrupt?)"};
  c.records_offset = record_offset + kRecordHeaderBytes + records_at;
  std::string plain;
  auto s = decompress(c, records, f.path, &plain);
  if (!s) return s;
  if (c.uncompressed_crc != 0) {
    const uint32_t crc = format::crc32(plain.data(), plain.size());
    if (crc != c.uncompressed_crc)
      return Error{where + "chunk CRC-32 " + std::to_string(crc) + " does not match the recorded " +
                   std::to_string(c.uncompressed_crc) + " (damaged bytes)"};
  }
  const auto chunk = static_cast<int64_t>(f.chunks.size());
  f.chunks.push_back(c);
  uint64_t pos = 0;
  while (pos < plain.size()) {
    Fields h{std::string_view(plain).substr(pos)};
    const auto op = h.number<uint8_t>();
    const auto len = h.number<uint64_t>();
    if (!h.ok || len > plain.size() - pos - kRecordHeaderBytes)
      return Error{where + "chunk: the record at byte " + std::to_string(pos) + " of its records runs past its end"};
    s = index_record(f, op, std::string_view(plain).substr(pos + kRecordHeaderBytes, len), record_offset, chunk,
                     pos + kRecordHeaderBytes);
    if (!s) return s;
    pos += kRecordHeaderBytes + len;
  }
  return {};
}

}  // namespace

std::string File::schema_of(uint16_t channel) const {
  auto c = channels.find(channel);
  if (c == channels.end()) return {};
  auto s = schemas.find(c->second.schema_id);
  return s == schemas.end() ? std::string() : s->second.name;
}

Result<File> open(const std::string& path) {
  File f;
  f.path = path;
  f.open = std::make_shared<OpenFile>();
  OpenFile& o = *f.open;
  o.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (o.fd < 0) return Error{path + ": " + std::strerror(errno)};
  const off_t end = ::lseek(o.fd, 0, SEEK_END);
  if (end < 0) return Error{path + ": " + std::strerror(errno)};
  o.size = static_cast<uint64_t>(end);
  std::string bytes;
  if (o.size < 2 * kMagicBytes + kRecordHeaderBytes) return Error{path + ": " + std::to_string(o.size) + " bytes: not an MCAP recording"};
  auto s = read_at(o, path, 0, kMagicBytes, &bytes);
  if (!s) return Error{s.error()};
  if (bytes != std::string_view(kMagic, kMagicBytes)) return Error{path + ": not an MCAP recording (no MCAP magic at offset 0)"};
  uint32_t crc = format::crc32(bytes.data(), bytes.size());
  s = read_at(o, path, o.size - kMagicBytes, kMagicBytes, &bytes);
  if (!s) return Error{s.error()};
  if (bytes != std::string_view(kMagic, kMagicBytes))
    return Error{at(path, o.size - kMagicBytes) + "no closing MCAP magic: the recording is truncated (" +
                 std::to_string(o.size) + " bytes)"};
  const uint64_t data_end = o.size - kMagicBytes;
  uint64_t pos = kMagicBytes;
  std::string head, content;
  bool first = true;
  while (true) {
    if (pos + kRecordHeaderBytes > data_end)
      return Error{at(path, pos) + "the data section ends without a data-end record: the recording is truncated"};
    s = read_at(o, path, pos, kRecordHeaderBytes, &head);
    if (!s) return Error{s.error()};
    const auto op = static_cast<uint8_t>(head[0]);
    uint64_t len = 0;
    std::memcpy(&len, head.data() + 1, 8);
    if (len > data_end - pos - kRecordHeaderBytes)
      return Error{at(path, pos) + "a record (opcode " + std::to_string(op) + ") of " + std::to_string(len) +
                   " bytes runs past the end of the file: the recording is truncated"};
    if (first && op != kHeader) return Error{at(path, pos) + "the first record is not a header (opcode " + std::to_string(op) + ")"};
    first = false;
    s = read_at(o, path, pos + kRecordHeaderBytes, len, &content);
    if (!s) return Error{s.error()};
    if (op == kDataEnd) {
      Fields r{content};
      const auto recorded = r.number<uint32_t>();
      if (recorded != 0 && recorded != crc)
        return Error{at(path, pos) + "data section CRC-32 " + std::to_string(crc) + " does not match the recorded " +
                     std::to_string(recorded) + " (damaged bytes)"};
      break;
    }
    if (op == kFooter) break;  // no data-end record (a writer of the spec's drafts): nothing more to index
    crc = format::crc32(head.data(), head.size(), crc);
    crc = format::crc32(content.data(), content.size(), crc);
    if (op == kHeader) {
      Fields r{content};
      f.profile = r.string();
      if (!r.ok) return Error{at(path, pos) + "header record cut short"};
    } else if (op == kChunk) {
      s = index_chunk(f, content, pos);
    } else {
      s = index_record(f, op, content, pos, -1, pos + kRecordHeaderBytes);
    }
    if (!s) return Error{s.error()};
    pos += kRecordHeaderBytes + len;
  }
  return f;
}

Result<std::string> read_message(const File& file, const MessageRef& m) {
  OpenFile& o = *file.open;
  std::string out;
  if (m.chunk < 0) {
    auto s = read_at(o, file.path, m.offset, m.size, &out);
    if (!s) return Error{s.error()};
    return out;
  }
  if (o.cached_chunk != m.chunk) {
    const Chunk& c = file.chunks.at(static_cast<size_t>(m.chunk));
    std::string packed;
    auto s = read_at(o, file.path, c.records_offset, c.records_size, &packed);
    if (!s) return Error{s.error()};
    o.cached_chunk = -1;
    s = decompress(c, packed, file.path, &o.cached);
    if (!s) return Error{s.error()};
    o.cached_chunk = m.chunk;
  }
  if (m.offset + m.size > o.cached.size()) return Error{at(file.path, m.record_offset) + "message outside its chunk"};
  return o.cached.substr(m.offset, m.size);
}

}  // namespace segmap::io::mcap
