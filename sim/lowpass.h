#pragma once
// Zero-phase low-pass filtering of motion-capture samples before they are differentiated.
//
// Marker-based motion capture has millimetre noise; differentiated twice at 120 Hz it becomes tens of m/s^2
// (sigma_a ~ sqrt(6) sigma_p f_s^2: 1 mm at 120 Hz -> 35 m/s^2), which no real accelerometer on a walking person sees.
// Biomechanics therefore low-passes marker data before differentiation (Winter, "Biomechanics and Motor Control of
// Human Movement", 4th ed., 2009, sections 2.2 and 3.4: a second-order Butterworth run forward and backward, cut-off
// 6 Hz for gait by residual analysis). This is that filter:
//   - one second-order Butterworth section by the bilinear transform with pre-warping, H(s) = 1 / (s^2 + sqrt2 s + 1);
//   - run forward, then backward: zero phase, fourth-order roll-off, |H|^2 of the section;
//   - the section's cut-off is raised by Winter's correction 1 / C, C = (2^(1/2) - 1)^(1/4) = 0.802, so that the
//     two passes together are -3 dB at cutoff_hz;
//   - the ends are extended by an odd reflection about the end samples (x[-j] = 2 x[0] - x[j]) over
//     min(n - 1, ceil(2 f_s / f_c)) samples and the filter starts in its steady state at the first padded value, so a
//     constant or a straight line passes unchanged and the ends do not ring.
// A DC gain of exactly 1: constants and straight lines are preserved (tests).
#include <vector>

namespace kt::sim {

// Filters `x` (uniform samples at rate_hz) in place. Fewer than 3 samples, or cutoff_hz <= 0: unchanged.
// std::invalid_argument when cutoff_hz >= 0.45 rate_hz (the bilinear pre-warping breaks down near Nyquist) or the
// rate is not positive.
void lowpass_zero_phase(std::vector<double>& x, double rate_hz, double cutoff_hz);

}  // namespace kt::sim
