// The pressure-insole module (aiding/insoles.h): the zero-velocity Jacobian by finite differences, the hysteresis
// stance detector, the closed loop (a standing foot: the zero-velocity updates hold the INS velocity where a free
// INS drifts), and the configuration errors.
#pragma GCC diagnostic ignored "-Warray-bounds"

#include "aiding/insoles.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "aiding/aiding_set.h"
#include "aiding/registry.h"
#include "engine/nav/navigator.h"
#include "io/body_kinematics.h"
#include "io/recording.h"
#include "tests/engine/nav/nav_test_support.h"
#include "tests/aiding/jacobian_state.h"
#include "tests/testing/jacobian_checker.h"

namespace kt::aiding {
namespace {

TEST(InsoleJacobians, ZeroVelocityWithLeverArmAndGyroBias) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    test::AidingJacobianState js(seed);
    eskf::State& state = js.state;
    const nav::NavBlocks& b = js.b;
    const Vec3 w = js.w_meas, r_S = js.r_S;
    const Eigen::Quaterniond q_BS = js.q_BS;
    // Central differences on O(10) inputs: 1e-6 separates right from wrong by orders (jacobian_checker.h).
    EXPECT_TRUE(test::expect_measurement_jacobian(
        state,
        [&](const eskf::State& s) {
          return insole_zero_velocity_measurement(nav::rigid_point(s, b, r_S, q_BS, w), 0.02);
        },
        1e-6));
  }
}

// The zero-velocity update at the CoP, interpolated from the foot origin and three axis points, is the update at
// the CoP itself: the same residual (to rounding) and a Jacobian that passes the finite-difference check.
TEST(InsoleJacobians, ZeroVelocityAtTheCopIsExactInterpolation) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    test::AidingJacobianState js(seed);
    const nav::NavBlocks& b = js.b;
    const Eigen::Quaterniond q_BS = js.q_BS;
    const Vec3 o_S = js.r_S, w = js.w_meas;
    const double h = 0.1;
    const Vec3 c_B(0.12, -0.07, 0.02);  // a CoP under the forefoot
    const auto axis = [&](int k) { return Vec3(o_S + q_BS.conjugate() * Vec3(Vec3::Unit(k) * h)); };
    const auto build = [&](const eskf::State& s) {
      const std::array<PointState, 3> axes = {nav::rigid_point(s, b, axis(0), q_BS, w),
                                              nav::rigid_point(s, b, axis(1), q_BS, w),
                                              nav::rigid_point(s, b, axis(2), q_BS, w)};
      return insole_zero_velocity_at(nav::rigid_point(s, b, o_S, q_BS, w), axes, h, c_B, 0.02);
    };
    const auto direct = insole_zero_velocity_measurement(
        nav::rigid_point(js.state, b, Vec3(o_S + q_BS.conjugate() * c_B), q_BS, w), 0.02);
    // Velocities of O(10) m/s: rounding of the affine combination is ~1e-14 relative.
    EXPECT_LT((build(js.state).residual - direct.residual).norm(), 1e-10);
    EXPECT_TRUE(test::expect_measurement_jacobian(js.state, build, 1e-6));
  }
}

TEST(InsoleStance, HysteresisAndMinimumDuration) {
  InsoleParams p;  // 75 kg: on at 147 N, off below 58.9 N
  StanceDetector d;
  EXPECT_FALSE(d.update(0.00, 100.0, p));
  EXPECT_TRUE(d.update(0.01, 200.0, p));
  EXPECT_TRUE(d.update(0.02, 100.0, p));   // between the thresholds: holds
  EXPECT_TRUE(d.update(0.03, 10.0, p));    // below off, but shorter than min_stance_s
  EXPECT_TRUE(d.update(0.04, std::nan(""), p));  // non-finite: holds
  EXPECT_FALSE(d.update(0.07, 10.0, p));
  ASSERT_EQ(d.phases().size(), 1u);
  EXPECT_DOUBLE_EQ(d.phases()[0].first, 0.01);
  EXPECT_DOUBLE_EQ(d.phases()[0].second, 0.07);
  EXPECT_FALSE(d.update(0.08, 100.0, p));  // between the thresholds from below: no stance
}

// A foot standing still for 30 s (the test motion at zero speed) with a biased accelerometer: the insole loaded
// throughout. With the zero-velocity updates the velocity stays at the noise; without them it drifts.
double standing_velocity_error(bool zupt, std::vector<Counter>* counters) {
  test::TestMotion motion;
  motion.speed = 0.0;
  motion.turn_rate = 0.0;
  motion.duration_s = 30.0;
  motion.acc_noise = 0.02;
  motion.gyr_noise = 0.002;
  motion.acc_bias = Vec3(0.0, 0.0, 0.0);
  motion.gyr_bias = Vec3(0.0, 0.0, 0.003);
  std::vector<ImuSample> imu;
  std::vector<test::MotionTruth> truth;
  motion.generate(imu, truth);
  // After the alignment, a slow push on the INS: a bias appears (the alignment has absorbed the initial one).
  for (std::size_t k = 0; k < imu.size(); ++k)
    if (imu[k].t.seconds() > 5.0) imu[k].f_S += Vec3(0.05, -0.04, 0.0);
  AidingStream s;
  s.info.name = "insole_right";
  s.info.type = "insole";
  s.info.channel_names = {"force", "cop_x", "cop_y", "cop_z"};
  s.info.channel_units = {"N", "m", "m", "m"};
  for (std::size_t k = 0; k < truth.size(); k += 2) {
    s.t.push_back(truth[k].t);
    for (double v : {700.0, 0.05, -0.06, 0.0}) s.values.push_back(v);
  }
  Registry reg = Registry::with_builtins();
  AidingSet set(reg);
  set.load(YAML::Load(std::string("- type: insoles\n  stream: insole_right\n  zero_velocity: ") +
                      (zupt ? "true" : "false") + "\n"),
           "test.yaml");
  set.bind(0, s.info);
  nav::Navigator nav(nav::NavParams{}, set);
  const auto sol = test::run_nav(nav, set, imu, {&s});
  if (counters) *counters = set.report()[0].counters;
  return sol.back().v_G.norm();
}

TEST(InsoleNav, ZeroVelocityInStanceHoldsTheVelocity) {
  std::vector<Counter> c;
  const double with = standing_velocity_error(true, &c);
  const double without = standing_velocity_error(false, nullptr);
  // 0.064 m/s^2 of unmodelled acceleration over 25 s: ~1.6 m/s free; with updates at 50 Hz the velocity stays at a
  // few mm/s (the accelerometer bias state absorbs the push).
  EXPECT_GT(without, 0.5);
  EXPECT_LT(with, 0.02) << with;
  std::uint64_t zupts = 0;
  for (const Counter& x : c)
    if (x.name == "zero_velocity_updates") zupts = x.value;
  EXPECT_GT(zupts, 1000u);
}

// A rigid-body host that records the module's contact reports (Host::report_contact, aiding/module.h).
class ReportingHost final : public Host {
 public:
  ReportingHost() : filter_(make_state()) {}
  std::string host_name() const override { return "reporting host"; }
  MountHandle resolve_mount(const MountSpec& m, std::string&) override {
    segments.push_back(m.segment);
    return MountHandle{static_cast<int>(segments.size()) - 1};
  }
  PointState point(MountHandle) const override {
    return nav::rigid_point(filter_.state(), b_, Vec3::Zero(), Eigen::Quaterniond::Identity(), Vec3::Zero());
  }
  Vec3 gravity_G() const override { return {0.0, 0.0, -9.81}; }
  eskf::Filter& filter() override { return filter_; }
  const eskf::Filter& filter() const override { return filter_; }
  bool heading_known() const override { return true; }
  void rotate_heading(double, double, const Vec3&) override {}
  void report_contact(MountHandle mount, const ContactReport& r) override { reports.emplace_back(mount.index, r); }
  std::vector<std::string> segments;
  std::vector<std::pair<int, ContactReport>> reports;

 private:
  eskf::State make_state() {
    eskf::State s;
    b_.q = s.add_so3("q", Eigen::Quaterniond::Identity(), 0.01);
    b_.p = s.add_vector<3>("p", Vec3::Zero(), 0.3);
    b_.v = s.add_vector<3>("v", Vec3::Zero(), 0.5);
    b_.bg = s.add_vector<3>("bg", Vec3::Zero(), 0.01);
    b_.ba = s.add_vector<3>("ba", Vec3::Zero(), 0.1);
    return s;
  }
  nav::NavBlocks b_;
  eskf::Filter filter_;
};

// Every sample with a finite force is reported at its time of validity: in stance with the CoP (when plausible),
// unloaded below stance_off, undecided between the thresholds while not in stance; a NaN force reports nothing.
TEST(InsoleContact, ReportsStanceSwingAndUndecidedToTheHost) {
  Registry reg = Registry::with_builtins();
  AidingSet set(reg);
  set.load(YAML::Load("- type: insoles\n  stream: insole_left\n  segment: LeftFoot\n  zero_velocity: false\n"
                      "  time_offset_s: 0.01\n"),
           "walk.yaml");
  StreamDescription d;
  d.name = "insole_left";
  d.type = "insole";
  d.channel_names = {"force", "cop_x", "cop_y", "cop_z"};
  d.channel_units = {"N", "m", "m", "m"};
  set.bind(0, d);
  ReportingHost host;
  set.setup(host);
  // 75 kg x 9.81: stance_on 0.2 = 147 N, stance_off 0.08 = 58.9 N.
  const double nan = std::nan("");
  struct In {
    double f, cop_x;
  };
  const std::vector<In> in = {{0.0, 0.0},    {100.0, 0.0},   {400.0, 0.05}, {400.0, nan},
                              {400.0, 0.9},  {100.0, 0.1},   {30.0, 0.0},   {nan, 0.0}, {-5.0, 0.0}};
  for (std::size_t k = 0; k < in.size(); ++k) {
    const std::vector<double> v = {in[k].f, in[k].cop_x, -0.07, 0.0};
    set.process(0, Sample{set.validity(0, Timestamp::from_seconds(0.1 * static_cast<double>(k))), v, 0}, false);
  }
  ASSERT_EQ(host.reports.size(), 7u);  // the NaN and the negative force report nothing
  const auto& r = host.reports;
  EXPECT_EQ(host.segments[static_cast<std::size_t>(r[0].first)], "LeftFoot");  // the instance's own mount
  EXPECT_EQ(r[0].second.t, Timestamp::from_seconds(0.01));                     // validity: stamp + time offset
  EXPECT_TRUE(!r[0].second.in_stance && r[0].second.unloaded);                 // 0 N: swing
  EXPECT_TRUE(!r[1].second.in_stance && !r[1].second.unloaded);                // 100 N rising: undecided
  EXPECT_TRUE(r[2].second.in_stance);                                          // 400 N: stance with its CoP
  EXPECT_EQ(r[2].second.force_N, 400.0);
  EXPECT_EQ(r[2].second.cop_B, Vec3(0.05, -0.07, 0.0));
  EXPECT_TRUE(r[3].second.in_stance && !r[3].second.cop_B.allFinite());        // no CoP: NaN
  EXPECT_TRUE(r[4].second.in_stance && !r[4].second.cop_B.allFinite());        // 0.9 m from the ankle: no CoP
  EXPECT_TRUE(r[5].second.in_stance);                                          // 100 N falling: still stance
  EXPECT_TRUE(!r[6].second.in_stance && r[6].second.unloaded);                 // 30 N: swing
  std::uint64_t reports = 0;
  for (const Counter& c : set.report()[0].counters)
    if (c.name == "contact_reports") reports = c.value;
  EXPECT_EQ(reports, 7u);
}

TEST(InsoleYaml, HysteresisOrderAndUnits) {
  Registry reg = Registry::with_builtins();
  AidingSet set(reg);
  try {
    set.load(YAML::Load("- type: insoles\n  stance_on: 0.1\n  stance_off: 0.2\n"), "walk.yaml");
    FAIL();
  } catch (const config::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("stance_off"), std::string::npos) << e.what();
  }
  try {
    AidingSet set2(reg);
    set2.load(YAML::Load("- type: insoles\n  zero_velocity_point: toe\n"), "walk.yaml");
    FAIL();
  } catch (const config::ConfigError& e) {
    EXPECT_EQ(e.line(), 2) << e.what();
    EXPECT_NE(std::string(e.what()).find("zero_velocity_point"), std::string::npos) << e.what();
  }
  InsoleModule m;
  StreamDescription d;
  d.name = "insole_left";
  d.channel_names = {"force"};
  d.channel_units = {"kg"};
  EXPECT_THROW(m.bind(d), std::invalid_argument);
}

// Where the foot is at rest during a force-based stance, on a simulated recording (`kinetrack simulate --aiding
// insoles`): the true speed of the foot IMU, of a fixed mid-foot point and of the point of the foot segment under
// the measured CoP, over the samples the detector calls stance. Prints the figures of docs/aiding_plugins.md
// section 10. KT_EVAL_RECORDING, KT_EVAL_TRUTH; KT_EVAL_INSOLE (default insole_right), KT_EVAL_FOOT (RightFoot).
// Skipped when KT_EVAL_RECORDING is unset.
TEST(InsoleEvaluation, WhereTheFootIsAtRest) {
  const char* rec = std::getenv("KT_EVAL_RECORDING");
  const char* tru = std::getenv("KT_EVAL_TRUTH");
  if (rec == nullptr || tru == nullptr) GTEST_SKIP() << "KT_EVAL_RECORDING / KT_EVAL_TRUTH not set";
  const std::string insole = std::getenv("KT_EVAL_INSOLE") ? std::getenv("KT_EVAL_INSOLE") : "insole_right";
  const std::string foot = std::getenv("KT_EVAL_FOOT") ? std::getenv("KT_EVAL_FOOT") : "RightFoot";
  io::RecordingReader r(rec);
  const io::StreamInfo* info = r.header().find_stream(insole);
  ASSERT_NE(info, nullptr) << insole;
  std::vector<Timestamp> t;
  std::vector<std::array<double, 4>> v;  // force, cop_x/y/z
  r.for_each_sample(info->id, [&](const io::SampleRecord& x) {
    t.push_back(x.t);
    v.push_back({x.values[0], x.values[1], x.values[2], x.values[3]});
  });
  const io::BodyKinematics body = io::read_body_kinematics(tru);
  const int seg = body.find_segment(foot);
  ASSERT_GE(seg, 0) << foot;
  io::RecordingReader tr(tru);
  const io::StreamInfo* sinfo = tr.header().find_stream("sensor_" + foot);
  ASSERT_NE(sinfo, nullptr);
  int vx = -1;
  for (std::size_t i = 0; i < sinfo->channel_names.size(); ++i)
    if (sinfo->channel_names[i] == "v_G_x") vx = static_cast<int>(i);
  std::vector<Timestamp> st;
  std::vector<Vec3> sv;
  tr.for_each_sample(sinfo->id, [&](const io::SampleRecord& x) {
    st.push_back(x.t);
    const std::size_t c = static_cast<std::size_t>(vx);
    sv.emplace_back(x.values[c], x.values[c + 1], x.values[c + 2]);
  });
  InsoleParams p;
  StanceDetector det;
  std::vector<double> s_imu, s_mid, s_cop;
  const Vec3 mid_B(0.08, -0.06, 0.0);
  std::size_t n = 0;
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (!det.update(t[k].seconds(), v[k][0], p)) continue;
    const auto it = std::lower_bound(body.t.begin(), body.t.end(), t[k]);
    const auto is = std::lower_bound(st.begin(), st.end(), t[k]);
    if (it == body.t.end() || is == st.end() || *it != t[k]) continue;
    const std::size_t i = body.index(static_cast<int>(it - body.t.begin()), seg);
    const Mat3 R = body.q_GB[i].toRotationMatrix();
    const auto speed = [&](const Vec3& r_B) { return (body.v_G[i] + body.w_G[i].cross(R * r_B)).norm(); };
    s_imu.push_back(sv[static_cast<std::size_t>(is - st.begin())].norm());
    s_mid.push_back(speed(mid_B));
    s_cop.push_back(speed(Vec3(v[k][1], v[k][2], v[k][3])));
    ++n;
  }
  ASSERT_GT(n, 10u);
  const auto stats = [](std::vector<double> x, const char* what) {
    double se = 0.0;
    for (double a : x) se += a * a;
    std::sort(x.begin(), x.end());
    std::printf("eval: %-28s speed in force stance: RMS %.3f m/s, median %.3f, 90th percentile %.3f m/s\n", what,
                std::sqrt(se / static_cast<double>(x.size())), x[x.size() / 2], x[x.size() * 9 / 10]);
  };
  std::printf("eval: %zu stance samples of %zu, %zu stance phases\n", n, t.size(), det.phases().size());
  stats(s_imu, "foot IMU (truth)");
  stats(s_mid, "mid-foot point (0.08,-0.06,0)");
  stats(s_cop, "foot point under the CoP");
}

}  // namespace
}  // namespace kt::aiding
