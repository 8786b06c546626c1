#pragma once
// Configuration of the aiding-sensor synthesis: one YAML file with the sections gnss, uwb, lpm, baro, insoles,
// markers and contact (docs/aiding_synthesis.md lists every key with its unit and default). A section that is absent
// leaves its sensor off; a section that is present switches it on unless it sets `enabled: false`.
//
// Scalars are read by config::Schema (file:line:key errors, did-you-mean for misspelt keys); the lists (gnss.outages,
// uwb.readers, uwb.tags, lpm.tags, markers.landmarks) are read by hand, each item's errors naming its own line.
// Segment and landmark names are only checked against a model when a generator resolves them (the aiding file is
// model-independent): the error is then a ConfigError naming the file, line and key where the name was given.
//
// The geodetic origin and gravity are scene inputs (AidingScene), composed by the caller, not part of this file.
#include <Eigen/Core>
#include <yaml-cpp/yaml.h>

#include <string>
#include <utility>
#include <vector>

#include "config/config.h"
#include "models/anthropometry.h"
#include "models/skeleton_model.h"

namespace kt::sim::aiding {

// ---- scene inputs -----------------------------------------------------------------------------------------------

// The geodetic point at the origin of G (NWU tangent plane, GeographicLib::LocalCartesian). Default: Innsbruck.
struct GeodeticOrigin {
  std::string name = "Innsbruck";
  double latitude_deg = 47.2692;   // deg, WGS-84
  double longitude_deg = 11.4041;  // deg, WGS-84, east positive
  double height_m = 574.0;         // m, ellipsoidal height of G's origin (the floor)
};

struct AidingScene {
  GeodeticOrigin origin;
  Eigen::Vector3d g_G = Eigen::Vector3d(0.0, 0.0, -9.81);  // m/s^2, gravity in G (NWU)
};

// ---- where a device sits on the body ------------------------------------------------------------------------------

// A point fixed on a segment: the landmark's position (when `landmark` is set) plus lever_arm_B, or the segment
// origin plus lever_arm_B. `segment` is ignored when `landmark` is set.
struct MountConfig {
  std::string name;                                        // the device or tag name (streams are named after it)
  std::string segment = "T8";                              // model segment name
  std::string landmark;                                    // model landmark name; "" = use `segment`
  Eigen::Vector3d lever_arm_B = Eigen::Vector3d::Zero();   // m, in the segment frame B
};

// ---- sections -----------------------------------------------------------------------------------------------------

struct OutageWindow {
  double start_s = 0.0;  // s, session time
  double end_s = 0.0;    // s, > start_s
};

struct GnssConfig {
  bool enabled = false;
  double rate_hz = 10.0;  // Hz, fix rate
  std::string segment = "Head";
  std::string landmark = "HeadTop";                                  // antenna on the helmet, above the vertex
  Eigen::Vector3d lever_arm_B = Eigen::Vector3d(0.0, 0.03, 0.0);     // m, B
  double sigma_h_m = 0.5;         // m, white noise per horizontal axis (north, east)
  double sigma_v_m = 0.8;         // m, white noise up
  double markov_sigma_h_m = 1.2;  // m, stationary std of the slow (Gauss-Markov) error per horizontal axis
  double markov_sigma_v_m = 2.0;  // m, the same up
  double markov_tau_s = 60.0;     // s, its correlation time
  double reported_std_scale = 1.0;  // 1, std_n/e/u = scale * sqrt(sigma^2 + markov_sigma^2)
  bool velocity = true;             // add the Doppler velocity channels vn, ve, vu
  double velocity_sigma_mps = 0.05;  // m/s, white noise per axis
  double latency_s = 0.05;           // s, arrival time minus time of validity (device json)
  std::vector<OutageWindow> outages;  // scheduled outages (hand-parsed list of {start_s, end_s})
  double outage_rate_per_min = 0.0;   // 1/min, random outages (Poisson starts); 0 = none
  double outage_mean_duration_s = 5.0;  // s, mean of their exponential duration
  double multipath_rate_per_min = 0.0;  // 1/min, multipath jumps (Poisson starts); 0 = none
  double multipath_mean_duration_s = 3.0;  // s, mean of their exponential duration
  double multipath_sigma_h_m = 4.0;  // m, std of the jump offset per horizontal axis
  double multipath_sigma_v_m = 6.0;  // m, std of the jump offset up
  bool multipath_reported = false;   // the receiver notices the jump: std inflated to the jump's sigma
};

struct UwbReader {
  std::string name;
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();  // m, antenna position in G
};

struct UwbConfig {
  bool enabled = false;
  std::string mode = "range";  // "range" (two-way ranging) or "tdoa" (differences to reference_reader)
  double rate_hz = 20.0;       // Hz, epochs per tag
  // Default readers: grid_nx x grid_ny on a regular grid spanning area_x_m x area_y_m centred at area_centre_G.
  int grid_nx = 3;
  int grid_ny = 3;
  double area_x_m = 20.0;  // m, along north
  double area_y_m = 20.0;  // m, along west
  Eigen::Vector3d area_centre_G = Eigen::Vector3d(0.0, 0.0, 2.5);  // m, centre of the grid (z = reader height)
  std::vector<UwbReader> readers;   // explicit readers (hand-parsed); replace the grid when given
  std::string reference_reader;     // tdoa: "" = the first reader
  std::vector<MountConfig> tags;    // hand-parsed; default one tag "tag" on the T8 spinous process
  double sigma_m = 0.10;            // m, white ranging noise (per range; per difference in tdoa)
  double nlos_probability = 0.05;   // 1, per range, line of sight free
  double nlos_probability_occluded = 0.8;  // 1, per range, when the body blocks the line of sight
  double nlos_bias_mean_m = 0.3;    // m, mean of the exponential NLOS bias (> 0)
  bool body_occlusion = true;       // apply the half-space body-occlusion test
  double dropout_probability = 0.02;  // 1, per range
};

struct LpmConfig {
  bool enabled = false;
  double rate_hz = 25.0;          // Hz, per tag
  std::vector<MountConfig> tags;  // hand-parsed; default one tag "tag" on the head top
  double sigma_h_m = 0.10;        // m, white noise per horizontal axis
  double sigma_v_m = 0.20;        // m, white noise up
  double latency_s = 0.03;        // s (device json)
  double dropout_probability = 0.01;  // 1, per fix
  bool time_multiplexed = true;   // tag j's epochs are offset by j / (rate_hz * tags) (one radio channel)
};

struct BaroConfig {
  bool enabled = false;
  double rate_hz = 25.0;
  std::string segment = "Pelvis";
  std::string landmark;
  Eigen::Vector3d lever_arm_B = Eigen::Vector3d::Zero();
  double sea_level_pressure_pa = 101325.0;   // Pa, ISA p0 (weather: the QNH)
  double sea_level_temperature_k = 288.15;   // K, ISA T0
  double lapse_rate_k_per_m = 0.0065;        // K/m, ISA L (troposphere)
  double noise_pa = 1.5;                     // Pa, white noise per sample
  double offset_sigma_pa = 0.0;              // Pa, std of the constant offset drawn per run
  double drift_random_walk_pa_per_sqrt_s = 0.05;  // Pa/sqrt(s), random-walk drift
  double drift_rate_pa_per_s = 0.0;          // Pa/s, deterministic weather trend
  double resolution_pa = 0.16;               // Pa, quantisation step; 0 = off
};

struct InsoleConfig {
  bool enabled = false;
  double rate_hz = 100.0;
  std::string right_foot = "RightFoot";  // segment of the right insole (its contact landmarks: this and children)
  std::string left_foot = "LeftFoot";
  double force_noise_n = 5.0;   // N, white noise of the force (loaded samples)
  double cop_noise_m = 0.005;   // m, white noise per CoP axis (loaded samples)
  double force_threshold_n = 10.0;  // N, below: the insole reports 0 and kFlagNoContact
};

struct MarkerConfig {
  bool enabled = false;
  double rate_hz = 100.0;
  std::vector<std::string> landmarks;  // hand-parsed; empty = default_marker_landmarks() the model offers
  double noise_m = 0.0005;             // m, white noise per axis
  double occlusion_fraction = 0.05;    // 1, long-run fraction of occluded samples per marker
  double occlusion_mean_duration_s = 0.2;  // s, mean gap length
};

// The contact truth (contact_truth.h).
struct ContactParams {
  double floor_z_m = 0.0;             // m, the floor plane z = floor_z_m in G
  double height_threshold_m = 0.03;   // m, contact when the landmark is less than this above the floor ...
  double speed_threshold_mps = 0.25;  // m/s, ... and moves slower than this
  // Off the floor (no candidate within height_threshold_m + 1 cm of it: stairs, a step, raised ground, flight) the
  // ground is the lowest candidate, and a landmark there is in contact when it also is not in free fall (|a| below
  // half of g). false: the floor plane only (a subject on raised ground has no contact at all).
  bool raised_ground = true;
};

struct AidingConfig {
  std::string file;  // the file it was read from ("" when built in code)
  std::string description;
  GnssConfig gnss;
  UwbConfig uwb;
  LpmConfig lpm;
  BaroConfig baro;
  InsoleConfig insoles;
  MarkerConfig markers;
  ContactParams contact;
  // Where each name-valued key was given ("gnss.segment", "uwb.tags[0].landmark", "markers.landmarks[3]"), for the
  // errors of name resolution.
  std::vector<std::pair<std::string, model::SourceLocation>> locations;

  // The location of `key`, or {file, 0, 0, key} when it was not read from a file.
  model::SourceLocation where(const std::string& key) const;
};

// Reads an aiding file (ConfigError naming file:line:key on every problem). Keys absent keep the defaults above.
AidingConfig load_aiding_file(const std::string& path);
// The same from a node (e.g. the `aiding:` section of a scene file); `file` names it in errors, `prefix` is prepended
// to keys ("aiding").
AidingConfig load_aiding_config(const YAML::Node& node, const std::string& file, const std::string& prefix = "");
// A preset by name ("gnss_ski" -> <source>/sim/aiding/presets/gnss_ski.yaml) or by path (contains '/' or ends in
// ".yaml"). An unknown name is a ConfigError listing the available presets.
AidingConfig load_aiding_preset(const std::string& name_or_path);
std::string aiding_preset_dir();
std::vector<std::string> aiding_preset_names();

// Checks a config built in code (the schema ranges and the cross-field rules); the first problem as "key: message"
// or "".
std::string validate(const AidingConfig& config);

// The schemas (for docs and `dump`).
const config::Schema<GnssConfig>& gnss_schema();
const config::Schema<UwbConfig>& uwb_schema();
const config::Schema<LpmConfig>& lpm_schema();
const config::Schema<BaroConfig>& baro_schema();
const config::Schema<InsoleConfig>& insole_schema();
const config::Schema<MarkerConfig>& marker_schema();
const config::Schema<ContactParams>& contact_schema();

// ---- name resolution against a model --------------------------------------------------------------------------------

struct ResolvedMount {
  std::string name;
  model::SegmentIndex segment;
  Eigen::Vector3d r_B = Eigen::Vector3d::Zero();  // m, the point in the segment frame
};
// `key` is the mount's dotted prefix ("gnss", "uwb.tags[1]"); errors name config.where(key + ".landmark") etc.
ResolvedMount resolve_mount(const model::SkeletonModel& model, const AidingConfig& config, const std::string& key,
                            const MountConfig& mount);
model::SegmentIndex resolve_segment(const model::SkeletonModel& model, const AidingConfig& config,
                                    const std::string& key, const std::string& name);
model::LandmarkIndex resolve_landmark(const model::SkeletonModel& model, const AidingConfig& config,
                                      const std::string& key, const std::string& name);

// The lab marker set: ASIS, PSIS, lateral femoral epicondyles, lateral malleoli, heels, toe tips, C7, acromia,
// lateral humeral epicondyles, radial styloids, head top (the names the model has, in this order).
std::vector<std::string> default_marker_landmarks(const model::SkeletonModel& model);

}  // namespace kt::sim::aiding
