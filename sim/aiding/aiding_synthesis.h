#pragma once
// Aiding-sensor synthesis: physically exact measurements, with their truth, of the sensors that aid an inertial
// suit, from any KinematicSource (a motion-capture clip, a session, a test's analytic motion). Physics, streams,
// flags and the sources of the default values: docs/aiding_synthesis.md.
//
// Every generator samples the source at its own epochs t_k = t_0 + k / rate_hz for t_k <= t_end_s() (one evaluate
// per epoch, shared by every stream of the generator), and draws its random numbers from NoiseStreams seeded by
// aiding_seed(seed, module, instance, stream): each module, each instance (reader, tag, marker, foot) and each random
// process has its own stream, so adding a module, a reader or a marker leaves every other realisation unchanged.
// Same seed, config and source -> bit-identical output.
//
//   GNSS       p_meas = p_ant + n_white + e_markov + m_jump (NEU axes), e_markov first-order Gauss-Markov (exact
//              discretisation), LLA by GeographicLib::LocalCartesian around the scene's origin (ENU <-> NWU).
//   UWB        range_i = |p_reader_i - p_tag| + n + b_nlos,  b_nlos ~ Exp(mean) with probability p (p_occluded when
//              the body blocks the line of sight);  tdoa_i = range_i - range_ref.
//   LPM        p_meas = p_tag + n (horizontal / vertical sigma).
//   Baro       p = p0 (1 - L h / T0)^(g M / (R L)) (ICAO standard atmosphere, troposphere), h = origin height + z,
//              + white noise + offset + random-walk drift + trend, quantised.
//   Insoles    F = max(0, m (a_com - g_G) . z) shared between the feet by the contact weights; CoP the weighted mean
//              of the foot's contact landmarks, in the foot segment frame.
//   Markers    p_meas = p_landmark + n; occlusion gaps from a two-state Markov chain; occluded samples omitted.
#include <cstdint>
#include <vector>

#include "sim/aiding/aiding_config.h"
#include "sim/aiding/sim_series.h"
#include "sim/kinematic_source.h"

namespace kt::sim::aiding {

// The modules of the seeding scheme. The numbers are part of it: never renumber.
enum class AidingModule : std::uint64_t { kGnss = 1, kUwb = 2, kLpm = 3, kBaro = 4, kInsoles = 5, kMarkers = 6 };

// SplitMix64 chain of (seed, module, instance, stream), through sim/errors' stream_seed.
std::uint64_t aiding_seed(std::uint64_t seed, AidingModule module, std::uint64_t instance, std::uint64_t stream);

// Each generator uses config.<its section> (whether or not it is enabled) and config.where() for name errors
// (ConfigError naming file:line:key for an unknown segment or landmark). std::invalid_argument for a source shorter
// than one epoch.
SimSeries generate_gnss(const KinematicSource& source, const AidingConfig& config, const AidingScene& scene,
                        std::uint64_t seed);
// One series per (tag, reader): range mode "uwb_<tag>_<reader>" (type uwb_range); tdoa mode one per non-reference
// reader (type uwb_tdoa).
std::vector<SimSeries> generate_uwb(const KinematicSource& source, const AidingConfig& config,
                                    const AidingScene& scene, std::uint64_t seed);
// One series per tag, type position.
std::vector<SimSeries> generate_lpm(const KinematicSource& source, const AidingConfig& config,
                                    const AidingScene& scene, std::uint64_t seed);
SimSeries generate_baro(const KinematicSource& source, const AidingConfig& config, const AidingScene& scene,
                        std::uint64_t seed);
// Two series: insole_right, insole_left (type insole).
std::vector<SimSeries> generate_insoles(const KinematicSource& source, const AidingConfig& config,
                                        const AidingScene& scene, std::uint64_t seed);
// One series per marker, type marker, site = landmark name.
std::vector<SimSeries> generate_markers(const KinematicSource& source, const AidingConfig& config,
                                        const AidingScene& scene, std::uint64_t seed);

// Every enabled module, in the order gnss, uwb, lpm, baro, insoles, markers.
std::vector<SimSeries> generate_aiding(const KinematicSource& source, const AidingConfig& config,
                                       const AidingScene& scene, std::uint64_t seed);

// ---- the physics, exposed for tests and for the solvers that invert them ---------------------------------------------

// ICAO standard atmosphere (Doc 7488, troposphere): pressure (Pa) at geopotential height h_m above mean sea level.
// M = 0.0289644 kg/mol, R = 8.3144598 J/(mol K).
double isa_pressure(double h_m, double p0_pa, double t0_k, double lapse_k_per_m, double g_mps2);
// Its inverse: the height (m) of pressure p_pa.
double isa_height(double p_pa, double p0_pa, double t0_k, double lapse_k_per_m, double g_mps2);

// G (NWU, origin at `origin`) <-> WGS-84 latitude, longitude (rad) and ellipsoidal height (m).
Eigen::Vector3d lla_from_G(const GeodeticOrigin& origin, const Eigen::Vector3d& p_G);
Eigen::Vector3d G_from_lla(const GeodeticOrigin& origin, const Eigen::Vector3d& lla_rad_m);

// The reader positions of config.uwb (the explicit list, or the default grid named R1.. row by row).
std::vector<UwbReader> uwb_readers(const UwbConfig& uwb);

}  // namespace kt::sim::aiding
