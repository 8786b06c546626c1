#pragma once
// The common output of every aiding-sensor generator (docs/aiding_synthesis.md): one measured device stream, which
// the simulate command writes into the recording, and its truth stream, which goes into the truth file. The two parts
// are separable: the measured part (info, t, values, flags) is what a real device would have delivered, the truth
// part (truth_info, truth_t, truth_values, truth_flags) holds the exact quantity at every epoch, including the epochs
// the device lost (outages, dropouts, occlusions).
#include <cstddef>
#include <cstdint>
#include <vector>

#include "engine/time/timestamp.h"
#include "io/recording.h"

namespace kt::sim::aiding {

// Flag bits of measured and truth samples (one set for every aiding stream; each stream documents the bits it uses).
enum SampleFlag : std::uint32_t {
  kFlagNlos = 1u << 0,       // UWB: non-line-of-sight, the range carries a positive bias
  kFlagMultipath = 1u << 1,  // GNSS: a multipath jump (an offset of several m) is active
  kFlagOccluded = 1u << 2,   // UWB: the body blocks the line of sight; markers: the marker is not seen
  kFlagOutage = 1u << 3,     // truth only: the device delivered no sample at this epoch (outage, dropout)
  kFlagNoContact = 1u << 4,  // insoles: the foot carries no load (force 0, CoP undefined and written as 0)
};

struct SimSeries {
  io::StreamInfo info;        // the measured stream: name, type, site, rate_hz, channels, names, units, device json
  io::StreamInfo truth_info;  // the matching truth stream ("<name>_truth")
  std::vector<Timestamp> t;   // measured sample times (time of validity), strictly increasing
  std::vector<double> values;          // sample-major, info.channels per sample
  std::vector<std::uint32_t> flags;    // per measured sample (SampleFlag bits)
  std::vector<Timestamp> truth_t;      // every epoch of the device's schedule, including the lost ones
  std::vector<double> truth_values;    // sample-major, truth_info.channels per epoch
  std::vector<std::uint32_t> truth_flags;  // per truth epoch (SampleFlag bits; kFlagOutage for a lost epoch)

  std::size_t size() const { return t.size(); }
  std::size_t truth_size() const { return truth_t.size(); }
  // Channel c of measured sample k, and of truth epoch k.
  double value(std::size_t k, std::size_t c) const { return values[k * info.channels + c]; }
  double truth_value(std::size_t k, std::size_t c) const { return truth_values[k * truth_info.channels + c]; }
};

}  // namespace kt::sim::aiding
