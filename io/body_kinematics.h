#pragma once
// Body kinematics: what a full-body engine outputs and what a truth file holds (docs/body_kinematics.md).
//
// Per segment and sample, in G (NWU) with B the ISB segment frame (origin at the proximal joint centre):
//   q_GB (body to global), p_G (m), v_G = dp_G/dt (m/s), a_G = dv_G/dt (m/s^2, kinematic: gravity NOT included),
//   w_G (rad/s, angular velocity in G: d(q_GB)/dt = (0, w_G) q_GB / 2), dw_G = dw_G/dt (rad/s^2, in G; equal to
//   R_GB dw_B since d(R_GB w_B)/dt = R_GB (w_B x w_B + dw_B)), as MVN outputs them.
// Optionally the whole-body centre of mass (p, v, a in G) and contact states (one 0/1 per contact landmark).
//
// Storage in the native recording format (io/recording.h, docs/recording_format.md):
//   - one stream per segment, type `segment_kinematics`, name `segment_<Name>` (prefix configurable), site = the
//     segment name, 19 channels q_GB_w q_GB_x q_GB_y q_GB_z p_G_xyz v_G_xyz a_G_xyz w_G_xyz dw_G_xyz;
//   - a stream `centre_of_mass`, type `centre_of_mass`, 9 channels p_G_xyz v_G_xyz a_G_xyz;
//   - a stream `contacts`, type `contacts`, one channel per contact landmark (name = landmark name), 0 or 1;
//   - header: `body` = the body dimensions (body_dimensions_to_json), `suit.model` = the model name, and
//     `extra.content` = "body_kinematics". A truth file is kind "truth"; an engine's result is kind "recording".
// Calibration phases (npose, transition, motion, ...) are the file's phase events.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "engine/time/timestamp.h"
#include "io/recording.h"
#include "models/anthropometry.h"

namespace kt::io {

inline constexpr std::string_view kSegmentKinematicsType = "segment_kinematics";
inline constexpr std::size_t kSegmentKinematicsChannels = 19;  // q_GB (4) + p, v, a, w, dw (5 x 3)
inline constexpr std::string_view kCentreOfMassType = "centre_of_mass";
inline constexpr std::size_t kCentreOfMassChannels = 9;
inline constexpr std::string_view kContactsType = "contacts";
inline constexpr std::string_view kBodyKinematicsContent = "body_kinematics";  // extra.content

// The header's `body` object: {height, arm_span, foot_length, mass, sex[, landmarks_measured]} (m, kg), the keys of
// the import session file (docs/import_formats.md).
nlohmann::json body_dimensions_to_json(const model::BodyDimensions& body);
// The reverse: `height` is required; the others default as in BodyDimensions. std::invalid_argument naming `where`
// and the key for a missing height, a wrong type or an unknown key (with a did-you-mean), or an invalid value.
model::BodyDimensions body_dimensions_from_json(const nlohmann::json& j, const std::string& where);

// One segment at one time (see the header comment for units and frames).
struct SegmentKinematics {
  Eigen::Quaterniond q_GB = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_G = Eigen::Vector3d::Zero();
  Eigen::Vector3d a_G = Eigen::Vector3d::Zero();
  Eigen::Vector3d w_G = Eigen::Vector3d::Zero();
  Eigen::Vector3d dw_G = Eigen::Vector3d::Zero();
};

// The whole-body centre of mass at one time, G.
struct CentreOfMassState {
  Eigen::Vector3d p_G = Eigen::Vector3d::Zero();  // m
  Eigen::Vector3d v_G = Eigen::Vector3d::Zero();  // m/s
  Eigen::Vector3d a_G = Eigen::Vector3d::Zero();  // m/s^2, kinematic
};

// A whole file's body kinematics, struct of arrays. Arrays are sample-major: segment i at sample k is at
// index(k, i) = k * segment_count + i.
struct BodyKinematics {
  std::string model;                 // "human23"; "" when the file names none
  model::BodyDimensions body;        // the subject
  double rate_hz = 0.0;              // nominal rate (Hz); 0 = irregular or unknown
  std::vector<std::string> segment_names;  // model order
  std::vector<Timestamp> t;                // one per sample, increasing
  std::vector<Eigen::Vector3d> p_G, v_G, a_G;
  std::vector<Eigen::Quaterniond> q_GB;
  std::vector<Eigen::Vector3d> w_G, dw_G;
  // Centre of mass: empty, or one per sample.
  std::vector<Eigen::Vector3d> com_p_G, com_v_G, com_a_G;
  // Contacts: empty, or contact_names.size() per sample (sample-major, 0 or 1).
  std::vector<std::string> contact_names;
  std::vector<std::uint8_t> contacts;
  // The file's events (phase boundaries, marks), in file order.
  std::vector<RecordingEvent> events;

  int segment_count() const { return static_cast<int>(segment_names.size()); }
  int sample_count() const { return static_cast<int>(t.size()); }
  std::size_t index(int sample, int segment) const {
    return static_cast<std::size_t>(sample) * segment_names.size() + static_cast<std::size_t>(segment);
  }
  bool has_com() const { return !com_p_G.empty(); }
  bool has_contacts() const { return !contact_names.empty() && !contacts.empty(); }
  int find_segment(std::string_view name) const;  // -1 when absent
  // Resizes every per-sample array for `samples` samples of the current segments (and CoM / contacts when
  // `with_com` / contact_names is non-empty).
  void resize(int samples, bool with_com);
  // The sizes agree with segment_count() and sample_count(); "" when consistent, else the first problem.
  std::string check() const;
};

// Sets the header fields of a body-kinematics file: body, suit.model, extra.content (other keys are kept).
void describe_body_kinematics(RecordingHeader& header, const std::string& model,
                              const model::BodyDimensions& body);

// Declares the body-kinematics streams on a writer the caller owns (which may hold other streams too) and writes
// samples from plain arrays without allocating.
class BodyKinematicsWriter {
 public:
  struct Options {
    std::string segment_prefix = "segment_";  // stream name = prefix + segment name
    bool centre_of_mass = false;              // declare the centre_of_mass stream
    std::vector<std::string> contact_names;   // declare a contacts stream with these channels (empty: none)
    double rate_hz = 0.0;                     // the streams' nominal rate
  };
  // std::invalid_argument for an empty or duplicate segment name (and whatever RecordingWriter::add_stream throws).
  BodyKinematicsWriter(RecordingWriter& writer, const std::vector<std::string>& segment_names,
                       const Options& options);

  // One sample of every segment (model order, segments.size() == segment_count()). std::invalid_argument for a
  // wrong count.
  void write(Timestamp t, std::span<const SegmentKinematics> segments);
  // std::logic_error when the stream was not declared.
  void write_com(Timestamp t, const CentreOfMassState& com);
  // One 0/1 per declared contact (any non-zero is written as 1).
  void write_contacts(Timestamp t, std::span<const std::uint8_t> in_contact);
  // Every sample of a BodyKinematics (its CoM and contacts when declared here and present there).
  void write_all(const BodyKinematics& body);

  int segment_count() const { return static_cast<int>(segment_streams_.size()); }

 private:
  RecordingWriter& writer_;
  std::vector<StreamId> segment_streams_;
  std::optional<StreamId> com_stream_;
  std::optional<StreamId> contacts_stream_;
  std::size_t contact_count_ = 0;
  std::vector<double> values_;  // scratch, sized once
};

// Writes `body` to a new file: header from describe_body_kinematics, every segment, CoM and contacts it has, its
// events. kind: truth or recording. `created` fixes the header time (deterministic output) when not empty.
void write_body_kinematics(const std::string& path, const BodyKinematics& body, RecordingKind kind,
                           const std::string& created = {});

// What reading found besides the data.
struct BodyKinematicsReadReport {
  RecordingKind kind = RecordingKind::kRecording;
  std::vector<std::string> warnings;  // damage (the recovery report), dropped samples; one line each
  std::size_t samples_dropped = 0;    // sample times not present in every segment stream
};

// Reads the segment streams (type segment_kinematics, in declaration order), the centre_of_mass and contacts
// streams and the events of a .ktr file (kind truth or recording). Samples are aligned by time: a time present in
// some segment streams only is dropped and counted (a warning names how many); CoM / contact samples missing at a
// kept time make that optional part empty (with a warning). A damaged file is read as far as it is intact (the
// recovery report's warnings are returned). Errors: FileError (cannot open), RecordingFormatError (bad header),
// FormatError naming the file for no segment_kinematics stream, a stream with the wrong channel count, a segment
// named twice, no sample common to all segments, or a bad `body` object.
BodyKinematics read_body_kinematics(const std::string& path, BodyKinematicsReadReport* report = nullptr);

}  // namespace kt::io
