#pragma once
// IMU synthesis of the virtual suit: from the truth kinematics of every segment at one tick to what every sensor of
// the suit measures, with the truth beside it (docs/virtual_suit.md, "Synthesis").
//
// Per sensor (segment B, mount r_B, q_BS from the resolved Suit; soft tissue from ImuErrorModel::soft_tissue(t):
// q_delta, w_delta_S, p_delta_B with its derivatives v_delta_B, a_delta_B):
//   r      = r_B + p_delta_B                                                 m, the sensor point in B
//   p_G    = p_GB + R_GB r
//   v_G    = v_GB + R_GB (w_B x r + v_delta_B)
//   a_G    = a_GB + R_GB (dw_B x r + w_B x (w_B x r) + 2 w_B x v_delta_B + a_delta_B)
//   q_GS   = q_GB q_BS q_delta
//   w_S    = q_delta^-1 (q_BS^-1 w_B) + w_delta_S                             rad/s, ideal gyroscope
//   f_S    = R_SG (a_G - g_G),  g_G = (0, 0, -g)                              m/s^2, ideal accelerometer
//   m_S    = R_SG B_G(p_G) + magnet_S                                         uT, ideal magnetometer
// then ImuErrorModel::apply gives the measured sample (noise, biases, saturation, t_reported, dropped). The error
// model of a sensor is seeded with (seed, the site's index in the model), so removing a sensor from the suit leaves
// every other sensor's realisation unchanged. Without soft tissue and with the ideal preset, the measured signals
// are the ideal ones bit for bit.
// Tick k of the suit is at t_k = k / rate_hz exactly (tick_time(k), rounded to the ns). The caller owns the loop
// and evaluates the truth once per tick (KinematicSource::evaluate) for all sensors.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <vector>

#include "engine/time/samples.h"
#include "engine/time/timestamp.h"
#include "models/skeleton_model.h"
#include "sim/errors/imu_error_model.h"
#include "sim/kinematic_source.h"
#include "sim/suit/magnetic_environment.h"
#include "sim/suit/suit.h"

namespace kt::sim {

struct SynthesisOptions {
  double gravity_mps2 = 9.81;  // m/s^2, g in g_G = (0, 0, -g) (NWU)
  bool has_mag = true;         // the sensors have magnetometers (ImuSample::has_mag)
};

// One sensor at one tick: the measurement and the truth.
struct SensorSample {
  ImuSample measured;           // t = t_reported; w_S rad/s, f_S m/s^2, m_S uT (NaN when !has_mag)
  bool dropped = false;         // lost packet: a recorder leaves it out
  std::uint32_t flags = 0;      // ImuErrorFlag bits (saturation, dropped, burst)
  // Truth.
  Timestamp t_true;
  Eigen::Quaterniond q_GS = Eigen::Quaterniond::Identity();  // sensor to G, including the soft-tissue motion
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();             // m, the sensor point
  Eigen::Vector3d v_G = Eigen::Vector3d::Zero();             // m/s
  Eigen::Vector3d a_G = Eigen::Vector3d::Zero();             // m/s^2, kinematic (no gravity)
  Eigen::Vector3d w_S = Eigen::Vector3d::Zero();             // rad/s, ideal gyroscope
  Eigen::Vector3d f_S = Eigen::Vector3d::Zero();             // m/s^2, ideal accelerometer
  Eigen::Vector3d m_S = Eigen::Vector3d::Zero();             // uT, ideal magnetometer
  Eigen::Vector3d b_w_S = Eigen::Vector3d::Zero();           // the additive biases in this sample
  Eigen::Vector3d b_f_S = Eigen::Vector3d::Zero();
  Eigen::Vector3d b_m_S = Eigen::Vector3d::Zero();
  Eigen::Vector3d B_G = Eigen::Vector3d::Zero();             // uT, the local field at p_G
  bool mag_disturbed = false;                                // |B_G - B_earth_G| > the environment's threshold
};

class ImuSynthesizer {
 public:
  // The suit must be resolved for `model` (same model name, sites and segments in range): std::invalid_argument
  // otherwise, or for a gravity that is not finite and positive. The environment is copied.
  ImuSynthesizer(const Suit& suit, const model::SkeletonModel& model, const MagneticEnvironment& environment,
                 std::uint64_t seed, const SynthesisOptions& options = {});

  // The time of tick k: k / rate_hz, rounded to the ns (exact integer arithmetic for integer rates).
  Timestamp tick_time(std::int64_t k) const;

  // One tick: `states` are every segment of the model at t_true (KinematicSource::evaluate). `out` is resized only
  // when its size is not sensor_count(), so a reused vector makes this allocation-free. Call once per tick, in time
  // order (the error processes advance). std::invalid_argument when states.size() != the model's segment count.
  void synthesize(Timestamp t_true, const std::vector<SegmentState>& states, std::vector<SensorSample>& out);

  int sensor_count() const { return static_cast<int>(sensors_.size()); }
  double rate_hz() const { return rate_hz_; }
  const Suit& suit() const { return suit_; }
  const MagneticEnvironment& environment() const { return environment_; }
  const Eigen::Vector3d& g_G() const { return g_G_; }
  const ImuErrorModel& error_model(int sensor) const { return errors_.at(static_cast<std::size_t>(sensor)); }

 private:
  struct Mount {
    std::size_t segment = 0;
    Eigen::Vector3d r_B = Eigen::Vector3d::Zero();
    Eigen::Quaterniond q_BS = Eigen::Quaterniond::Identity();
    Eigen::Vector3d magnet_S = Eigen::Vector3d::Zero();
  };

  Suit suit_;
  MagneticEnvironment environment_;
  SynthesisOptions options_;
  double rate_hz_ = 0.0;
  std::int64_t rate_int_ = 0;  // rate_hz when it is an integer, else 0
  int segment_count_ = 0;
  Eigen::Vector3d g_G_ = Eigen::Vector3d::Zero();
  std::vector<Mount> sensors_;
  std::vector<ImuErrorModel> errors_;
};

}  // namespace kt::sim
