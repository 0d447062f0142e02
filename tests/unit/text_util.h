// Small text helpers of the tests that read what a process wrote (files, JSON lines).
#pragma once

#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace canyon::testing {

// The standard output of a shell command; *rc gets its exit status (-1: it did not exit).
inline std::string run_capture(const std::string& cmd, int* rc) {
  std::string out;
  std::FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) return out;
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  const int status = pclose(p);
  *rc = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

// A shell command's exit status (-1: it did not exit), its output and errors thrown away.
inline int run_quiet(const std::string& cmd) {
  const int rc = std::system((cmd + " >/dev/null 2>&1").c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

// The whole file ("" when it cannot be read).
inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline std::vector<std::string> lines_of(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  std::string l;
  while (std::getline(in, l)) out.push_back(l);
  return out;
}

// The number after "key": in a JSON line, NaN when the key is absent.
inline double number_after(const std::string& line, const std::string& key) {
  const auto p = line.find("\"" + key + "\":");
  if (p == std::string::npos) return std::nan("");
  return std::strtod(line.c_str() + p + key.size() + 3, nullptr);
}

// The string after "key": in a JSON line, empty when the key is absent or not a string.
inline std::string text_after(const std::string& line, const std::string& key) {
  const std::string k = "\"" + key + "\":\"";
  const auto s = line.find(k);
  if (s == std::string::npos) return "";
  const auto b = s + k.size();
  return line.substr(b, line.find('"', b) - b);
}

// The number of observation epochs in a RINEX 3 file (lines starting with '>').
inline int rinex_epochs(const std::filesystem::path& obs) {
  int n = 0;
  for (const std::string& l : lines_of(slurp(obs))) n += !l.empty() && l[0] == '>' ? 1 : 0;
  return n;
}

// The solution lines of an RTKLIB .pos file (week tow lat lon h Q ...).
struct PosRow {
  double tow_s = 0.0, lat_deg = 0.0, lon_deg = 0.0, h_m = 0.0;
  int q = 0;
};
inline std::vector<PosRow> read_pos(const std::filesystem::path& p) {
  std::vector<PosRow> rows;
  for (const std::string& l : lines_of(slurp(p))) {
    if (l.empty() || l[0] == '%') continue;
    std::istringstream in(l);
    double week = 0.0;
    PosRow r;
    in >> week >> r.tow_s >> r.lat_deg >> r.lon_deg >> r.h_m >> r.q;
    rows.push_back(r);
  }
  return rows;
}

}  // namespace canyon::testing
