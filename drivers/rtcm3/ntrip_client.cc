// NTRIP client over POSIX TCP sockets: request, response check, chunked body, GGA, backoff.
#include "drivers/rtcm3/ntrip_client.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>

namespace canyon::rtcm3 {

namespace {

constexpr std::size_t kMaxHeaderBytes = 8192;
constexpr std::int64_t kNsPerMs = 1'000'000;

std::int64_t now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// A response line made safe to quote in an error: printable ASCII, at most 80 characters.
std::string quote_line(std::string_view line) {
  std::string s;
  for (char c : line.substr(0, 80)) s.push_back(c >= 0x20 && c < 0x7F ? c : '?');
  return s;
}

bool starts_with_ci(std::string_view s, std::string_view prefix) {
  if (s.size() < prefix.size()) return false;
  for (std::size_t i = 0; i < prefix.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(s[i])) !=
        std::tolower(static_cast<unsigned char>(prefix[i]))) {
      return false;
    }
  }
  return true;
}

// Value of header `name` in a header block ("Name: value\r\n"), case-insensitive; empty if none.
std::string header_value(std::string_view headers, std::string_view name) {
  std::size_t pos = 0;
  while (pos < headers.size()) {
    std::size_t end = headers.find("\r\n", pos);
    if (end == std::string_view::npos) end = headers.size();
    const std::string_view line = headers.substr(pos, end - pos);
    if (starts_with_ci(line, name) && line.size() > name.size() && line[name.size()] == ':') {
      std::string_view v = line.substr(name.size() + 1);
      while (!v.empty() && (v.front() == ' ' || v.front() == '\t')) v.remove_prefix(1);
      while (!v.empty() && (v.back() == ' ' || v.back() == '\t')) v.remove_suffix(1);
      return std::string(v);
    }
    pos = end + 2;
  }
  return {};
}

// "idle 30 s: no data for 30000 ms" (the reason an idle connection is dropped).
std::string idle_reason(int idle_timeout_ms) {
  const int s = idle_timeout_ms / 1000;
  const std::string head = s * 1000 == idle_timeout_ms
                               ? "idle " + std::to_string(s) + " s"
                               : "idle " + std::to_string(idle_timeout_ms) + " ms";
  return head + ": no data for " + std::to_string(idle_timeout_ms) + " ms";
}

bool contains_ci(std::string_view s, std::string_view needle) {
  if (needle.size() > s.size()) return false;
  for (std::size_t i = 0; i + needle.size() <= s.size(); ++i) {
    if (starts_with_ci(s.substr(i), needle)) return true;
  }
  return false;
}

}  // namespace

std::string base64_encode(std::string_view data) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  while (i + 2 < data.size()) {
    const std::uint32_t v = (static_cast<std::uint8_t>(data[i]) << 16) |
                            (static_cast<std::uint8_t>(data[i + 1]) << 8) |
                            static_cast<std::uint8_t>(data[i + 2]);
    out.push_back(kAlphabet[(v >> 18) & 63]);
    out.push_back(kAlphabet[(v >> 12) & 63]);
    out.push_back(kAlphabet[(v >> 6) & 63]);
    out.push_back(kAlphabet[v & 63]);
    i += 3;
  }
  const std::size_t rest = data.size() - i;
  if (rest > 0) {
    std::uint32_t v = static_cast<std::uint8_t>(data[i]) << 16;
    if (rest == 2) v |= static_cast<std::uint8_t>(data[i + 1]) << 8;
    out.push_back(kAlphabet[(v >> 18) & 63]);
    out.push_back(kAlphabet[(v >> 12) & 63]);
    out.push_back(rest == 2 ? kAlphabet[(v >> 6) & 63] : '=');
    out.push_back('=');
  }
  return out;
}

std::string NtripOptions::validate() const {
  std::string e;
  auto range = [&e](const char* key, int v, int lo, int hi, const char* unit) {
    if (v < lo || v > hi) {
      e += std::string(key) + ": " + std::to_string(v) + " outside [" + std::to_string(lo) + ", " +
           std::to_string(hi) + "] " + unit + "\n";
    }
  };
  if (host.empty()) e += "host: empty\n";
  if (port == 0) e += "port: 0 outside [1, 65535]\n";
  if (mountpoint.empty())
    e += "mountpoint: empty (the caster would answer with its source table)\n";
  for (char c : mountpoint) {
    if (c <= 0x20 || c >= 0x7F || c == '/') {
      e += "mountpoint: contains a space, control character or '/'\n";
      break;
    }
  }
  range("version", version, 1, 2, "");
  range("gga_interval_s", gga_interval_s, 0, 3600, "s");
  range("connect_timeout_ms", connect_timeout_ms, 1, 600000, "ms");
  range("response_timeout_ms", response_timeout_ms, 1, 600000, "ms");
  range("idle_timeout_ms", idle_timeout_ms, 1, 3600000, "ms");
  range("initial_backoff_ms", initial_backoff_ms, 1, 3600000, "ms");
  range("max_backoff_ms", max_backoff_ms, initial_backoff_ms, 3600000, "ms");
  for (char c : gga_sentence) {
    if (c == '\r' || c == '\n') {
      e += "gga_sentence: contains a line break (give the sentence without CR LF)\n";
      break;
    }
  }
  if (!e.empty()) e.pop_back();
  return e;
}

NtripClient::NtripClient(NtripOptions options) : opt_(std::move(options)) {
  backoff_ms_ = opt_.initial_backoff_ms;
  rx_.resize(4096);
  body_.reserve(kMaxHeaderBytes);
}

NtripClient::~NtripClient() { close(); }

std::string NtripClient::describe() const {
  return "ntrip://" + opt_.host + ":" + std::to_string(opt_.port) + "/" + opt_.mountpoint + " (v" +
         std::to_string(opt_.version) + ")";
}

std::int64_t NtripClient::ms_until_retry() const {
  const std::int64_t d = next_attempt_ns_ - now_ns();
  return d > 0 ? (d + kNsPerMs - 1) / kNsPerMs : 0;
}

void NtripClient::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  chunked_ = false;
  response_version_ = 0;
  body_.clear();
  body_pos_ = 0;
}

void NtripClient::schedule_retry() {
  ++failures_;
  next_attempt_ns_ = now_ns() + static_cast<std::int64_t>(backoff_ms_) * kNsPerMs;
  backoff_ms_ = std::min(backoff_ms_ * 2, opt_.max_backoff_ms);
}

void NtripClient::drop_connection(const std::string& why) {
  close();
  last_error_ = describe() + ": " + why;
  schedule_retry();
}

Result<bool> NtripClient::open() {
  const std::string invalid = opt_.validate();
  if (!invalid.empty()) {
    last_error_ = describe() + ": invalid options: " + invalid;
    return Error{last_error_};
  }
  // Within the back-off after a failure: no new attempt (the caller polls open()).
  if (failures_ > 0 && ms_until_retry() > 0) {
    return Error{last_error_};
  }
  auto r = connect_once();
  if (!r.ok()) return r;
  return true;
}

bool NtripClient::send_all(std::string_view data) {
  std::size_t sent = 0;
  while (sent < data.size()) {
    const ssize_t n = ::send(fd_, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      pollfd p{fd_, POLLOUT, 0};
      if (::poll(&p, 1, 1000) <= 0) return false;
      continue;
    }
    if (n <= 0) return false;
    sent += static_cast<std::size_t>(n);
  }
  return true;
}

Result<bool> NtripClient::connect_once() {
  close();
  ++attempts_;
  const std::string where = describe();
  const std::string invalid = opt_.validate();
  auto fail = [this, &where](const std::string& why) -> Result<bool> {
    close();
    last_error_ = where + ": " + why;
    schedule_retry();
    return Error{last_error_};
  };
  if (!invalid.empty()) return fail("invalid options: " + invalid);

  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const std::string port = std::to_string(opt_.port);
  const int gai = ::getaddrinfo(opt_.host.c_str(), port.c_str(), &hints, &res);
  if (gai != 0) return fail(std::string("cannot resolve host: ") + gai_strerror(gai));
  std::string connect_error = "no address";
  const std::int64_t start = now_ns();
  for (addrinfo* ai = res; ai != nullptr && fd_ < 0; ai = ai->ai_next) {
    const int fd =
        ::socket(ai->ai_family, ai->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, ai->ai_protocol);
    if (fd < 0) {
      connect_error = std::strerror(errno);
      continue;
    }
    int rc = ::connect(fd, ai->ai_addr, ai->ai_addrlen);
    if (rc < 0 && errno == EINPROGRESS) {
      pollfd p{fd, POLLOUT, 0};
      const int left_ms = std::max<int>(
          1, opt_.connect_timeout_ms - static_cast<int>((now_ns() - start) / kNsPerMs));
      rc = ::poll(&p, 1, left_ms);
      if (rc == 0) {
        connect_error =
            "connect timed out after " + std::to_string(opt_.connect_timeout_ms) + " ms";
        ::close(fd);
        continue;
      }
      int err = 0;
      socklen_t len = sizeof(err);
      ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len);
      rc = err == 0 ? 0 : -1;
      errno = err;
    }
    if (rc < 0) {
      connect_error = std::string("connect failed: ") + std::strerror(errno);
      ::close(fd);
      continue;
    }
    fd_ = fd;
  }
  ::freeaddrinfo(res);
  if (fd_ < 0) return fail(connect_error);
  const int one = 1;
  ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));

  std::string req =
      "GET /" + opt_.mountpoint + (opt_.version == 2 ? " HTTP/1.1\r\n" : " HTTP/1.0\r\n");
  req += "Host: " + opt_.host + ":" + port + "\r\n";
  if (opt_.version == 2) req += "Ntrip-Version: Ntrip/2.0\r\n";
  req += "User-Agent: " + opt_.user_agent + "\r\n";
  if (!opt_.user.empty() || !opt_.password.empty()) {
    req += "Authorization: Basic " + base64_encode(opt_.user + ":" + opt_.password) + "\r\n";
  }
  if (opt_.version == 2) req += "Connection: close\r\n";
  req += "\r\n";
  const bool sent = send_all(req);
  // The request holds the credentials: wipe it before anything else can see the memory.
  std::fill(req.begin(), req.end(), '\0');
  if (!sent) return fail("sending the request failed: " + std::string(std::strerror(errno)));

  auto r = read_response(now_ns() + static_cast<std::int64_t>(opt_.response_timeout_ms) * kNsPerMs);
  if (!r.ok()) return fail(r.error().message);
  last_rx_ns_ = now_ns();
  last_gga_ns_ = 0;
  chunk_decoder_.reset();
  maybe_send_gga(last_rx_ns_);
  return true;
}

Result<bool> NtripClient::read_response(std::int64_t deadline_ns) {
  std::string head;
  for (;;) {
    // Decide as soon as the bytes so far allow it.
    const std::size_t eol = head.find("\r\n");
    if (eol != std::string::npos) {
      const std::string_view status(head.data(), eol);
      if (status.rfind("ICY 200", 0) == 0) {
        response_version_ = 1;
        std::size_t body = eol + 2;
        // Some v1 casters add an empty line after the status line.
        if (head.size() >= body + 2 && head.compare(body, 2, "\r\n") == 0) body += 2;
        if (head.size() < body + 2 && head.size() > body && head[body] == '\r') {
          // wait for the byte after a lone CR to decide
        } else {
          const auto* p = reinterpret_cast<const std::byte*>(head.data());
          body_.assign(p + body, p + head.size());
          body_pos_ = 0;
          chunked_ = false;
          return true;
        }
      } else if (status.rfind("SOURCETABLE 200", 0) == 0) {
        return Error{"mountpoint not found: '" + opt_.mountpoint +
                     "' is not offered, the caster answered with its source table "
                     "(SOURCETABLE 200 OK)"};
      } else if (status.rfind("HTTP/", 0) == 0) {
        const std::size_t sp = status.find(' ');
        const int code = sp == std::string_view::npos
                             ? 0
                             : std::atoi(std::string(status.substr(sp + 1, 3)).c_str());
        if (code == 401) {
          return Error{"401 Unauthorized: the caster rejected the user name or password ('" +
                       quote_line(status) + "')"};
        }
        if (code == 404) {
          return Error{"404 Not Found: mountpoint not found: '" + opt_.mountpoint + "' ('" +
                       quote_line(status) + "')"};
        }
        const std::size_t end = head.find("\r\n\r\n");
        if (code == 200 && end != std::string::npos) {
          const std::string_view headers(head.data() + eol + 2, end + 2 - (eol + 2));
          if (contains_ci(header_value(headers, "Content-Type"), "gnss/sourcetable")) {
            return Error{"mountpoint not found: '" + opt_.mountpoint +
                         "' is not offered, the caster answered with its source table "
                         "(Content-Type: gnss/sourcetable)"};
          }
          chunked_ = contains_ci(header_value(headers, "Transfer-Encoding"), "chunked");
          response_version_ = 2;
          const auto* p = reinterpret_cast<const std::byte*>(head.data());
          body_.assign(p + end + 4, p + head.size());
          body_pos_ = 0;
          return true;
        }
        if (code != 200 && code != 0) {
          return Error{"caster refused the stream: '" + quote_line(status) + "'"};
        }
      } else {
        return Error{"not an NTRIP caster response: '" + quote_line(status) + "'"};
      }
    }
    if (head.size() >= kMaxHeaderBytes) {
      return Error{"response header longer than " + std::to_string(kMaxHeaderBytes) + " bytes"};
    }
    const std::int64_t left_ns = deadline_ns - now_ns();
    if (left_ns <= 0) {
      return Error{"no response within " + std::to_string(opt_.response_timeout_ms) + " ms" +
                   (head.empty() ? std::string() : " (got '" + quote_line(head) + "')")};
    }
    pollfd p{fd_, POLLIN, 0};
    const int rc = ::poll(&p, 1, static_cast<int>((left_ns + kNsPerMs - 1) / kNsPerMs));
    if (rc < 0 && errno == EINTR) continue;
    if (rc <= 0) continue;
    char buf[1024];
    const std::size_t room = std::min(sizeof(buf), kMaxHeaderBytes - head.size());
    const ssize_t n = ::recv(fd_, buf, room, 0);
    if (n < 0 && (errno == EINTR || errno == EAGAIN)) continue;
    if (n <= 0) {
      if (head.rfind("ICY 200 OK\r", 0) == 0) {
        // Closed right after a v1 status line: accept it; the next read reports the close.
        const std::size_t body = std::min(head.size(), head.find('\n') + 1);
        const auto* p = reinterpret_cast<const std::byte*>(head.data());
        body_.assign(p + body, p + head.size());
        body_pos_ = 0;
        chunked_ = false;
        response_version_ = 1;
        return true;
      }
      return Error{"caster closed the connection before answering" +
                   (head.empty() ? std::string() : " (got '" + quote_line(head) + "')")};
    }
    head.append(buf, static_cast<std::size_t>(n));
  }
}

void NtripClient::maybe_send_gga(std::int64_t now) {
  if (fd_ < 0) return;
  if (opt_.gga_sentence.empty() && !opt_.gga_provider) return;
  if (last_gga_ns_ != 0 &&
      (opt_.gga_interval_s == 0 ||
       now - last_gga_ns_ < static_cast<std::int64_t>(opt_.gga_interval_s) * 1'000'000'000)) {
    return;
  }
  std::string gga = opt_.gga_provider ? opt_.gga_provider() : opt_.gga_sentence;
  while (!gga.empty() && (gga.back() == '\r' || gga.back() == '\n')) gga.pop_back();
  last_gga_ns_ = now;
  if (gga.empty()) return;
  gga += "\r\n";
  if (send_all(gga)) ++gga_sent_;
}

ReadStatus NtripClient::read(std::span<std::byte> buffer, int timeout_ms, RxChunk* chunk) {
  const std::int64_t deadline =
      now_ns() + static_cast<std::int64_t>(std::max(timeout_ms, 0)) * kNsPerMs;
  for (;;) {
    std::int64_t now = now_ns();
    if (fd_ < 0) {
      if (now < next_attempt_ns_) {
        const std::int64_t wake = std::min(deadline, next_attempt_ns_);
        if (wake <= now) return ReadStatus::kTimeout;
        const std::int64_t d = wake - now;
        timespec ts{static_cast<time_t>(d / 1'000'000'000), static_cast<long>(d % 1'000'000'000)};
        ::nanosleep(&ts, nullptr);
        if (now_ns() >= deadline && now_ns() < next_attempt_ns_) return ReadStatus::kTimeout;
        continue;
      }
      if (!connect_once().ok()) return ReadStatus::kError;
      continue;
    }
    if (buffer.empty()) return ReadStatus::kTimeout;
    // Body bytes that came in with the response header go out first.
    if (body_pos_ < body_.size()) {
      std::span<const std::byte> in(body_.data() + body_pos_, body_.size() - body_pos_);
      std::size_t n = 0;
      if (chunked_) {
        in = in.subspan(0, std::min(in.size(), buffer.size()));
        n = chunk_decoder_.decode(in, buffer);
        body_pos_ += in.size();
      } else {
        n = std::min(in.size(), buffer.size());
        std::memcpy(buffer.data(), in.data(), n);
        body_pos_ += n;
      }
      if (chunk_decoder_.failed()) {
        drop_connection("bad chunked encoding: " + chunk_decoder_.error());
        return ReadStatus::kError;
      }
      if (n > 0) {
        chunk->rx_mono_ns = last_rx_ns_;
        chunk->size = n;
        chunk->port = 0;
        return ReadStatus::kData;
      }
      continue;
    }
    maybe_send_gga(now);
    std::int64_t wake = deadline;
    if (opt_.gga_interval_s > 0 && last_gga_ns_ != 0) {
      wake = std::min(
          wake, last_gga_ns_ + static_cast<std::int64_t>(opt_.gga_interval_s) * 1'000'000'000);
    }
    const std::int64_t idle_at =
        last_rx_ns_ + static_cast<std::int64_t>(opt_.idle_timeout_ms) * kNsPerMs;
    wake = std::min(wake, idle_at);
    pollfd p{fd_, POLLIN, 0};
    const int wait_ms =
        static_cast<int>(std::max<std::int64_t>(0, (wake - now + kNsPerMs - 1) / kNsPerMs));
    const int rc = ::poll(&p, 1, wait_ms);
    now = now_ns();
    if (rc < 0 && errno != EINTR) {
      drop_connection(std::string("poll failed: ") + std::strerror(errno));
      return ReadStatus::kError;
    }
    if (rc <= 0) {
      if (now >= idle_at) {
        drop_connection(idle_reason(opt_.idle_timeout_ms));
        return ReadStatus::kError;
      }
      if (now >= deadline) return ReadStatus::kTimeout;
      continue;
    }
    std::span<std::byte> target =
        chunked_ ? std::span<std::byte>(rx_).subspan(0, std::min(rx_.size(), buffer.size()))
                 : buffer;
    const ssize_t n = ::recv(fd_, target.data(), target.size(), 0);
    if (n < 0 && (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK)) continue;
    if (n < 0 && errno == ECONNRESET) {
      drop_connection("connection reset by the caster");
      return ReadStatus::kError;
    }
    if (n < 0) {
      drop_connection(std::string("receive failed: ") + std::strerror(errno));
      return ReadStatus::kError;
    }
    if (n == 0) {
      drop_connection("caster closed the connection");
      return ReadStatus::kError;
    }
    last_rx_ns_ = now;
    // A session that delivers data resets the reconnect delay.
    backoff_ms_ = opt_.initial_backoff_ms;
    std::size_t size = static_cast<std::size_t>(n);
    if (chunked_) {
      size = chunk_decoder_.decode(std::span<const std::byte>(rx_.data(), size), buffer);
      if (chunk_decoder_.failed()) {
        drop_connection("bad chunked encoding: " + chunk_decoder_.error());
        return ReadStatus::kError;
      }
      if (chunk_decoder_.finished()) {
        // The caster ended the stream; deliver what came, reconnect on the next read.
        close();
        last_error_ = describe() + ": caster ended the chunked stream";
        schedule_retry();
      }
      if (size == 0) {
        if (fd_ < 0) return ReadStatus::kError;
        continue;
      }
    }
    chunk->rx_mono_ns = now;
    chunk->size = size;
    chunk->port = 0;
    return ReadStatus::kData;
  }
}

}  // namespace canyon::rtcm3
