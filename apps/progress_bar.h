#pragma once
// A progress bar for long CLI runs (simulate, export, batch evaluation). No Debian package provides one, so this
// is ours: about a hundred lines, no dependency beyond fmt.
//
// On a terminal it redraws one line in place ("\r"), at most every `min_interval` of wall time:
//   simulate  [==============>               ]  47.3 %   12.6 / 26.7 s   eta 0:03   230 x real time
// The suffix (e.g. "230 x real time") is set by the caller. When the stream is not a terminal (CI logs, pipes) it
// prints a plain line at every `log_step` percent instead, so that logs show progress without control characters.
// finish() prints the last state and a newline; the destructor finishes a bar that was not finished. All output
// goes to one FILE* (stderr by default), never to stdout, which carries results.
#include <chrono>
#include <cstdio>
#include <functional>
#include <string>

namespace kt::app {

enum class ProgressMode {
  kAuto,      // kTerminal when the stream is a terminal, else kLog
  kTerminal,  // redraw in place
  kLog,       // one line per log_step percent
  kOff,       // print nothing
};

struct ProgressOptions {
  ProgressMode mode = ProgressMode::kAuto;
  std::chrono::milliseconds min_interval{100};  // terminal redraw throttle
  double log_step_percent = 10.0;              // log mode: a line every this many percent
  int width = 0;                               // terminal columns; 0: ask the terminal (80 if unknown)
  std::function<std::chrono::steady_clock::time_point()> clock;  // empty: steady_clock::now (tests inject one)
};

class ProgressBar {
 public:
  using Mode = ProgressMode;
  using Options = ProgressOptions;

  // `total` in the caller's unit (`unit` is printed after the numbers, e.g. "s"); total <= 0 shows no percentage.
  ProgressBar(std::string label, double total, std::string unit, std::FILE* out = stderr, Options options = {});
  ProgressBar(std::string label, double total, std::string unit, Options options)
      : ProgressBar(std::move(label), total, std::move(unit), stderr, std::move(options)) {}
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  // Progress so far (clamped to [0, total]); cheap when nothing needs to be drawn.
  void update(double done);
  void set_suffix(std::string suffix) { suffix_ = std::move(suffix); }
  // Draws the final state and ends the line. Idempotent.
  void finish();

  Mode mode() const { return mode_; }
  // Seconds since construction (by the bar's clock).
  double elapsed_s() const;
  // The line as it would be drawn now (without "\r" or padding): for tests and log mode.
  std::string render() const;

 private:
  std::chrono::steady_clock::time_point now() const;

  std::string label_;
  double total_;
  std::string unit_;
  std::FILE* out_;
  Options options_;
  Mode mode_;
  int width_ = 80;
  double done_ = 0.0;
  std::string suffix_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
  bool drawn_ = false;
  bool finished_ = false;
  double next_log_percent_ = 0.0;
  std::size_t last_length_ = 0;  // terminal: characters of the last line, to blank a shorter one
};

}  // namespace kt::app
