#include "ts/io/recording.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <limits>
#include <new>

#include "ts/core/errno_text.hpp"
#include "ts/io/crc32.hpp"
#include "ts/io/errors.hpp"

namespace ts::io {
namespace {

constexpr std::size_t kFileHeaderBytes = 16;  // magic + metadata bytes + metadata CRC
constexpr std::size_t kChunkHeaderBytes = 32;
constexpr std::size_t kRecordHeaderBytes = 16;
constexpr std::size_t kIndexEntryBytes = 28;
constexpr std::size_t kTrailerBytes = 16;
constexpr char kChunkMagic[4] = {'T', 'S', 'C', 'K'};
constexpr char kIndexMagic[4] = {'T', 'S', 'I', 'X'};
constexpr char kTrailerMagic[8] = {'T', 'S', 'E', 'N', 'D', 0, 0, 0};
/// A chunk's payload is at most this (a bound for a corrupt length, far above any real chunk).
constexpr std::uint32_t kMaxPayloadBytes = 1u << 30;

void put_u16(std::vector<std::uint8_t>& b, std::uint16_t v) {
  b.push_back(static_cast<std::uint8_t>(v));
  b.push_back(static_cast<std::uint8_t>(v >> 8));
}
void put_u32(std::vector<std::uint8_t>& b, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void put_u64(std::vector<std::uint8_t>& b, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) b.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
std::uint16_t get_u16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | static_cast<unsigned>(p[1]) << 8);
}
std::uint32_t get_u32(const std::uint8_t* p) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = v << 8 | p[i];
  return v;
}
std::uint64_t get_u64(const std::uint8_t* p) {
  std::uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = v << 8 | p[i];
  return v;
}

std::string os_error() { return ts::errno_text(errno).c_str(); }

/// Reads exactly n bytes at `offset`; false at end of file or on an error.
bool pread_all(int fd, std::uint8_t* p, std::size_t n, std::uint64_t offset) {
  while (n > 0) {
    const ssize_t r = ::pread(fd, p, n, static_cast<off_t>(offset));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    p += r;
    n -= static_cast<std::size_t>(r);
    offset += static_cast<std::uint64_t>(r);
  }
  return true;
}

}  // namespace

RecordingWriter::RecordingWriter(const std::string& path, const nlohmann::json& meta, RecordingOptions options)
    : path_(path), options_(options) {
  if (!meta.is_object()) throw InputError("recording '" + path + "': the metadata must be a JSON object");
  if (options_.chunk_bytes == 0 || options_.chunk_bytes > kMaxPayloadBytes / 2 || options_.chunk_ns <= 0) {
    throw InputError("recording '" + path + "': chunk size must be 1 byte to 512 MiB and the span positive");
  }
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw InputError("recording '" + path + "': cannot create it: " + os_error());
  const std::string text = meta.dump();
  std::vector<std::uint8_t> header(kRecordingMagic, kRecordingMagic + 8);
  put_u32(header, static_cast<std::uint32_t>(text.size()));
  put_u32(header, crc32_bzip2({reinterpret_cast<const std::uint8_t*>(text.data()), text.size()}));
  header.insert(header.end(), text.begin(), text.end());
  if (!write_all(header.data(), header.size(), "the header")) {
    ::close(fd_);
    fd_ = -1;
    throw InputError(error_);
  }
  chunk_.reserve(std::min<std::size_t>(options_.chunk_bytes + (1u << 20), std::size_t{64} << 20));
}

RecordingWriter::~RecordingWriter() { (void)close(); }

bool RecordingWriter::write_all(const std::uint8_t* p, std::size_t n, const char* what) noexcept {
  if (!error_.empty()) return false;
  while (n > 0) {
    const ssize_t r = ::write(fd_, p, n);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) {
      error_ = "recording '" + path_ + "': cannot write " + what + ": " + (r < 0 ? os_error() : "no space written") +
               " (disk full?)";
      return false;
    }
    p += r;
    n -= static_cast<std::size_t>(r);
    offset_ += static_cast<std::uint64_t>(r);
  }
  return true;
}

bool RecordingWriter::write_chunk(const char magic[4], const std::vector<std::uint8_t>& payload, std::uint32_t records,
                                  std::int64_t first_ns, std::int64_t last_ns, const char* what) noexcept {
  if (!error_.empty()) return false;
  std::array<std::uint8_t, kChunkHeaderBytes> h{};
  auto store = [&](std::size_t at, std::uint64_t v, int bytes) {
    for (int i = 0; i < bytes; ++i) h[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
  };
  std::memcpy(h.data(), magic, 4);
  store(4, payload.size(), 4);
  store(8, records, 4);
  store(12, crc32_bzip2(payload), 4);
  store(16, static_cast<std::uint64_t>(first_ns), 8);
  store(24, static_cast<std::uint64_t>(last_ns), 8);
  // Header and payload in one writev (no copy of the payload): the chunk is in the file whole or,
  // after a crash, cut; a short write goes on with the rest.
  iovec iov[2] = {{h.data(), h.size()}, {const_cast<std::uint8_t*>(payload.data()), payload.size()}};
  ssize_t r;
  do {
    r = ::writev(fd_, iov, payload.empty() ? 1 : 2);
  } while (r < 0 && errno == EINTR);
  if (r < 0) {
    error_ = "recording '" + path_ + "': cannot write " + what + ": " + os_error() + " (disk full?)";
    return false;
  }
  const auto done = static_cast<std::size_t>(r);
  offset_ += done;
  if (done < h.size()) {
    return write_all(h.data() + done, h.size() - done, what) && write_all(payload.data(), payload.size(), what);
  }
  const std::size_t rest = done - h.size();
  return rest >= payload.size() || write_all(payload.data() + rest, payload.size() - rest, what);
}

bool RecordingWriter::add(std::uint16_t type, std::int64_t t_ns, std::span<const std::uint8_t> bytes) noexcept {
  if (fd_ < 0 || !error_.empty()) return false;
  if (bytes.size() > kMaxPayloadBytes / 2) {
    error_ = "recording '" + path_ + "': a record of " + std::to_string(bytes.size()) + " bytes is too large";
    return false;
  }
  if (chunk_records_ > 0 && (chunk_.size() + kRecordHeaderBytes + bytes.size() > options_.chunk_bytes ||
                             t_ns - chunk_first_ns_ >= options_.chunk_ns)) {
    if (!flush()) return false;
  }
  try {
    if (chunk_records_ == 0) chunk_first_ns_ = t_ns;
    chunk_last_ns_ = std::max(chunk_records_ == 0 ? t_ns : chunk_last_ns_, t_ns);
    put_u16(chunk_, type);
    put_u16(chunk_, 0);
    put_u32(chunk_, static_cast<std::uint32_t>(bytes.size()));
    put_u64(chunk_, static_cast<std::uint64_t>(t_ns));
    chunk_.insert(chunk_.end(), bytes.begin(), bytes.end());
  } catch (const std::bad_alloc&) {
    error_ = "recording '" + path_ + "': out of memory buffering a record";
    return false;
  }
  ++chunk_records_;
  ++records_;
  return true;
}

bool RecordingWriter::flush() noexcept {
  if (fd_ < 0 || !error_.empty()) return false;
  if (chunk_records_ == 0) return true;
  const std::uint64_t at = offset_;
  if (!write_chunk(kChunkMagic, chunk_, chunk_records_, chunk_first_ns_, chunk_last_ns_, "a chunk")) return false;
  try {
    index_.push_back({at, chunk_records_, chunk_first_ns_, chunk_last_ns_});
  } catch (const std::bad_alloc&) {
    error_ = "recording '" + path_ + "': out of memory for the index";
    return false;
  }
  chunk_.clear();
  chunk_records_ = 0;
  return true;
}

bool RecordingWriter::close() noexcept {
  if (fd_ < 0) return error_.empty();
  bool ok = flush();
  if (ok) {
    try {
      std::vector<std::uint8_t> payload;
      payload.reserve(index_.size() * kIndexEntryBytes);
      for (const IndexEntry& e : index_) {
        put_u64(payload, e.offset);
        put_u32(payload, e.records);
        put_u64(payload, static_cast<std::uint64_t>(e.first_ns));
        put_u64(payload, static_cast<std::uint64_t>(e.last_ns));
      }
      const std::uint64_t at = offset_;
      ok = write_chunk(kIndexMagic, payload, static_cast<std::uint32_t>(index_.size()), 0, 0, "the index");
      std::vector<std::uint8_t> trailer;
      put_u64(trailer, at);
      trailer.insert(trailer.end(), kTrailerMagic, kTrailerMagic + 8);
      ok = ok && write_all(trailer.data(), trailer.size(), "the trailer");
    } catch (const std::bad_alloc&) {
      if (error_.empty()) error_ = "recording '" + path_ + "': out of memory writing the index";
      ok = false;
    }
  }
  if (::fsync(fd_) != 0 && ok) {
    error_ = "recording '" + path_ + "': fsync failed: " + os_error();
    ok = false;
  }
  if (::close(fd_) != 0 && ok) {
    error_ = "recording '" + path_ + "': close failed: " + os_error();
    ok = false;
  }
  fd_ = -1;
  return ok;
}

// ---------------------------------------------------------------------------------------------

RecordingReader::RecordingReader(const std::string& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw InputError("recording '" + path + "': cannot open it: " + os_error());
  struct stat st {};
  if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd_);
    throw InputError("recording '" + path + "': not a regular file");
  }
  const auto size = static_cast<std::uint64_t>(st.st_size);
  auto fail = [&](const std::string& why) {
    ::close(fd_);
    fd_ = -1;
    throw InputError("recording '" + path + "': " + why);
  };
  std::uint8_t h[kFileHeaderBytes];
  if (size < kFileHeaderBytes || !pread_all(fd_, h, kFileHeaderBytes, 0)) {
    fail("too short for a recording's header (" + std::to_string(size) + " bytes)");
  }
  if (std::memcmp(h, kRecordingMagic, 5) != 0) fail("not a tissue-scan recording (no TSREC magic)");
  if (std::memcmp(h, kRecordingMagic, 8) != 0) {
    fail("recording format '" + std::string(reinterpret_cast<const char*>(h), 8) +
         "' is not the one this build reads (TSREC001): replay it with the tissue-scan that wrote it");
  }
  const std::uint32_t meta_bytes = get_u32(h + 8);
  if (meta_bytes > size - kFileHeaderBytes) fail("the metadata is cut off (the file is truncated in its header)");
  std::string text(meta_bytes, '\0');
  if (!pread_all(fd_, reinterpret_cast<std::uint8_t*>(text.data()), meta_bytes, kFileHeaderBytes))
    fail("cannot read the metadata: " + os_error());
  if (crc32_bzip2({reinterpret_cast<const std::uint8_t*>(text.data()), text.size()}) != get_u32(h + 12))
    fail("the metadata's CRC does not match (a corrupt file)");
  try {
    meta_ = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    fail(std::string("the metadata is not JSON: ") + e.what());
  }
  if (!meta_.is_object()) fail("the metadata is not a JSON object");
  const std::uint64_t first_chunk = kFileHeaderBytes + meta_bytes;
  if (!read_index(size)) {
    recovered_ = true;
    scan_chunks(first_chunk, size);
  }
}

RecordingReader::~RecordingReader() {
  if (fd_ >= 0) ::close(fd_);
}

bool RecordingReader::read_index(std::uint64_t size) {
  std::uint8_t t[kTrailerBytes];
  if (size < kFileHeaderBytes + kChunkHeaderBytes + kTrailerBytes ||
      !pread_all(fd_, t, kTrailerBytes, size - kTrailerBytes) || std::memcmp(t + 8, kTrailerMagic, 8) != 0) {
    return false;
  }
  const std::uint64_t at = get_u64(t);
  std::uint8_t ch[kChunkHeaderBytes];
  if (at + kChunkHeaderBytes > size - kTrailerBytes || !pread_all(fd_, ch, kChunkHeaderBytes, at) ||
      std::memcmp(ch, kIndexMagic, 4) != 0) {
    return false;
  }
  const std::uint32_t bytes = get_u32(ch + 4), n = get_u32(ch + 8);
  if (bytes != static_cast<std::uint64_t>(n) * kIndexEntryBytes ||
      at + kChunkHeaderBytes + bytes + kTrailerBytes != size)
    return false;
  std::vector<std::uint8_t> payload(bytes);
  if (!pread_all(fd_, payload.data(), bytes, at + kChunkHeaderBytes) || crc32_bzip2(payload) != get_u32(ch + 12))
    return false;
  std::vector<ChunkInfo> chunks;
  for (std::uint32_t i = 0; i < n; ++i) {
    const std::uint8_t* p = payload.data() + static_cast<std::size_t>(i) * kIndexEntryBytes;
    ChunkInfo c{get_u64(p), get_u32(p + 8), static_cast<std::int64_t>(get_u64(p + 12)),
                static_cast<std::int64_t>(get_u64(p + 20))};
    if (c.offset + kChunkHeaderBytes > at) return false;
    chunks.push_back(c);
  }
  chunks_ = std::move(chunks);
  return true;
}

void RecordingReader::scan_chunks(std::uint64_t from, std::uint64_t size) {
  std::uint64_t at = from;
  std::vector<std::uint8_t> payload;
  while (at < size) {
    std::uint8_t ch[kChunkHeaderBytes];
    const auto lose = [&](const std::string& why) {
      lost_bytes_ = size - at;
      lost_reason_ = why + " at byte " + std::to_string(at);
    };
    if (size - at < kChunkHeaderBytes || !pread_all(fd_, ch, kChunkHeaderBytes, at)) {
      lose("a chunk header cut off");
      return;
    }
    if (std::memcmp(ch, kIndexMagic, 4) == 0) {
      lose("an index without its trailer");
      return;
    }
    if (std::memcmp(ch, kChunkMagic, 4) != 0) {
      lose("no chunk magic");
      return;
    }
    const std::uint32_t bytes = get_u32(ch + 4);
    if (bytes > kMaxPayloadBytes || bytes > size - at - kChunkHeaderBytes) {
      lose("a chunk cut off (" + std::to_string(bytes) + " payload bytes announced, " +
           std::to_string(size - at - kChunkHeaderBytes) + " in the file)");
      return;
    }
    payload.resize(bytes);
    if (!pread_all(fd_, payload.data(), bytes, at + kChunkHeaderBytes) || crc32_bzip2(payload) != get_u32(ch + 12)) {
      lose("a chunk whose CRC does not match");
      return;
    }
    chunks_.push_back({at, get_u32(ch + 8), static_cast<std::int64_t>(get_u64(ch + 16)),
                       static_cast<std::int64_t>(get_u64(ch + 24))});
    at += kChunkHeaderBytes + bytes;
  }
}

std::uint64_t RecordingReader::records() const noexcept {
  std::uint64_t n = 0;
  for (const ChunkInfo& c : chunks_) n += c.records;
  return n;
}

void RecordingReader::read_chunk(std::size_t i, std::vector<Record>& out) const {
  out.clear();
  if (i >= chunks_.size()) throw InputError("recording '" + path_ + "': no chunk " + std::to_string(i));
  const ChunkInfo& c = chunks_[i];
  const std::string where =
      "recording '" + path_ + "': chunk " + std::to_string(i) + " at byte " + std::to_string(c.offset);
  std::uint8_t ch[kChunkHeaderBytes];
  if (!pread_all(fd_, ch, kChunkHeaderBytes, c.offset) || std::memcmp(ch, kChunkMagic, 4) != 0)
    throw InputError(where + ": no chunk there (a corrupt index)");
  const std::uint32_t bytes = get_u32(ch + 4), n = get_u32(ch + 8);
  if (bytes > kMaxPayloadBytes) throw InputError(where + ": an impossible payload size");
  std::vector<std::uint8_t> payload(bytes);
  if (!pread_all(fd_, payload.data(), bytes, c.offset + kChunkHeaderBytes))
    throw InputError(where + ": cut off (the file is shorter than its index says)");
  if (crc32_bzip2(payload) != get_u32(ch + 12)) throw InputError(where + ": the CRC does not match (corrupt)");
  std::size_t p = 0;
  out.reserve(n);
  for (std::uint32_t k = 0; k < n; ++k) {
    if (bytes - p < kRecordHeaderBytes) throw InputError(where + ": record " + std::to_string(k) + " cut off");
    Record r;
    r.type = get_u16(payload.data() + p);
    const std::uint32_t len = get_u32(payload.data() + p + 4);
    r.t_ns = static_cast<std::int64_t>(get_u64(payload.data() + p + 8));
    p += kRecordHeaderBytes;
    if (len > bytes - p) throw InputError(where + ": record " + std::to_string(k) + " runs past the chunk");
    r.bytes.assign(payload.begin() + static_cast<std::ptrdiff_t>(p),
                   payload.begin() + static_cast<std::ptrdiff_t>(p + len));
    p += len;
    out.push_back(std::move(r));
  }
  if (p != bytes) throw InputError(where + ": " + std::to_string(bytes - p) + " bytes after its last record");
}

std::size_t RecordingReader::chunk_at(std::int64_t t_ns) const noexcept {
  for (std::size_t i = 0; i < chunks_.size(); ++i) {
    if (chunks_[i].last_ns >= t_ns) return i;
  }
  return chunks_.size();
}

const Record* RecordCursor::next(std::uint16_t type) {
  for (;;) {
    while (next_record_ < records_.size()) {
      const Record& r = records_[next_record_++];
      if (type == 0 || r.type == type) return &r;
    }
    if (next_chunk_ >= reader_->chunks().size()) return nullptr;
    reader_->read_chunk(next_chunk_++, records_);
    next_record_ = 0;
  }
}

void RecordCursor::rewind(std::size_t first_chunk) noexcept {
  records_.clear();
  next_chunk_ = first_chunk;
  next_record_ = 0;
}

}  // namespace ts::io
