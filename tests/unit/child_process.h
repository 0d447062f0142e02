// Child processes of the tests that run canyon / canyond: stdout through a pipe, with a timeout.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <vector>

namespace canyon::testing {

struct Child {
  pid_t pid = -1;
  int out_fd = -1;
};

// Runs args[0] (a path) with stdout to a pipe read by finish(); stderr to err_path when given,
// else the test's own stderr.
inline Child spawn(const std::vector<std::string>& args, const std::string& err_path = "") {
  int pipefd[2];
  if (pipe2(pipefd, O_CLOEXEC) != 0) return {};
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(pipefd[1], STDOUT_FILENO);
    if (!err_path.empty()) {
      const int err = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (err >= 0) dup2(err, STDERR_FILENO);
    }
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(pipefd[1]);
  return {pid, pipefd[0]};
}

// Reads the child's stdout until it exits (killed after `timeout`); stdout and the exit status.
inline std::string finish(Child c, int* status, std::chrono::seconds timeout) {
  std::string out;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    pollfd p{c.out_fd, POLLIN, 0};
    if (poll(&p, 1, 100) > 0) {
      char buf[8192];
      const ssize_t n = read(c.out_fd, buf, sizeof(buf));
      if (n > 0) {
        out.append(buf, static_cast<std::size_t>(n));
        continue;
      }
      if (n == 0) break;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      kill(c.pid, SIGKILL);
      break;
    }
  }
  close(c.out_fd);
  waitpid(c.pid, status, 0);
  return out;
}

inline bool child_running(const Child& c) {
  int st = 0;
  return waitpid(c.pid, &st, WNOHANG) == 0;
}

}  // namespace canyon::testing
