// FileSource: raw and recorded replays with optional real-time pacing.
#include "drivers/io/file_source.h"

#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>

namespace canyon {
namespace {

std::int64_t mono_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

void sleep_until_mono_ns(std::int64_t t_ns) {
  timespec ts{};
  ts.tv_sec = t_ns / 1000000000;
  ts.tv_nsec = t_ns % 1000000000;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

// The file starts with the gzip magic (1f 8b).
bool is_gzip_file(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return false;
  unsigned char magic[2] = {0, 0};
  const std::size_t got = std::fread(magic, 1, sizeof(magic), f);
  std::fclose(f);
  return got == 2 && magic[0] == 0x1f && magic[1] == 0x8b;
}

// Time for `bytes` at `rate` bytes/s without overflowing for any file size a disk holds.
std::int64_t bytes_to_ns(std::uint64_t bytes, std::uint64_t rate) {
  const std::uint64_t whole_s = bytes / rate;
  const std::uint64_t rem = bytes % rate;
  return static_cast<std::int64_t>(whole_s * 1000000000ull + rem * 1000000000ull / rate);
}

}  // namespace

FileSource::FileSource(FileSourceOptions options) : options_(std::move(options)) {}

FileSource::~FileSource() { close(); }

Result<bool> FileSource::open() {
  close();
  error_.clear();
  if (options_.raw_chunk_bytes == 0) return Error{describe() + ": raw_chunk_bytes must be > 0"};
  if (options_.realtime && !(options_.realtime_speed > 0.0)) {
    return Error{describe() + ": realtime_speed must be > 0"};
  }
  bool recording = options_.format == FileSourceOptions::Format::kRecording;
  if (options_.format == FileSourceOptions::Format::kAuto) {
    gzFile probe = gzopen(options_.path.c_str(), "rb");
    if (probe == nullptr) {
      return Error{options_.path + ": cannot open: " + std::strerror(errno)};
    }
    std::byte magic[8];
    const int got = gzread(probe, magic, sizeof(magic));
    gzclose(probe);
    recording = got == 8 && RecordingReader::has_magic(magic);
  }
  recording_ = recording;
  if (recording_) {
    auto opened = reader_.open_file(options_.path);
    if (!opened.ok()) return opened.error();
  } else {
    if (options_.realtime && options_.raw_bytes_per_s == 0) {
      return Error{options_.path +
                   ": real-time replay of a raw file needs raw_bytes_per_s (it has no rx times)"};
    }
    if (is_gzip_file(options_.path)) {
      auto file = read_file_recovering(options_.path);
      if (!file.ok()) return file.error();
      inflated_ = std::move(file->bytes);
      gzip_damage_ = file->damage;
      in_memory_ = true;
    } else {
      gzFile gz = gzopen(options_.path.c_str(), "rb");
      if (gz == nullptr) return Error{options_.path + ": cannot open: " + std::strerror(errno)};
      gzbuffer(gz, 1 << 16);
      gz_ = gz;
    }
    raw_buffer_.resize(options_.raw_chunk_bytes);
  }
  open_ = true;
  have_pending_ = false;
  raw_offset_ = 0;
  bytes_delivered_ = 0;
  paced_started_ = false;
  return true;
}

void FileSource::close() {
  if (gz_ != nullptr) gzclose(static_cast<gzFile>(gz_));
  gz_ = nullptr;
  in_memory_ = false;
  inflated_.clear();
  inflated_.shrink_to_fit();
  gzip_damage_.reset();
  reader_.close();
  open_ = false;
  have_pending_ = false;
}

std::string FileSource::describe() const {
  if (open_ && recording_)
    return "recording:" + options_.path + " (" + reader_.header().source + ")";
  return "file:" + options_.path;
}

ReadStatus FileSource::next_raw(std::size_t max_bytes, RxChunk* pending) {
  const std::size_t want = std::min(raw_buffer_.size(), max_bytes);
  std::size_t n = 0;
  if (in_memory_) {
    n = std::min(want, inflated_.size() - static_cast<std::size_t>(raw_offset_));
    if (n == 0) {
      if (gzip_damage_) error_ = canyon::describe(options_.path, *gzip_damage_);
      return ReadStatus::kEndOfInput;
    }
    pending_bytes_ = std::as_bytes(std::span<const char>(inflated_.data() + raw_offset_, n));
  } else {
    const int got =
        gzread(static_cast<gzFile>(gz_), raw_buffer_.data(), static_cast<unsigned>(want));
    if (got < 0) {
      int errnum = 0;
      const char* msg = gzerror(static_cast<gzFile>(gz_), &errnum);
      error_ = options_.path + ": read error at byte " + std::to_string(raw_offset_) + ": " +
               (msg != nullptr ? msg : "gzread failed");
      return ReadStatus::kError;
    }
    if (got == 0) return ReadStatus::kEndOfInput;
    n = static_cast<std::size_t>(got);
    pending_bytes_ = std::span<const std::byte>(raw_buffer_.data(), n);
  }
  raw_offset_ += n;
  pending->size = n;
  pending->port = 0;
  pending->rx_mono_ns =
      options_.raw_bytes_per_s == 0
          ? 0
          : options_.raw_start_mono_ns + bytes_to_ns(raw_offset_, options_.raw_bytes_per_s);
  return ReadStatus::kData;
}

ReadStatus FileSource::wait_until_due(std::int64_t rx_mono_ns, int timeout_ms) {
  if (!options_.realtime) return ReadStatus::kData;
  const std::int64_t now = mono_now_ns();
  if (!paced_started_) {
    paced_started_ = true;
    pace_wall_base_ns_ = now;
    pace_rx_base_ns_ = rx_mono_ns;
    return ReadStatus::kData;
  }
  const auto offset_ns = static_cast<std::int64_t>(
      static_cast<double>(rx_mono_ns - pace_rx_base_ns_) / options_.realtime_speed);
  const std::int64_t due = pace_wall_base_ns_ + offset_ns;
  if (due <= now) return ReadStatus::kData;
  if (timeout_ms >= 0 && due - now > static_cast<std::int64_t>(timeout_ms) * 1000000) {
    sleep_until_mono_ns(now + static_cast<std::int64_t>(timeout_ms) * 1000000);
    return ReadStatus::kTimeout;
  }
  sleep_until_mono_ns(due);
  return ReadStatus::kData;
}

ReadStatus FileSource::read(std::span<std::byte> buffer, int timeout_ms, RxChunk* chunk) {
  if (!open_) {
    error_ = describe() + ": read before open";
    return ReadStatus::kError;
  }
  if (buffer.empty()) {
    error_ = describe() + ": read into an empty buffer";
    return ReadStatus::kError;
  }
  if (!have_pending_) {
    if (recording_) {
      RecordedChunk rec;
      const RecordStatus st = reader_.next(&rec);
      if (st == RecordStatus::kError) {
        error_ = reader_.error();
        return ReadStatus::kError;
      }
      if (st == RecordStatus::kEnd) {
        if (reader_.truncated_tail_bytes() > 0) {
          error_ = options_.path + ": truncated last record (" +
                   std::to_string(reader_.truncated_tail_bytes()) + " bytes ignored)";
        }
        return ReadStatus::kEndOfInput;
      }
      pending_.rx_mono_ns = rec.rx_mono_ns;
      pending_.port = rec.port;
      pending_.size = rec.bytes.size();
      pending_bytes_ = rec.bytes;
    } else {
      const ReadStatus st = next_raw(buffer.size(), &pending_);
      if (st != ReadStatus::kData) return st;
    }
    have_pending_ = true;
    pending_pos_ = 0;
  }
  if (pending_pos_ == 0) {
    const ReadStatus st = wait_until_due(pending_.rx_mono_ns, timeout_ms);
    if (st != ReadStatus::kData) return st;
  }
  // Raw blocks never exceed the caller's buffer; a recorded chunk larger than it is handed out
  // in pieces carrying the same time and port.
  const std::size_t n = std::min(buffer.size(), pending_bytes_.size() - pending_pos_);
  std::memcpy(buffer.data(), pending_bytes_.data() + pending_pos_, n);
  pending_pos_ += n;
  chunk->rx_mono_ns = pending_.rx_mono_ns;
  chunk->port = pending_.port;
  chunk->size = n;
  bytes_delivered_ += n;
  if (pending_pos_ == pending_bytes_.size()) have_pending_ = false;
  return ReadStatus::kData;
}

}  // namespace canyon
