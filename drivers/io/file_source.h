// File replay ByteSource: a raw byte file or a canyon recording, as fast as possible or paced.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/common/result.h"
#include "drivers/io/file_reader.h"
#include "drivers/io/recorder.h"
#include "drivers/io/source.h"

namespace canyon {

struct FileSourceOptions {
  enum class Format : std::uint8_t {
    kAuto,       // a canyon recording when the file (after gunzip) starts with "CNYNREC1", else raw
    kRaw,        // the bytes of a device as one stream (a .ubx/.log capture)
    kRecording,  // the canyon raw-record format (drivers/io/recorder.h)
  };

  std::string path;
  Format format = Format::kAuto;
  // Raw files: the rx time of each chunk is synthesised as if the bytes had arrived over a link
  // of this many bytes/s (a 460800-baud 8N1 UART carries 46080) — the time at which the chunk's
  // last byte would have arrived, counted from raw_start_mono_ns. 0: no times (rx_mono_ns = 0).
  std::uint64_t raw_bytes_per_s = 0;
  std::int64_t raw_start_mono_ns = 0;
  std::size_t raw_chunk_bytes =
      4096;  // raw files: most bytes per read (also <= the caller's buffer)
  // Pace delivery by the rx times (a recording's as recorded, a raw file's as synthesised),
  // scaled by realtime_speed; otherwise as fast as possible (CI, batch replays).
  bool realtime = false;
  double realtime_speed = 1.0;
};

// Replays a file. A recording gives back every recorded chunk with its rx time and port; when the
// caller's buffer is smaller than a recorded chunk, the chunk comes in several reads with the same
// time and port. A truncated last record ends the replay normally (kEndOfInput) and is reported
// in truncated_tail_bytes(). gzip files are inflated while reading (a raw gzip file is inflated
// at open(), as `canyon decode` and `canyon solve` read it): a damaged one is replayed up to the
// damage, then ends with kEndOfInput and last_error() saying where it stopped (gzip_damage()).
// At kEndOfInput an empty last_error() means the input was whole.
class FileSource : public ByteSource {
 public:
  explicit FileSource(FileSourceOptions options);
  ~FileSource() override;

  Result<bool> open() override;
  // kData, kEndOfInput at the end; kTimeout only when pacing and the next chunk is not due within
  // timeout_ms; kError for an I/O error or a corrupt recording (last_error()).
  ReadStatus read(std::span<std::byte> buffer, int timeout_ms, RxChunk* chunk) override;
  void close() override;
  std::string describe() const override;
  std::string last_error() const override { return error_; }

  bool is_recording() const { return recording_; }
  // The recording's header (valid after open() of a recording).
  const RecordingHeader& recording_header() const { return reader_.header(); }
  std::uint64_t truncated_tail_bytes() const { return reader_.truncated_tail_bytes(); }
  std::uint64_t bytes_delivered() const { return bytes_delivered_; }
  // A raw gzip file's damage (valid after open()): inflating stopped there.
  const std::optional<GzipDamage>& gzip_damage() const { return gzip_damage_; }

 private:
  ReadStatus next_raw(std::size_t max_bytes, RxChunk* pending);
  ReadStatus wait_until_due(std::int64_t rx_mono_ns, int timeout_ms);

  FileSourceOptions options_;
  std::string error_;
  bool recording_ = false;
  bool open_ = false;
  void* gz_ = nullptr;  // gzFile for raw files that are not gzip
  // A raw gzip file, inflated at open() up to any damage.
  std::string inflated_;
  std::optional<GzipDamage> gzip_damage_;
  bool in_memory_ = false;
  RecordingReader reader_;

  // The chunk being delivered: a recorded chunk or a raw block, with how much is left of it.
  bool have_pending_ = false;
  RxChunk pending_;
  std::span<const std::byte> pending_bytes_;
  std::size_t pending_pos_ = 0;
  std::vector<std::byte> raw_buffer_;
  std::uint64_t raw_offset_ = 0;
  std::uint64_t bytes_delivered_ = 0;

  // Pacing: wall time and rx time of the first chunk delivered.
  bool paced_started_ = false;
  std::int64_t pace_wall_base_ns_ = 0;
  std::int64_t pace_rx_base_ns_ = 0;
};

}  // namespace canyon
