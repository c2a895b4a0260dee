// Recording files: a chunked, append-only container of timestamped records, written while a run
// goes on and read back for replay and seeking (the record vocabulary of a scan is scan_record.hpp).
//
// Layout (integers little endian):
//   file header  "TSREC001" (the format and its version, 8 bytes), u32 metadata bytes, u32 CRC of
//                the metadata, then the metadata: one JSON object (UTF-8) describing the run.
//   data chunks  "TSCK", u32 payload bytes, u32 record count, u32 payload CRC, i64 first t_ns,
//                i64 last t_ns (a 32-byte header), then the payload: records back to back, each
//                u16 type, u16 flags (0), u32 bytes, i64 t_ns (a 16-byte header) and its bytes.
//   index        written by close(): a chunk with magic "TSIX" whose payload lists, per data chunk,
//                u64 file offset, u32 record count, i64 first t_ns, i64 last t_ns (28 bytes each);
//                then a 16-byte trailer: u64 file offset of the index chunk, "TSEND\0\0\0".
// CRCs are CRC-32/BZIP2 (crc32.hpp).
//
// Crash safety: a chunk goes to the file in one writev(2) once it holds `chunk_bytes` or spans
// `chunk_ns`, so a process that dies (a crash, SIGKILL, Ctrl-C twice) loses at most the chunk it
// was filling; the reader recovers every complete chunk of a file without its index by scanning
// (a partial or corrupt chunk ends the scan and is reported, never read). Power loss can lose
// what the kernel had not yet written: close() fsyncs, chunks in between are not synced.
#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

namespace ts::io {

inline constexpr char kRecordingMagic[8] = {'T', 'S', 'R', 'E', 'C', '0', '0', '1'};

struct RecordingOptions {
  std::size_t chunk_bytes = std::size_t{8} << 20;  ///< a chunk is written once it holds this much
  std::int64_t chunk_ns = 1'000'000'000;           ///< or spans this much record time
};

/// Writes a recording. Not thread-safe (one producer; scan_record.hpp's ScanRecorder adds a worker).
class RecordingWriter {
 public:
  /// Creates (truncates) `path` and writes the header. Throws InputError naming the path and the
  /// OS reason when it cannot, or when `meta` is not a JSON object.
  RecordingWriter(const std::string& path, const nlohmann::json& meta, RecordingOptions options = {});
  /// close() when still open (errors are then only in error()).
  ~RecordingWriter();
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;

  /// Appends a record to the chunk being filled, writing the chunk first when this record would
  /// take it past its size or time span. false once a write has failed (see error()); nothing is
  /// written after a failure. Records must come in non-decreasing t_ns within a chunk's span only
  /// for seeking to be exact; the container itself keeps them in the order given.
  bool add(std::uint16_t type, std::int64_t t_ns, std::span<const std::uint8_t> bytes) noexcept;
  /// Writes the chunk being filled (if any).
  bool flush() noexcept;
  /// Flushes, writes the index and the trailer, fsyncs and closes. Idempotent.
  bool close() noexcept;

  [[nodiscard]] bool ok() const noexcept { return error_.empty(); }
  /// The first failure: the path, what was being written and the OS reason.
  [[nodiscard]] const std::string& error() const noexcept { return error_; }
  [[nodiscard]] const std::string& path() const noexcept { return path_; }
  [[nodiscard]] std::uint64_t bytes_written() const noexcept { return offset_; }
  [[nodiscard]] std::uint64_t records() const noexcept { return records_; }
  [[nodiscard]] std::size_t chunks() const noexcept { return index_.size(); }

 private:
  struct IndexEntry {
    std::uint64_t offset;
    std::uint32_t records;
    std::int64_t first_ns, last_ns;
  };
  bool write_all(const std::uint8_t* p, std::size_t n, const char* what) noexcept;
  bool write_chunk(const char magic[4], const std::vector<std::uint8_t>& payload, std::uint32_t records,
                   std::int64_t first_ns, std::int64_t last_ns, const char* what) noexcept;

  std::string path_;
  RecordingOptions options_;
  int fd_ = -1;
  std::string error_;
  std::uint64_t offset_ = 0;
  std::uint64_t records_ = 0;
  std::vector<std::uint8_t> chunk_;
  std::uint32_t chunk_records_ = 0;
  std::int64_t chunk_first_ns_ = 0, chunk_last_ns_ = 0;
  std::vector<IndexEntry> index_;
};

/// One record as read back (bytes owned).
struct Record {
  std::uint16_t type = 0;
  std::int64_t t_ns = 0;
  std::vector<std::uint8_t> bytes;
};

struct ChunkInfo {
  std::uint64_t offset = 0;  ///< of the chunk header in the file
  std::uint32_t records = 0;
  std::int64_t first_ns = 0, last_ns = 0;
};

/// Reads a recording: the header, then the index when the file was closed, otherwise the chunks
/// found by scanning up to the first incomplete or corrupt one.
class RecordingReader {
 public:
  /// Throws InputError naming the path when it cannot be opened, is not a recording (magic), is of
  /// another version, or its header or metadata is truncated or corrupt.
  explicit RecordingReader(const std::string& path);
  ~RecordingReader();
  RecordingReader(const RecordingReader&) = delete;
  RecordingReader& operator=(const RecordingReader&) = delete;

  [[nodiscard]] const std::string& path() const noexcept { return path_; }
  [[nodiscard]] const nlohmann::json& meta() const noexcept { return meta_; }
  [[nodiscard]] const std::vector<ChunkInfo>& chunks() const noexcept { return chunks_; }
  /// True when the file had no valid index (it was not closed: a crash or a kill) and was scanned.
  [[nodiscard]] bool recovered() const noexcept { return recovered_; }
  /// Bytes after the last complete chunk that could not be read (a cut or corrupt chunk), and why.
  [[nodiscard]] std::uint64_t lost_bytes() const noexcept { return lost_bytes_; }
  [[nodiscard]] const std::string& lost_reason() const noexcept { return lost_reason_; }
  [[nodiscard]] std::uint64_t records() const noexcept;

  /// The records of chunk i, in file order (replaces `out`). Throws InputError naming the file,
  /// the chunk and its offset when the chunk is corrupt (CRC, a record running past the payload).
  void read_chunk(std::size_t i, std::vector<Record>& out) const;
  /// The first chunk that may hold records at or after t_ns (by the chunks' time spans); chunks()
  /// .size() when none.
  [[nodiscard]] std::size_t chunk_at(std::int64_t t_ns) const noexcept;

 private:
  void scan_chunks(std::uint64_t from, std::uint64_t size);
  bool read_index(std::uint64_t size);

  std::string path_;
  int fd_ = -1;
  nlohmann::json meta_;
  std::vector<ChunkInfo> chunks_;
  bool recovered_ = false;
  std::uint64_t lost_bytes_ = 0;
  std::string lost_reason_;
};

/// Walks a reader's records in file order, one chunk in memory at a time.
class RecordCursor {
 public:
  /// `reader` must outlive the cursor. Starts at chunk `first_chunk` (see chunk_at for seeking).
  explicit RecordCursor(const RecordingReader& reader, std::size_t first_chunk = 0)
      : reader_(&reader), next_chunk_(first_chunk) {}
  /// The next record of `type` (0: of any type), or nullptr at the end. Valid until the next call.
  /// Throws InputError as read_chunk does for a corrupt chunk.
  const Record* next(std::uint16_t type = 0);
  /// The chunk of the record next() returned last.
  [[nodiscard]] std::size_t chunk() const noexcept { return next_chunk_ == 0 ? 0 : next_chunk_ - 1; }
  void rewind(std::size_t first_chunk = 0) noexcept;

 private:
  const RecordingReader* reader_;
  std::vector<Record> records_;
  std::size_t next_chunk_ = 0, next_record_ = 0;
};

}  // namespace ts::io
