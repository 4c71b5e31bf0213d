#pragma once
/// \file
/// How the trainer reports: a progress bar with an ETA on stderr for long stages (silent when
/// stderr is not a terminal or when disabled), and lines on a log stream (none with --quiet).
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <ostream>
#include <string>

namespace lrft::examples::trainer {

/// A one-line progress bar: "label [#####.....] 45/100  0:12 left  extra".
class Progress {
 public:
  /// Whether bars are drawn by default: stderr is a terminal.
  [[nodiscard]] static bool terminal() noexcept { return ::isatty(STDERR_FILENO) == 1; }

  /// A bar for `total` units of work; draws nothing when `enabled` is false.
  Progress(std::string label, long total, bool enabled)
      : label_(std::move(label)),
        total_(total > 0 ? total : 1),
        enabled_(enabled),
        start_(std::chrono::steady_clock::now()),
        last_(start_) {}
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  ~Progress() { finish(); }

  /// Sets the work done to `done` (of total) with an optional note; redraws at most 5 times a
  /// second.
  void update(long done, const std::string& note = {}) {
    if (!enabled_ || finished_) return;
    const auto now = std::chrono::steady_clock::now();
    if (done < total_ && now - last_ < std::chrono::milliseconds(200)) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double fraction = static_cast<double>(done) / static_cast<double>(total_);
    const int width = 24;
    const int filled = static_cast<int>(fraction * width);
    std::string bar(static_cast<std::size_t>(filled), '#');
    bar.append(static_cast<std::size_t>(width - filled), '.');
    const double left = done > 0 ? elapsed * (1.0 - fraction) / fraction : 0.0;
    std::fprintf(stderr, "\r%-14s [%s] %ld/%ld  %d:%02d left  %-30s", label_.c_str(), bar.c_str(),
                 done, total_, static_cast<int>(left) / 60, static_cast<int>(left) % 60,
                 note.c_str());
    std::fflush(stderr);
    drawn_ = true;
  }

  /// Ends the line (once).
  void finish() {
    if (finished_) return;
    finished_ = true;
    if (enabled_ && drawn_) std::fputc('\n', stderr);
  }

 private:
  std::string label_;
  long total_;
  bool enabled_;
  bool finished_ = false;
  bool drawn_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_;
};

/// The trainer's reports: one line per event on `log` unless `quiet`, and progress bars when
/// `progress` is asked for, not `quiet`, and stderr is a terminal.
class Reporter {
 public:
  Reporter(std::ostream& log, bool quiet, bool progress)
      : log_(&log), quiet_(quiet), progress_(progress) {}

  /// Writes `line` (and flushes) unless quiet.
  void say(const std::string& line) const {
    if (!quiet_) *log_ << line << std::endl;
  }
  /// Whether stages draw progress bars.
  [[nodiscard]] bool bars() const { return progress_ && !quiet_ && Progress::terminal(); }

 private:
  std::ostream* log_;
  bool quiet_;
  bool progress_;
};

}  // namespace lrft::examples::trainer
