// NTRIP client (v1 "ICY 200 OK" and v2 HTTP/1.1 chunked) as a ByteSource of RTCM bytes.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "core/common/result.h"
#include "drivers/io/source.h"
#include "drivers/rtcm3/http_chunked.h"

namespace canyon::rtcm3 {

struct NtripOptions {
  std::string host = "127.0.0.1";
  std::uint16_t port = 2101;
  std::string mountpoint;  // without the leading '/'
  std::string user;        // empty: no Authorization header
  std::string password;
  int version = 2;  // 1: NTRIP 1.0 request, 2: HTTP/1.1 with "Ntrip-Version: Ntrip/2.0"
  // GGA for VRS casters: a fixed sentence, or a provider called at each upload (it wins when
  // set). Sent right after the caster accepts, then every gga_interval_s (0: only once).
  std::string gga_sentence;
  std::function<std::string()> gga_provider;
  int gga_interval_s = 10;
  int connect_timeout_ms = 3000;
  int response_timeout_ms = 5000;
  int idle_timeout_ms = 30000;    // no byte for this long: the connection is dropped and retried
  int initial_backoff_ms = 1000;  // reconnect delay after the first failure, doubled each time
  int max_backoff_ms = 60000;
  std::string user_agent = "NTRIP canyon/0.1";

  // Empty when valid, else "key: value outside [min, max] unit" style messages.
  std::string validate() const;
};

// Thin I/O around POSIX sockets. open() makes one attempt; after a failure or a dropped
// connection read() reconnects by itself once the backoff delay has passed (kError for each
// failed attempt, kTimeout while waiting). Credentials go into the request header only: no
// error text, describe() or counter ever contains the user name or password.
class NtripClient : public ByteSource {
 public:
  explicit NtripClient(NtripOptions options);
  ~NtripClient() override;
  NtripClient(const NtripClient&) = delete;
  NtripClient& operator=(const NtripClient&) = delete;

  Result<bool> open() override;
  ReadStatus read(std::span<std::byte> buffer, int timeout_ms, RxChunk* chunk) override;
  void close() override;
  std::string describe() const override;
  std::string last_error() const override { return last_error_; }

  bool connected() const { return fd_ >= 0; }
  bool chunked() const { return chunked_; }
  int protocol_version() const { return response_version_; }  // 1 (ICY) or 2 (HTTP), 0 none
  std::uint64_t connect_attempts() const { return attempts_; }
  std::uint64_t failed_attempts() const { return failures_; }
  std::uint64_t gga_sent() const { return gga_sent_; }
  int current_backoff_ms() const { return backoff_ms_; }
  // Milliseconds (CLOCK_MONOTONIC) until the next reconnect attempt may be made; 0 when due.
  std::int64_t ms_until_retry() const override;

 private:
  Result<bool> connect_once();
  Result<bool> read_response(std::int64_t deadline_ns);
  void drop_connection(const std::string& why);
  void schedule_retry();
  bool send_all(std::string_view data);
  void maybe_send_gga(std::int64_t now_ns);

  NtripOptions opt_;
  int fd_ = -1;
  std::string last_error_;
  bool chunked_ = false;
  int response_version_ = 0;
  ChunkedDecoder chunk_decoder_;
  std::vector<std::byte> body_;  // body bytes that arrived with the response header
  std::size_t body_pos_ = 0;
  std::vector<std::byte> rx_;  // raw receive buffer for chunked streams
  std::int64_t next_attempt_ns_ = 0;
  std::int64_t last_rx_ns_ = 0;
  std::int64_t last_gga_ns_ = 0;
  int backoff_ms_ = 0;
  std::uint64_t attempts_ = 0;
  std::uint64_t failures_ = 0;
  std::uint64_t gga_sent_ = 0;
};

// "dXNlcjpwYXNz" for "user:pass" (RFC 4648 base64, for the Basic Authorization header).
std::string base64_encode(std::string_view data);

}  // namespace canyon::rtcm3
