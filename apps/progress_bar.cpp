#include "apps/progress_bar.h"

#include <fmt/format.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace kt::app {

namespace {

int terminal_width(std::FILE* out) {
  winsize ws{};
  if (ioctl(fileno(out), TIOCGWINSZ, &ws) == 0 && ws.ws_col >= 20) return ws.ws_col;
  return 80;
}

std::string clock_text(double s) {
  if (!std::isfinite(s) || s < 0.0) return "--:--";
  const auto total = static_cast<long long>(std::llround(s));
  if (total >= 3600) return fmt::format("{}:{:02}:{:02}", total / 3600, (total / 60) % 60, total % 60);
  return fmt::format("{}:{:02}", total / 60, total % 60);
}

}  // namespace

ProgressBar::ProgressBar(std::string label, double total, std::string unit, std::FILE* out, Options options)
    : label_(std::move(label)),
      total_(std::isfinite(total) ? total : 0.0),
      unit_(std::move(unit)),
      out_(out),
      options_(std::move(options)),
      mode_(options_.mode) {
  if (mode_ == Mode::kAuto) mode_ = (out_ != nullptr && isatty(fileno(out_)) != 0) ? Mode::kTerminal : Mode::kLog;
  if (out_ == nullptr) mode_ = Mode::kOff;
  width_ = options_.width > 0 ? options_.width : (mode_ == Mode::kTerminal ? terminal_width(out_) : 80);
  start_ = now();
  last_draw_ = start_;
  next_log_percent_ = options_.log_step_percent;
}

ProgressBar::~ProgressBar() {
  if (!finished_) finish();
}

std::chrono::steady_clock::time_point ProgressBar::now() const {
  return options_.clock ? options_.clock() : std::chrono::steady_clock::now();
}

double ProgressBar::elapsed_s() const { return std::chrono::duration<double>(now() - start_).count(); }

std::string ProgressBar::render() const {
  const bool bounded = total_ > 0.0;
  const double fraction = bounded ? std::clamp(done_ / total_, 0.0, 1.0) : 0.0;
  const double elapsed = elapsed_s();
  std::string numbers = bounded ? fmt::format("{:5.1f} %   {:.1f} / {:.1f} {}", 100.0 * fraction, done_, total_, unit_)
                                : fmt::format("{:.1f} {}", done_, unit_);
  std::string eta;
  if (bounded && fraction > 0.0 && fraction < 1.0) eta = "   eta " + clock_text(elapsed * (1.0 - fraction) / fraction);
  if (fraction >= 1.0 || !bounded) eta = "   " + clock_text(elapsed);
  std::string tail = numbers + eta + (suffix_.empty() ? "" : "   " + suffix_);
  if (!bounded) return fmt::format("{}  {}", label_, tail);
  // The bar takes what the line leaves, between 10 and 40 characters.
  const int room = width_ - 1 - static_cast<int>(label_.size() + tail.size() + 6);
  const int bar = std::clamp(room, 10, 40);
  const int filled = static_cast<int>(std::floor(fraction * bar));
  std::string cells(static_cast<std::size_t>(bar), ' ');
  for (int i = 0; i < filled; ++i) cells[static_cast<std::size_t>(i)] = '=';
  if (filled < bar && fraction > 0.0) cells[static_cast<std::size_t>(filled)] = '>';
  return fmt::format("{}  [{}]  {}", label_, cells, tail);
}

void ProgressBar::update(double done) {
  if (finished_) return;
  done_ = std::isfinite(done) ? (total_ > 0.0 ? std::clamp(done, 0.0, total_) : std::max(done, 0.0)) : done_;
  switch (mode_) {
    case Mode::kOff:
    case Mode::kAuto:
      return;
    case Mode::kTerminal: {
      const auto t = now();
      if (drawn_ && t - last_draw_ < options_.min_interval) return;
      last_draw_ = t;
      drawn_ = true;
      std::string line = render();
      const std::size_t length = line.size();
      if (length < last_length_) line.append(last_length_ - length, ' ');
      last_length_ = length;
      fmt::print(out_, "\r{}", line);
      std::fflush(out_);
      return;
    }
    case Mode::kLog: {
      if (total_ <= 0.0 || options_.log_step_percent <= 0.0) return;
      const double percent = 100.0 * done_ / total_;
      if (percent + 1e-9 < next_log_percent_ || percent >= 100.0) return;  // 100 % is finish()'s line
      while (next_log_percent_ <= percent + 1e-9) next_log_percent_ += options_.log_step_percent;
      fmt::print(out_, "{}\n", render());
      std::fflush(out_);
      return;
    }
  }
}

void ProgressBar::finish() {
  if (finished_) return;
  finished_ = true;
  if (mode_ == Mode::kOff || mode_ == Mode::kAuto) return;
  std::string line = render();
  if (mode_ == Mode::kTerminal) {
    const std::size_t length = line.size();
    if (length < last_length_) line.append(last_length_ - length, ' ');
    fmt::print(out_, "\r{}\n", line);
  } else {
    fmt::print(out_, "{}\n", line);
  }
  std::fflush(out_);
}

}  // namespace kt::app
