#include "apps/progress_bar.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <string>

namespace kt::app {
namespace {

using std::chrono::milliseconds;
using Clock = std::chrono::steady_clock;

// A FILE* into memory and a hand-driven clock, so that every line the bar prints is known exactly.
class ProgressBarTest : public ::testing::Test {
 protected:
  void SetUp() override { out_ = open_memstream(&buffer_, &size_); }
  void TearDown() override {
    if (out_ != nullptr) std::fclose(out_);
    std::free(buffer_);
  }
  std::string text() {
    std::fflush(out_);
    return std::string(buffer_, size_);
  }
  ProgressBar::Options options(ProgressBar::Mode mode) {
    ProgressBar::Options o;
    o.mode = mode;
    o.width = 100;
    o.clock = [this] { return now_; };
    return o;
  }
  static int count(const std::string& s, const std::string& what) {
    int n = 0;
    for (std::size_t at = s.find(what); at != std::string::npos; at = s.find(what, at + what.size())) ++n;
    return n;
  }

  char* buffer_ = nullptr;
  std::size_t size_ = 0;
  std::FILE* out_ = nullptr;
  Clock::time_point now_{};
};

TEST_F(ProgressBarTest, RendersPercentageNumbersEtaAndSuffix) {
  ProgressBar bar("simulate", 20.0, "s", out_, options(ProgressBar::Mode::kTerminal));
  now_ += std::chrono::seconds(5);
  bar.update(10.0);
  bar.set_suffix("120 x real time");
  const std::string line = bar.render();
  EXPECT_NE(line.find("simulate  ["), std::string::npos) << line;
  EXPECT_NE(line.find(" 50.0 %"), std::string::npos) << line;
  EXPECT_NE(line.find("10.0 / 20.0 s"), std::string::npos) << line;
  EXPECT_NE(line.find("eta 0:05"), std::string::npos) << line;  // 5 s for half: 5 s more
  EXPECT_NE(line.find("120 x real time"), std::string::npos) << line;
  EXPECT_LE(line.size(), 100u);
}

TEST_F(ProgressBarTest, TerminalModeThrottlesRedrawsAndEndsWithANewline) {
  {
    ProgressBar bar("x", 100.0, "s", out_, options(ProgressBar::Mode::kTerminal));
    bar.update(1.0);                               // first draw
    for (int i = 2; i < 50; ++i) bar.update(i);    // same instant: throttled
    now_ += milliseconds(150);
    bar.update(60.0);                              // second draw
    bar.finish();                                  // third, with the newline
    bar.finish();                                  // idempotent
  }
  const std::string s = text();
  EXPECT_EQ(count(s, "\r"), 3) << s;
  EXPECT_EQ(count(s, "\n"), 1) << s;
  EXPECT_EQ(s.back(), '\n');
  // finish() draws the last state (60 %), not a made-up 100 %.
  EXPECT_NE(s.substr(s.rfind('\r')).find(" 60.0 %"), std::string::npos) << s;
}

TEST_F(ProgressBarTest, LogModePrintsOneLinePerStepWithoutControlCharacters) {
  {
    ProgressBar bar("export", 10.0, "s", out_, options(ProgressBar::Mode::kLog));
    for (int i = 0; i <= 100; ++i) bar.update(i * 0.1);
  }  // the destructor finishes
  const std::string s = text();
  EXPECT_EQ(s.find('\r'), std::string::npos);
  // 10, 20, ..., 90 % from update(), 100 % from finish().
  EXPECT_EQ(count(s, "\n"), 10) << s;
  EXPECT_NE(s.find(" 10.0 %"), std::string::npos);
  EXPECT_NE(s.find("100.0 %"), std::string::npos);
}

TEST_F(ProgressBarTest, OffModePrintsNothingAndBadValuesAreHarmless) {
  {
    ProgressBar bar("x", 10.0, "s", out_, options(ProgressBar::Mode::kOff));
    bar.update(5.0);
  }
  EXPECT_TRUE(text().empty());
  ProgressBar bar("y", 10.0, "s", out_, options(ProgressBar::Mode::kTerminal));
  bar.update(std::nan(""));  // ignored
  bar.update(-3.0);          // clamped to 0
  EXPECT_NE(bar.render().find("  0.0 %"), std::string::npos) << bar.render();
  bar.update(1e9);           // clamped to the total
  EXPECT_NE(bar.render().find("100.0 %"), std::string::npos) << bar.render();
  ProgressBar unbounded("z", 0.0, "samples", out_, options(ProgressBar::Mode::kTerminal));
  unbounded.update(42.0);
  EXPECT_EQ(unbounded.render().find('%'), std::string::npos) << unbounded.render();
  EXPECT_NE(unbounded.render().find("42.0 samples"), std::string::npos) << unbounded.render();
}

}  // namespace
}  // namespace kt::app
