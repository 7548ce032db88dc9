// A progress bar for long commands: one line on stderr, redrawn in place ("\r"), only when
// stderr is a terminal, at most 10 times a second; the last update ends the line.
#pragma once

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

namespace mt::cli {

class Progress {
 public:
  Progress(std::string label, std::size_t total, bool enabled)
      : label_(std::move(label)), total_(total), enabled_(enabled && ::isatty(2)) {}
  // `detail` is appended after the count ("0.42 h of audio, 3 min left").
  void update(std::size_t done, const std::string& detail = "") {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (done < total_ && now - last_ < std::chrono::milliseconds(100)) return;
    last_ = now;
    constexpr std::size_t kWidth = 40;
    const std::size_t filled = total_ ? kWidth * std::min(done, total_) / total_ : kWidth;
    std::fprintf(stderr, "\r%s [%s%s] %zu/%zu %s\033[K", label_.c_str(),
                 std::string(filled, '#').c_str(), std::string(kWidth - filled, '.').c_str(), done,
                 total_, detail.c_str());
    if (done >= total_) std::fputc('\n', stderr);
    std::fflush(stderr);
  }
  // Ends the line early (on an error), so that a message starts on a fresh line.
  void abort() {
    if (enabled_) std::fputc('\n', stderr);
  }

 private:
  std::string label_;
  std::size_t total_;
  bool enabled_;
  std::chrono::steady_clock::time_point last_{};
};

}  // namespace mt::cli
