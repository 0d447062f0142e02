// The paths a canyond configuration names and their checks for `canyond --check-config`.
#include "config/config_paths.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <optional>

namespace canyon {
namespace {

void add(std::vector<ConfigPath>* out, std::string key, const std::string& value, PathUse use) {
  if (!value.empty()) out->push_back({std::move(key), value, use});
}

// The value node of a key path ("sources.cameras[1].path") in the document, if it is there.
std::optional<YAML::Mark> mark_of(const YAML::Node& root, const std::string& key) {
  YAML::Node n;
  n.reset(root);
  std::size_t start = 0;
  while (start <= key.size()) {
    const std::size_t dot = key.find('.', start);
    std::string part =
        key.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    std::optional<std::size_t> index;
    if (const std::size_t bracket = part.find('['); bracket != std::string::npos) {
      index = std::strtoul(part.c_str() + bracket + 1, nullptr, 10);
      part.resize(bracket);
    }
    // reset() rebinds the handle; operator= would assign into the document.
    if (!n.IsMap()) return std::nullopt;
    n.reset(n[part]);
    if (index) {
      if (!n.IsSequence() || *index >= n.size()) return std::nullopt;
      n.reset(n[*index]);
    }
    if (!n.IsDefined()) return std::nullopt;
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  return n.Mark();
}

std::string octal_mode(mode_t mode) {
  char buf[8];
  std::snprintf(buf, sizeof(buf), "%04o", static_cast<unsigned>(mode & 07777));
  return buf;
}

// What is wrong with an input file (or secret), or "" when nothing is; *warning set when the
// finding is only a warning.
std::string check_input(const ConfigPath& p, bool* warning) {
  struct stat st {};
  if (::stat(p.value.c_str(), &st) != 0) {
    if (errno == ENOENT) return "does not exist";
    return std::string("cannot be examined: ") + std::strerror(errno);
  }
  if (S_ISDIR(st.st_mode)) return "is a directory, not a file";
  if (S_ISREG(st.st_mode)) {
    // Opening is the real test (ACLs, read-only mounts, security modules); a regular file has
    // no side effect on open.
    const int fd = ::open(p.value.c_str(), O_RDONLY | O_CLOEXEC | O_NOCTTY);
    if (fd < 0) {
      return "is not readable by uid " + std::to_string(::geteuid()) + " (owner uid " +
             std::to_string(st.st_uid) + ", mode " + octal_mode(st.st_mode) +
             "): " + std::strerror(errno);
    }
    ::close(fd);
  } else if (S_ISFIFO(st.st_mode) || S_ISCHR(st.st_mode)) {
    // A stream: opening a FIFO or a device could block or reset it, so only ask.
    if (::access(p.value.c_str(), R_OK) != 0) {
      return std::string("is not readable: ") + std::strerror(errno);
    }
  } else {
    return "is not a regular file";
  }
  if (p.use == PathUse::kSecretFile) {
    if ((st.st_mode & S_IROTH) != 0) {
      return "is world-readable (mode " + octal_mode(st.st_mode) +
             "); a password file must not be readable by others (chmod 0600, owner the "
             "canyon user)";
    }
    if ((st.st_mode & S_IRGRP) != 0) {
      *warning = true;
      return "is group-readable (mode " + octal_mode(st.st_mode) + ", group gid " +
             std::to_string(st.st_gid) + "); 0600 keeps the password to its owner";
    }
  }
  return "";
}

std::string check_device(const ConfigPath& p, bool* warning) {
  struct stat st {};
  if (::stat(p.value.c_str(), &st) != 0) {
    if (errno == ENOENT) {
      *warning = true;
      return "does not exist (now; canyond fails at start-up unless it appears)";
    }
    return std::string("cannot be examined: ") + std::strerror(errno);
  }
  if (!S_ISCHR(st.st_mode)) return "is not a character device";
  if (::access(p.value.c_str(), R_OK | W_OK) != 0) {
    return "is not readable and writable by uid " + std::to_string(::geteuid()) + " (owner uid " +
           std::to_string(st.st_uid) + ", group gid " + std::to_string(st.st_gid) + ", mode " +
           octal_mode(st.st_mode) + "): " + std::strerror(errno);
  }
  return "";
}

std::string check_output(const ConfigPath& p) {
  namespace fs = std::filesystem;
  struct stat st {};
  if (::lstat(p.value.c_str(), &st) == 0) {
    if (S_ISDIR(st.st_mode)) return "is a directory, not a file";
    // A pty: target replaces its symlink; any other existing file is appended to.
    if (!S_ISLNK(st.st_mode) && ::access(p.value.c_str(), W_OK) != 0) {
      return std::string("is not writable: ") + std::strerror(errno);
    }
  }
  fs::path dir = fs::path(p.value).parent_path();
  if (dir.empty()) dir = ".";
  if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
    return "is in a folder that does not exist (" + dir.string() + ")";
  }
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    return "is in a folder that is not writable (" + dir.string() + "): " + std::strerror(errno);
  }
  return "";
}

}  // namespace

std::vector<ConfigPath> config_paths(const DaemonConfig& c) {
  std::vector<ConfigPath> out;
  const SourcesOptions& s = c.sources;
  if (s.ubx.enabled) {
    if (s.ubx.kind == SourceKind::kSerial)
      add(&out, "sources.ubx.device", s.ubx.device, PathUse::kDevice);
    if (s.ubx.kind == SourceKind::kFile)
      add(&out, "sources.ubx.path", s.ubx.path, PathUse::kInputFile);
  }
  if (s.rtcm3.enabled) {
    if (s.rtcm3.kind == SourceKind::kNtrip) {
      add(&out, "sources.rtcm3.password_file", s.rtcm3.password_file, PathUse::kSecretFile);
    }
    if (s.rtcm3.kind == SourceKind::kSerial) {
      add(&out, "sources.rtcm3.device", s.rtcm3.device, PathUse::kDevice);
    }
  }
  if (s.velodyne.enabled) {
    if (s.velodyne.kind == SourceKind::kPcap) {
      add(&out, "sources.velodyne.path", s.velodyne.path, PathUse::kInputFile);
    }
    add(&out, "sources.velodyne.calibration_path", s.velodyne.calibration_path,
        PathUse::kInputFile);
  }
  if (s.xsens.enabled) {
    if (s.xsens.kind == SourceKind::kSerial) {
      add(&out, "sources.xsens.device", s.xsens.device, PathUse::kDevice);
    }
    if (s.xsens.kind == SourceKind::kFile) {
      add(&out, "sources.xsens.path", s.xsens.path, PathUse::kInputFile);
    }
  }
  for (std::size_t i = 0; i < s.cameras.size(); ++i) {
    const std::string key = "sources.cameras[" + std::to_string(i) + "]";
    const CameraSourceOptions& cam = s.cameras[i];
    if (cam.kind == SourceKind::kV4l2) add(&out, key + ".device", cam.device, PathUse::kDevice);
    if (cam.kind == SourceKind::kFile) add(&out, key + ".path", cam.path, PathUse::kInputFile);
  }
  add(&out, "estimator.seeda_config", c.estimator.seeda_config, PathUse::kInputFile);
  if (c.estimator.nlos_source != NlosSource::kLidar) {
    if (c.estimator.camera_segmenter == SkySegmenterKind::kUnet) {
      add(&out, "estimator.camera_model_path", c.estimator.camera_model_path, PathUse::kInputFile);
    }
    add(&out, "estimator.camera_fisheye", c.estimator.camera_fisheye, PathUse::kInputFile);
  }
  const OutputsOptions& o = c.outputs;
  if (o.dds.enabled) add(&out, "outputs.dds.config_path", o.dds.config_path, PathUse::kInputFile);
  if (o.nmea.enabled) {
    const std::string& t = o.nmea.target;
    const std::string rest = t.substr(t.find(':') + 1);
    if (t.rfind("serial:", 0) == 0) add(&out, "outputs.nmea.target", rest, PathUse::kDevice);
    if (t.rfind("file:", 0) == 0 || t.rfind("pty:", 0) == 0) {
      add(&out, "outputs.nmea.target", rest, PathUse::kOutputFile);
    }
    add(&out, "outputs.nmea.geoid_path", o.nmea.geoid_path, PathUse::kInputFile);
  }
  if (o.can.enabled && o.can.sink == "candump") {
    add(&out, "outputs.can.candump_path", o.can.candump_path, PathUse::kOutputFile);
  }
  if (o.json.enabled) add(&out, "outputs.json.path", o.json.path, PathUse::kOutputFile);
  return out;
}

std::vector<PathFinding> check_config_paths(const DaemonConfig& config, std::string_view yaml_text,
                                            std::string_view origin) {
  YAML::Node root;
  // Only for line numbers: the text already parsed once, so a failure here just drops them.
  try {
    root = YAML::Load(std::string(yaml_text));
  } catch (const YAML::Exception&) {
    root = YAML::Node();
  }
  std::vector<PathFinding> findings;
  for (const ConfigPath& p : config_paths(config)) {
    bool warning = false;
    std::string what;
    switch (p.use) {
      case PathUse::kInputFile:
      case PathUse::kSecretFile:
        what = check_input(p, &warning);
        break;
      case PathUse::kDevice:
        what = check_device(p, &warning);
        break;
      case PathUse::kOutputFile:
        what = check_output(p);
        break;
    }
    if (what.empty()) continue;
    std::string where(origin);
    const std::optional<YAML::Mark> mark = mark_of(root, p.key);
    if (mark && mark->line >= 0) {
      where += ':';
      where += std::to_string(mark->line + 1);
      where += ':';
      where += std::to_string(mark->column + 1);
    }
    std::string message = where + ": " + p.key + ": '" + p.value + "'";
    if (!mark) message += " (default)";
    message += ' ';
    message += what;
    findings.push_back({!warning, std::move(message)});
  }
  return findings;
}

}  // namespace canyon
