// Builds one JSON object on one line (for `canyon decode`, `canyon listen`, --json outputs).
#pragma once

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

namespace canyon {

// Usage: JsonLine j; j.field("type", "RXM-RAWX").field("rcvTow", 1.5); puts(j.str().c_str());
// Non-finite numbers become null; strings are escaped. Arrays: begin_array/end_array around
// value() calls; nested objects: begin_object/end_object.
class JsonLine {
 public:
  JsonLine() { s_.push_back('{'); }

  JsonLine& field(std::string_view key, std::string_view v) {
    key_(key);
    string_(v);
    return *this;
  }
  JsonLine& field(std::string_view key, const char* v) { return field(key, std::string_view(v)); }
  JsonLine& field(std::string_view key, double v) {
    key_(key);
    number_(v);
    return *this;
  }
  JsonLine& field(std::string_view key, std::int64_t v) {
    key_(key);
    int_(v);
    return *this;
  }
  JsonLine& field(std::string_view key, std::uint64_t v) {
    key_(key);
    uint_(v);
    return *this;
  }
  JsonLine& field(std::string_view key, int v) { return field(key, static_cast<std::int64_t>(v)); }
  JsonLine& field(std::string_view key, unsigned v) {
    return field(key, static_cast<std::uint64_t>(v));
  }
  JsonLine& field(std::string_view key, bool v) {
    key_(key);
    s_ += v ? "true" : "false";
    return *this;
  }

  JsonLine& begin_array(std::string_view key) {
    key_(key);
    s_.push_back('[');
    first_ = true;
    return *this;
  }
  JsonLine& end_array() {
    s_.push_back(']');
    first_ = false;
    return *this;
  }
  JsonLine& begin_object(std::string_view key) {
    key_(key);
    s_.push_back('{');
    first_ = true;
    return *this;
  }
  // An object as an array element.
  JsonLine& begin_object() {
    sep_();
    s_.push_back('{');
    first_ = true;
    return *this;
  }
  JsonLine& end_object() {
    s_.push_back('}');
    first_ = false;
    return *this;
  }
  JsonLine& value(double v) {
    sep_();
    number_(v);
    return *this;
  }
  JsonLine& value(std::int64_t v) {
    sep_();
    int_(v);
    return *this;
  }
  JsonLine& value(std::string_view v) {
    sep_();
    string_(v);
    return *this;
  }

  // The finished object (closes the outer brace).
  std::string str() const { return s_ + "}"; }

 private:
  void sep_() {
    if (!first_) s_.push_back(',');
    first_ = false;
  }
  void key_(std::string_view key) {
    sep_();
    string_(key);
    s_.push_back(':');
  }
  void string_(std::string_view v) {
    s_.push_back('"');
    for (char c : v) {
      const auto u = static_cast<unsigned char>(c);
      if (c == '"' || c == '\\') {
        s_.push_back('\\');
        s_.push_back(c);
      } else if (u < 0x20) {
        char buf[8];
        std::snprintf(buf, sizeof(buf), "\\u%04x", u);
        s_ += buf;
      } else {
        s_.push_back(c);
      }
    }
    s_.push_back('"');
  }
  void number_(double v) {
    if (!std::isfinite(v)) {
      s_ += "null";
      return;
    }
    char buf[32];
    // Shortest text that reads back to the same double.
    const auto r = std::to_chars(buf, buf + sizeof(buf), v);
    s_.append(buf, r.ptr);
  }
  void int_(std::int64_t v) { s_ += std::to_string(v); }
  void uint_(std::uint64_t v) { s_ += std::to_string(v); }

  std::string s_;
  bool first_ = true;
};

}  // namespace canyon
