#pragma once
// Pressure-insole aiding module (type `insoles`): per-foot contact force and centre of pressure (CoP), a force-based
// stance detection, and a zero-velocity update of the foot while it is loaded.
//
// Input stream (type insole, one per foot): channels force (N, the vertical load), cop_x, cop_y, cop_z (m, foot
// segment frame B; 0 when unloaded); site / device `foot` = the foot segment (the default mount: its origin, the
// ankle joint centre, plus lever_arm).
//
// Stance: the normalised force f_n = F / (m g) (body_mass_kg, gravity_mps2) with hysteresis: stance begins when
// f_n >= stance_on and lasts min_stance_s at least, and ends when f_n < stance_off (stance_off < stance_on). A
// non-finite or negative force is counted and ends nothing (the state holds). The stance phases (start, end) are
// exposed by stance_phases().
// Zero velocity: in stance, each sample applies
//     r = 0 - v_G(c),  H = J_v(c) (host),  R = zupt_sigma_mps^2 I
// on the channel "<name>.zero_velocity" (gated by the framework unless gate_probability is 0), at the point c of the
// foot that is at rest. A loaded foot rolls over the ground (heel rocker at heel strike, ankle rocker in mid-stance,
// forefoot rocker at push-off): the foot turns at up to several rad/s about its contact while the insole is loaded,
// so a fixed point (the IMU, the mid-foot) moves at tens of cm/s at the start and end of every force-based stance.
// The point at rest is the contact itself, which the insole measures: the centre of pressure. With
// zero_velocity_point: cop (default) c is the measured CoP (foot frame B, foot origin = ankle joint centre), its
// velocity and Jacobian interpolated exactly from four mount points of the rigid foot (the origin o and o + h e_k,
// h = 0.1 m; v is affine in the point: v(c) = v(o) + sum_k (c_k / h) (v(o + h e_k) - v(o)), and so is J_v);
// where the CoP is missing or not finite, or the host cannot carry those points, the instance's own mount is used
// (counted: cop_fallbacks). With zero_velocity_point: mount, c is always the mount (foot origin + lever_arm). On the
// rigid-body host this is a ZUPT when the navigated IMU is on that foot (the foot must be the navigated segment).
//
// Contact evidence (contact_evidence: true, the default): every sample with a finite force is reported to the host
// at its time of validity (Host::report_contact, aiding/module.h ContactReport) for the host's contact detector:
// in_stance = the hysteresis state, unloaded = not in stance and f_n < stance_off (a load between the thresholds
// while not in stance is undecided), force_N, and cop_B when it is a plausible CoP (finite, within 0.5 m of the
// foot origin; else NaN). A non-finite force reports nothing: the host's evidence goes stale and its own detection
// takes over. The full-body engine makes the site nearest the CoP a contact in stance and forbids the foot's
// contacts in swing (docs/contact_detection.md); the rigid-body navigator ignores reports.
//
// Accuracy, statistically: insole force noise of a few N (Moticon OpenGo, novel pedar, 50-100 Hz); the zero-velocity
// sigma (0.02 m/s) covers the foot's residual roll-over motion in mid-stance (Foxlin 2005; Skog et al., IEEE TBME
// 2010, SHOE).
#include <array>
#include <string>
#include <utility>
#include <vector>

#include "aiding/module.h"
#include "config/config.h"

namespace kt::aiding {

struct InsoleParams {
  double body_mass_kg = 75.0;   // kg, normalises the force
  double gravity_mps2 = 9.81;   // m/s^2
  double stance_on = 0.2;       // normalised force that starts a stance
  double stance_off = 0.08;     // normalised force that ends it
  double min_stance_s = 0.05;   // s, shortest stance
  double zupt_sigma_mps = 0.02; // m/s, per axis
  bool zero_velocity = true;    // apply the zero-velocity update in stance
  std::string zero_velocity_point = "cop";  // cop (the measured centre of pressure) | mount (the fixed mount point)
  bool contact_evidence = true;  // report stance / swing to the host's contact detector (Host::report_contact)
};
const config::Schema<InsoleParams>& insole_schema();

eskf::Measurement<3> insole_zero_velocity_measurement(const PointState& point, double sigma_mps);

// The zero-velocity measurement at the point c_B (m, foot frame B) from the foot origin's state `origin` and the
// states axes[k] of origin + h e_k (h = step_m), by exact affine interpolation (see above).
eskf::Measurement<3> insole_zero_velocity_at(const PointState& origin, const std::array<PointState, 3>& axes,
                                             double step_m, const Vec3& c_B, double sigma_mps);

// The hysteresis detector alone (for tests and the full-body contact fusion).
class StanceDetector {
 public:
  // Returns whether the foot is in stance after this sample. Non-finite force: the state holds.
  bool update(double t_s, double force_n, const InsoleParams& p);
  bool in_stance() const { return stance_; }
  double stance_start_s() const { return start_; }
  std::vector<std::pair<double, double>>& phases() { return phases_; }
  const std::vector<std::pair<double, double>>& phases() const { return phases_; }
  void set(bool stance, double start) {
    stance_ = stance;
    start_ = start;
  }

 private:
  bool stance_ = false;
  double start_ = 0.0;
  std::vector<std::pair<double, double>> phases_;  // closed stance phases, s
};

class InsoleModule final : public Module {
 public:
  static constexpr const char* kType = "insoles";
  std::string type() const override { return kType; }
  void configure(const YAML::Node& node, const std::string& file, const std::string& prefix) override;
  void bind(const StreamDescription& stream) override;
  MountSpec default_mount(const StreamDescription& stream) const override;
  void setup(Setup& s) override;
  void process(const Sample& sample, Context& ctx) override;
  std::vector<Counter> counters() const override;
  void save(std::vector<double>& memory) const override;
  void restore(const std::vector<double>& memory) override;

  const InsoleParams& params() const { return params_; }
  InsoleParams& params() { return params_; }
  // Closed stance phases (start, end), s, session clock.
  const std::vector<std::pair<double, double>>& stance_phases() const { return det_.phases(); }

 private:
  InsoleParams params_;
  int force_ = -1, cop_[3] = {-1, -1, -1};
  std::string foot_;  // the foot segment of the stream (site / device foot)
  Channel ch_;
  bool cop_ok_ = false;        // the CoP points resolved on the host
  MountHandle origin_{}, axes_[3] = {};
  StanceDetector det_;
  std::uint64_t samples_ = 0, non_finite_ = 0, stance_samples_ = 0, zupts_ = 0, cop_zupts_ = 0, cop_fallbacks_ = 0,
                contact_reports_ = 0;
};

}  // namespace kt::aiding
