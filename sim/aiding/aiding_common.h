#pragma once
// Internal helpers shared by the aiding generators (not installed API).
#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "sim/aiding/aiding_synthesis.h"
#include "sim/errors/imu_error_model.h"

namespace kt::sim::aiding::detail {

// The epochs of a device: t_k = offset_s + k / rate_hz for every t_k in [0, t_end_s] (std::invalid_argument naming
// `what` when there is none).
std::vector<double> epochs(double rate_hz, double t_end_s, double offset_s, const std::string& what);

NoiseStream stream(std::uint64_t seed, AidingModule module, std::uint64_t instance, std::uint64_t stream);

// Intervals of a renewal process on [0, t_end_s]: gaps ~ Exp(60 / rate_per_min), lengths ~ Exp(mean_duration_s).
std::vector<std::pair<double, double>> random_windows(NoiseStream& rng, double rate_per_min, double mean_duration_s,
                                                      double t_end_s);
// Exponential variate of mean `mean`.
double exponential(NoiseStream& rng, double mean);

// A stream description with named channels and units.
io::StreamInfo stream_info(std::string name, std::string type, std::string site, double rate_hz,
                           std::vector<std::string> channel_names, std::vector<std::string> channel_units);

// Appends one sample.
void push(std::vector<double>& values, std::initializer_list<double> v);
void push(std::vector<double>& values, const Eigen::Vector3d& v);

nlohmann::json to_json(const Eigen::Vector3d& v);
nlohmann::json to_json(const GeodeticOrigin& o);

}  // namespace kt::sim::aiding::detail
