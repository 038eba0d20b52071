// ProgressBar: a one-line progress bar on stderr for the command-line tools, drawn only when
// stderr is a terminal and redrawn at most ten times a second. Not thread-safe.
#ifndef GPMAP_TOOLS_PROGRESS_BAR_H_
#define GPMAP_TOOLS_PROGRESS_BAR_H_

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

namespace gpmap::tools {

class ProgressBar {
 public:
  ProgressBar(std::string label, long total)
      : label_(std::move(label)), total_(total), enabled_(isatty(STDERR_FILENO) != 0) {}
  void Update(long done, const std::string& detail) {
    if (!enabled_) return;
    const double now =
        std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    if (done < total_ && now - last_ < 0.1) return;
    last_ = now;
    const int width = 30;
    const int filled =
        total_ > 0 ? static_cast<int>(width * std::min(done, total_) / total_) : width;
    std::fprintf(stderr, "\r%s [%s%s] %ld/%ld %s\033[K", label_.c_str(),
                 std::string(filled, '#').c_str(), std::string(width - filled, '.').c_str(), done,
                 total_, detail.c_str());
    if (done >= total_) std::fprintf(stderr, "\n");
  }

 private:
  std::string label_;
  long total_;
  bool enabled_;
  double last_ = 0.0;
};

}  // namespace gpmap::tools

#endif  // GPMAP_TOOLS_PROGRESS_BAR_H_
