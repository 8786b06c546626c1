#include "sim/lowpass.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <vector>

namespace kt::sim {
namespace {

std::vector<double> sine(int n, double rate, double f, double amplitude = 1.0) {
  std::vector<double> x(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) x[static_cast<std::size_t>(k)] = amplitude * std::sin(2 * std::numbers::pi * f * k / rate);
  return x;
}

double rms_middle(const std::vector<double>& x) {  // the middle half: away from the ends
  double s = 0.0;
  const std::size_t a = x.size() / 4, b = 3 * x.size() / 4;
  for (std::size_t k = a; k < b; ++k) s += x[k] * x[k];
  return std::sqrt(s / static_cast<double>(b - a));
}

// A constant passes unchanged to rounding (unit DC gain, steady-state start); a straight line too, ends included,
// up to the start transient of a ramp that the odd-reflected padding (2 fs / fc samples) has let decay to ~1e-7 of
// the slope per sample (here 0.01: 2e-7 absolute).
TEST(Lowpass, ConstantsAndLinesPassUnchanged) {
  std::vector<double> c(300, 4.2), line(300);
  for (std::size_t k = 0; k < line.size(); ++k) line[k] = -1.0 + 0.01 * static_cast<double>(k);
  const std::vector<double> line0 = line;
  lowpass_zero_phase(c, 120.0, 6.0);
  lowpass_zero_phase(line, 120.0, 6.0);
  for (double v : c) EXPECT_NEAR(v, 4.2, 1e-12);
  for (std::size_t k = 0; k < line.size(); ++k) EXPECT_NEAR(line[k], line0[k], 5e-7) << k;
}

// The magnitude response of the two passes is |H|^2 of one Butterworth section with its cut-off raised to
// fp = fc / 0.802: 1 / (1 + (f / fp)^4), -3 dB exactly at fc (Winter's correction). Analogue values: 0.975 at
// fc / 2, 0.707 at fc, 0.0094 at 4 fc; the bilinear transform leaves the passband within 0.01 and only deepens the
// stopband (toward the zero at Nyquist).
TEST(Lowpass, ButterworthMagnitudeWithTheCutoffAtMinus3dB) {
  const double rate = 120.0, fc = 6.0;
  const auto gain = [&](double f) {
    std::vector<double> x = sine(2400, rate, f);
    lowpass_zero_phase(x, rate, fc);
    return rms_middle(x) / (1.0 / std::sqrt(2.0));
  };
  EXPECT_NEAR(gain(3.0), 0.975, 0.01);
  EXPECT_NEAR(gain(6.0), 0.7071, 0.01);
  EXPECT_LT(gain(24.0), 0.0094);
  EXPECT_GT(gain(0.5), 0.9999);
}

// Zero phase: a filtered sine stays aligned with the input (no lag): its zero crossings do not move.
TEST(Lowpass, ZeroPhase) {
  std::vector<double> x = sine(1200, 120.0, 2.0);
  const std::vector<double> x0 = x;
  lowpass_zero_phase(x, 120.0, 6.0);
  double dot = 0.0, n0 = 0.0, n1 = 0.0;
  for (std::size_t k = 300; k < 900; ++k) {
    dot += x[k] * x0[k];
    n0 += x0[k] * x0[k];
    n1 += x[k] * x[k];
  }
  EXPECT_GT(dot / std::sqrt(n0 * n1), 1.0 - 1e-9);  // correlation 1: same phase
}

TEST(Lowpass, EdgeCasesAndErrors) {
  std::vector<double> two = {1.0, 2.0};
  lowpass_zero_phase(two, 120.0, 6.0);  // too short: unchanged
  EXPECT_EQ(two, (std::vector<double>{1.0, 2.0}));
  std::vector<double> x = sine(100, 120.0, 1.0);
  const std::vector<double> x0 = x;
  lowpass_zero_phase(x, 120.0, 0.0);  // off
  EXPECT_EQ(x, x0);
  EXPECT_THROW(lowpass_zero_phase(x, 120.0, 50.0), std::invalid_argument);  // near Nyquist
  EXPECT_THROW(lowpass_zero_phase(x, 0.0, 6.0), std::invalid_argument);
}

}  // namespace
}  // namespace kt::sim
