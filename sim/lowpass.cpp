#include "sim/lowpass.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace kt::sim {

namespace {

struct Biquad {
  double b0 = 0, b1 = 0, b2 = 0, a1 = 0, a2 = 0;
};

Biquad butterworth2(double rate_hz, double cutoff_hz) {
  const double k = std::tan(std::numbers::pi * cutoff_hz / rate_hz);  // pre-warped analogue cut-off
  const double s2 = std::numbers::sqrt2;
  const double norm = 1.0 / (1.0 + s2 * k + k * k);
  Biquad q;
  q.b0 = k * k * norm;
  q.b1 = 2.0 * q.b0;
  q.b2 = q.b0;
  q.a1 = 2.0 * (k * k - 1.0) * norm;
  q.a2 = (1.0 - s2 * k + k * k) * norm;
  return q;
}

// Direct form II transposed, started in the steady state of a constant input x[0] (unit DC gain: the state that
// outputs x[0] for ever).
void run(const Biquad& q, std::vector<double>& x) {
  const double x0 = x.front();
  double z1 = x0 * (1.0 - q.b0), z2 = x0 * (q.b2 - q.a2);
  for (double& v : x) {
    const double in = v;
    const double out = q.b0 * in + z1;
    z1 = q.b1 * in - q.a1 * out + z2;
    z2 = q.b2 * in - q.a2 * out;
    v = out;
  }
}

}  // namespace

void lowpass_zero_phase(std::vector<double>& x, double rate_hz, double cutoff_hz) {
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz)) {
    throw std::invalid_argument(fmt::format("low-pass filter: rate {} Hz must be positive", rate_hz));
  }
  if (!(cutoff_hz > 0.0) || x.size() < 3) return;
  constexpr double kWinterC = 0.80244;  // (2^(1/2) - 1)^(1/4): two passes of a second-order section
  const double pass_hz = cutoff_hz / kWinterC;
  if (!std::isfinite(cutoff_hz) || pass_hz >= 0.45 * rate_hz) {
    throw std::invalid_argument(fmt::format(
        "low-pass filter: cut-off {} Hz is too close to the Nyquist frequency of {} Hz samples (at most {:.3g} Hz)",
        cutoff_hz, rate_hz, 0.45 * rate_hz * kWinterC));
  }
  const Biquad q = butterworth2(rate_hz, pass_hz);
  const std::size_t n = x.size();
  const std::size_t pad = std::min(n - 1, static_cast<std::size_t>(std::ceil(2.0 * rate_hz / cutoff_hz)));
  std::vector<double> y(n + 2 * pad);
  for (std::size_t j = 0; j < pad; ++j) {
    y[pad - 1 - j] = 2.0 * x.front() - x[j + 1];
    y[pad + n + j] = 2.0 * x.back() - x[n - 2 - j];
  }
  std::copy(x.begin(), x.end(), y.begin() + static_cast<std::ptrdiff_t>(pad));
  run(q, y);
  std::reverse(y.begin(), y.end());
  run(q, y);
  std::reverse(y.begin(), y.end());
  std::copy(y.begin() + static_cast<std::ptrdiff_t>(pad), y.begin() + static_cast<std::ptrdiff_t>(pad + n), x.begin());
}

}  // namespace kt::sim
