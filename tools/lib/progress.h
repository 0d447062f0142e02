// A progress bar on stderr for long runs; silent when stderr is not a terminal.
#pragma once

#include <cstddef>
#include <string>

namespace canyon {

class ProgressBar {
 public:
  ProgressBar(std::string label, std::size_t total);
  ~ProgressBar();
  void update(std::size_t done);
  void finish();

 private:
  std::string label_;
  std::size_t total_;
  int last_percent_ = -1;
  bool enabled_;
  bool finished_ = false;
};

}  // namespace canyon
