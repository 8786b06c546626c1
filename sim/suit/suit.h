#pragma once
// The virtual suit's hardware: which sensor sites of the model carry an IMU, at what rate, with which error model,
// and how each one is really mounted (docs/virtual_suit.md, "Suit file" and "Mounting").
//
// Two steps, so that a file is checked once and a seed decides the realisation:
//   SuitConfig load_suit_file(path, model)     the file, checked against the model (names, ranges, presets);
//   Suit resolve_suit(config, model, seed)     the per-sensor mounting drawn from the seed.
// Mounting model, per sensor on site s (nominal p_B, q_BS_nominal; S: x along the segment, z out of the skin):
//   offset_B       = R_BS_nominal (sigma_o n1, sigma_o n2, 0)      m: a shift along the skin (the S x-y plane)
//   misalignment_S = sigma_m (n3, n4, n5)                         rad: a rotation vector in S
//   r_B  = p_B + offset_B,     q_BS = q_BS_nominal * Exp(misalignment_S)
// with n1..n5 ~ N(0, 1) from the stream (seed, site index in the model, 1000), so that adding or removing a sensor
// leaves every other sensor's mounting unchanged. A per-sensor override replaces the drawn offset or misalignment
// (the draws still happen). magnet_S_uT: a permanent magnet on the sensor (hard iron): a constant field in S.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "models/skeleton_model.h"
#include "sim/errors/imu_error_model.h"

namespace kt::sim {

inline constexpr double kSuitRateDefaultHz = 240.0;
inline constexpr double kSuitRateMinHz = 1.0;
inline constexpr double kSuitRateMaxHz = 2000.0;

// The random mounting error of every sensor (YAML `mounting:`).
struct MountingParams {
  double offset_sigma_m = 0.01;                                      // m, 1-sigma per skin axis (S x, S y)
  double misalignment_sigma_rad = 3.0 * 3.14159265358979323846 / 180.0;  // rad, 1-sigma per axis (YAML in deg)
};

// One entry of `mounting.overrides:` (by site name). Absent fields keep the drawn / suit-wide values.
struct SensorOverride {
  model::SensorSiteIndex site;
  std::optional<Eigen::Vector3d> offset_B;         // m, replaces the drawn offset
  std::optional<Eigen::Vector3d> misalignment_S;   // rad (YAML misalignment_deg), replaces the drawn one
  std::optional<std::string> error_preset;         // replaces the suit's preset (and its inline errors)
  std::optional<ImuErrorParams> errors;            // the resolved error parameters when preset or errors is given
  Eigen::Vector3d magnet_S_uT = Eigen::Vector3d::Zero();  // uT, hard-iron field in S
};

// A suit file, checked against a model.
struct SuitConfig {
  std::string source_file;  // "" when built in code
  std::string description;
  std::string model_name = "human23";
  std::string sensor_set;                     // the set name when `sensors:` named one, else ""
  std::vector<model::SensorSiteIndex> sites;  // suit order
  double rate_hz = kSuitRateDefaultHz;        // Hz, 1..2000
  std::string error_preset = "xsens_mtw";     // a name of sim/errors/presets or a path
  ImuErrorParams errors;                      // the preset with the inline `errors:` applied
  MountingParams mounting;
  std::vector<SensorOverride> overrides;
};

// One sensor as it is really mounted.
struct SuitSensor {
  std::string name;  // the site name, e.g. "RightForeArm"
  model::SensorSiteIndex site;
  model::SegmentIndex segment;
  std::string segment_name;
  Eigen::Vector3d p_B_site = Eigen::Vector3d::Zero();                   // m, the model's nominal site
  Eigen::Quaterniond q_BS_site = Eigen::Quaterniond::Identity();        // the nominal mounting
  Eigen::Vector3d offset_B = Eigen::Vector3d::Zero();                   // m
  Eigen::Vector3d misalignment_S = Eigen::Vector3d::Zero();             // rad
  Eigen::Vector3d r_B = Eigen::Vector3d::Zero();                        // m, p_B_site + offset_B
  Eigen::Quaterniond q_BS = Eigen::Quaterniond::Identity();             // q_BS_site * Exp(misalignment_S)
  std::string error_preset;
  ImuErrorParams errors;
  Eigen::Vector3d magnet_S_uT = Eigen::Vector3d::Zero();                // uT
};

struct Suit {
  std::string source_file;
  std::string description;
  std::string model_name;
  std::string sensor_set;  // "" for a list
  double rate_hz = kSuitRateDefaultHz;
  std::uint64_t seed = 0;
  std::vector<SuitSensor> sensors;  // suit order
  // The sensor on `site_name`, or nullptr.
  const SuitSensor* find(const std::string& site_name) const;
};

// A suit file (docs/virtual_suit.md): model, sensors, rate_hz, error_preset, errors, mounting, description.
// Errors (config::ConfigError naming file:line:key): unknown keys, unknown site or set names (did-you-mean), a
// model name other than model.name(), a bad error preset, out-of-range values (a negative sigma, a rate outside
// 1..2000 Hz), an override for a site that is not in the suit, duplicate sensors.
SuitConfig load_suit(const YAML::Node& node, const std::string& file, const model::SkeletonModel& model);
// A path, or a preset name ("full_body" -> sim/suit/presets/full_body.yaml).
SuitConfig load_suit_file(const std::string& name_or_path, const model::SkeletonModel& model);
std::string suit_preset_dir();
std::vector<std::string> suit_preset_names();

// Draws the mountings. std::invalid_argument when the config's sites do not belong to `model`.
Suit resolve_suit(const SuitConfig& config, const model::SkeletonModel& model, std::uint64_t seed);

// The suit for a recording's `suit` metadata: model, rate, and per sensor its name, segment, nominal site
// (p_B, q_BS as [w, x, y, z]) and error preset. With include_truth (the truth file only): the seed and the true
// r_B, q_BS, offset, misalignment and magnet of every sensor.
nlohmann::json suit_to_json(const Suit& suit, bool include_truth);

}  // namespace kt::sim
