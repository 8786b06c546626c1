#pragma once
// The magnetic field the virtual suit's magnetometers sit in: B_G(p) in uT at any point p (m, G = NWU), the earth
// field plus physically modelled disturbances (docs/virtual_suit.md, "Magnetic environment").
//
// Earth field. In simulation G's X axis is TRUE north; a declination makes magnetic north differ. With inclination
// I (dip, positive down, northern hemisphere), declination D (east of true north positive) and magnitude |B|:
//   B_earth_G = |B| (cos I cos D, -cos I sin D, -sin I)          (NWU: Y is west, so east is -Y; down is -Z)
// Defaults 64 deg, 3 deg, 48.5 uT: the IGRF-13 field at Munich (48.14 N, 11.58 E), epoch 2020.0, rounded.
//
// Disturbances are built from two closed-form elements (SI, mu0 / (4 pi) = 1e-7 T m / A; 1 T = 1e6 uT):
//   point dipole of moment m (A m^2) at c:  B(p) = 0.1 (3 (m . e) e - m) / |r|^3 uT,  r = p - c, e = r / |r|;
//   uniform line of dipoles from a to b with moment per length lambda (A m^2 / m = A m):
//     B(p) = 0.1 Hess(Psi)(p) lambda uT,  Psi(p) = ln((R_a + R_b + L) / (R_a + R_b - L))
//   (the exact integral of the dipole field along the segment: the dipole potential is -m . grad(1 / r), so the
//   line's potential is -lambda . grad(Psi) with Psi the potential of a unit line charge). With S = R_a + R_b,
//   e_a = (p - a) / R_a, e_b = (p - b) / R_b, u = e_a + e_b, D = S^2 - L^2:
//     Hess(Psi) = 4 L S / D^2 u u^T - 2 L / D ((I - e_a e_a^T) / R_a + (I - e_b e_b^T) / R_b).
// A point closer than kCoreRadius to an element is inside the steel: that element contributes nothing there.
// The sources of a scene (the YAML list `disturbances:`) expand into elements:
//   dipole       one point dipole;
//   steel_beam   one uniform line, lambda = (moment_per_m_Am + induced_Am2_per_uT_m (B_earth . t)) t, t the unit
//                axis (an elongated body magnetises along its axis: the transverse demagnetising factor 1/2 limits
//                transverse magnetisation to about 2 H, 1e-3 of the axial one for mu_r ~ 1000);
//   steel_floor  a grid of point dipoles at depth depth_m below z = 0, m_i = remanent N(0, moment_sigma_Am2^2) per
//                axis (seeded) + induced_Am2_per_uT B_earth;
//   ice_rink     parallel pipes at depth depth_m, every pipe_spacing_m, each cut into pieces of segment_length_m,
//                every piece a uniform line with lambda = remanent N(0, remanent_sigma_Am^2) per axis (seeded) +
//                induced_Am2_per_uT_m (B_earth . t) t. By linearity the induced part is one uniform line per WHOLE
//                pipe (uncut, always summed exactly: its field is that of two poles at the pipe's ends); only the
//                random remanent pieces are subject to the cut-off. (Cutting off the uniform part left artificial
//                poles on the cut-off circle: 4.5 uT RMS at 1.5 m, still 1.4 uT at 8 m.)
// Distributed sources (steel_floor, ice_rink) may set a far-field cut-off cutoff_m: their elements farther than
// cutoff_m from p HORIZONTALLY (a disc around p: the source is planar) are left out, faded smoothly (smoothstep
// over the outer quarter) so that B stays continuous; for random moments the RMS of what is left out is about
// 0.1 sigma sqrt(3 pi n) / (z^2 + (0.875 cutoff)^2) uT (n elements per m^2, sigma per axis, z the height above);
// elements are found through a 2D bucket grid, so an evaluation touches only the nearby ones. 0 = exact sum.
//
// Lattice cache (set_cache; YAML `cache_spacing_m`, `cache_max_mb`). With a spacing h > 0 the DISTURBANCE (the earth
// field is a constant and is added exactly) is interpolated from its values at the lattice nodes (i h, j h, k h),
// i, j, k integers, by tricubic Catmull-Rom (the tensor product of the 1D cubic convolution kernel with a = -1/2 over
// the 4 x 4 x 4 nodes around p): C1 in p, third order (error ~ h^3 |d^3 B| / 24 in smooth regions; near a source
// at distance d it grows like (h / d)^3 |B|). Each node is computed on first use from the exact sum
// (disturbance_exact_G) and memoised in blocks of 8 x 8 x 8 nodes held in a hash map keyed by the block's integer
// index; within a block only the nodes that a stencil touched are computed. A node's value depends only on its
// index, never on the order of evaluation, so the cached field is a fixed, deterministic function of p: evicting and
// recomputing, or a fresh copy, give bit-identical values. Memory is bounded: above cache_max_mb the least recently
// used quarter of the blocks is dropped (counted in cache_stats().evictions). Points whose node index leaves
// +-2^20 blocks per axis (e.g. 168 km at h = 0.02 m), or non-finite points, are evaluated exactly.
// Thread safety: with the cache OFF evaluation is const and thread-safe. With the cache ON, field_G / disturbance_G
// fill a mutable cache: one object must not be evaluated from two threads at once. A copy (ImuSynthesizer copies its
// environment) gets the same settings and an EMPTY cache of its own, so give each thread its own copy.
#include <Eigen/Core>

#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include <yaml-cpp/yaml.h>

namespace kt::sim {

inline constexpr double kMu0Over4PiUt = 0.1;  // mu0 / (4 pi) = 1e-7 T m / A, in uT m / A (x 1e6)
inline constexpr double kCoreRadius = 1e-3;   // m: closer than this to an element, it contributes nothing

// The earth's main field at the site. Defaults: IGRF-13 at Munich, 2020.0 (docs/virtual_suit.md).
struct EarthField {
  double inclination_deg = 64.0;  // deg, dip below the horizontal, positive down (northern hemisphere)
  double declination_deg = 3.0;   // deg, magnetic north east of true north (G's X axis) positive
  double magnitude_uT = 48.5;     // uT, total intensity
};
// B_earth_G = |B| (cos I cos D, -cos I sin D, -sin I), uT.
Eigen::Vector3d earth_field_G(const EarthField& earth);

// Closed-form elements (uT), exposed for tests and for other field models.
// Point dipole of moment m_G (A m^2) seen from r_G = p - c (m). Zero inside kCoreRadius.
Eigen::Vector3d dipole_field_uT(const Eigen::Vector3d& r_G, const Eigen::Vector3d& m_G);
// Uniform line of dipoles from a_G to b_G with moment per length lambda_G (A m^2 / m), at p_G. Zero inside
// kCoreRadius of the segment; a segment shorter than 1e-9 m is treated as a point dipole of moment lambda L.
Eigen::Vector3d line_dipole_field_uT(const Eigen::Vector3d& p_G, const Eigen::Vector3d& a_G,
                                     const Eigen::Vector3d& b_G, const Eigen::Vector3d& lambda_G);

class MagneticEnvironment {
 public:
  // One element: a point dipole (a == b, moment in A m^2) or a uniform line (moment per length in A m^2 / m).
  struct Element {
    Eigen::Vector3d a_G = Eigen::Vector3d::Zero();
    Eigen::Vector3d b_G = Eigen::Vector3d::Zero();
    Eigen::Vector3d moment_G = Eigen::Vector3d::Zero();
    bool line = false;
  };
  // A summary of one source, for reports and truth files.
  struct SourceInfo {
    std::string type;  // dipole, steel_beam, steel_floor, ice_rink
    std::string name;  // the YAML `name`, or "<type>[i]"
    std::size_t elements = 0;
    double cutoff_m = 0.0;
  };

  MagneticEnvironment() = default;  // the default earth field, no disturbances
  explicit MagneticEnvironment(const EarthField& earth);

  // Sources added in code (the YAML loader uses the same calls). Lines and dipoles added here are always summed
  // exactly; a distributed group (add_group) may have a cut-off. Throws std::invalid_argument on non-finite input
  // or a negative cut-off.
  void add_dipole(const Eigen::Vector3d& position_G, const Eigen::Vector3d& moment_G, const std::string& name = "");
  void add_line(const Eigen::Vector3d& a_G, const Eigen::Vector3d& b_G, const Eigen::Vector3d& lambda_G,
                const std::string& name = "", const std::string& type = "steel_beam");
  // `uncut` elements belong to the group but are always summed exactly (the ice rink's uniform induced magnetisation
  // of each whole pipe: cutting it off would leave artificial poles on the cut-off circle).
  void add_group(std::vector<Element> elements, double cutoff_m, const std::string& type, const std::string& name,
                 std::vector<Element> uncut = {});
  // |B - B_earth| above this (uT) flags a sample as magnetically disturbed. Default 2 uT (about 4 % of |B|).
  void set_disturbance_threshold_uT(double threshold_uT);

  const EarthField& earth() const { return earth_; }
  const Eigen::Vector3d& earth_G() const { return earth_G_; }  // uT
  double disturbance_threshold_uT() const { return threshold_uT_; }
  const std::vector<SourceInfo>& sources() const { return info_; }
  std::size_t element_count() const;

  // The total field B_G(p) (uT) and the disturbance alone (B_G - B_earth_G): the lattice interpolant when the cache
  // is on, else the exact sum. Exact mode: const, allocation-free, thread-safe. Cache on: see the header comment
  // (allocates when a new block is touched; not thread-safe on one object).
  Eigen::Vector3d field_G(const Eigen::Vector3d& p_G) const { return earth_G_ + disturbance_G(p_G); }
  Eigen::Vector3d disturbance_G(const Eigen::Vector3d& p_G) const;
  // The exact sum of the elements (with the groups' cut-offs), whatever the cache: what the lattice nodes hold.
  Eigen::Vector3d disturbance_exact_G(const Eigen::Vector3d& p_G) const;
  bool disturbed(const Eigen::Vector3d& B_G) const { return (B_G - earth_G_).norm() > threshold_uT_; }

  // The lattice cache: spacing_m > 0 turns it on (m, at least kMinCacheSpacing), 0 turns it off (exact evaluation);
  // max_mb (MB = 2^20 bytes, > 0) bounds its memory. Clears the cache. std::invalid_argument on bad values. Off by
  // default (in code and in YAML, kDefaultCacheSpacing); kRecommendedCacheSpacing when on.
  void set_cache(double spacing_m, double max_mb = kDefaultCacheMaxMb);
  double cache_spacing_m() const { return cache_.spacing_m; }
  double cache_max_mb() const { return cache_.max_mb; }
  struct CacheStats {
    std::size_t blocks = 0;          // blocks held now
    std::size_t nodes_computed = 0;  // exact evaluations for nodes since the cache was (re)set, recomputations included
    std::size_t evictions = 0;       // blocks dropped to stay under max_mb
    std::size_t bytes = 0;           // memory held by the blocks (approximate: block storage + hash map entry)
  };
  CacheStats cache_stats() const;
  void clear_cache() const;  // drops every block (the field does not change)

  // m, the YAML default: off. A lazily filled lattice pays only where stencils are reused; one pass of a walk
  // computes ~4.4 nodes per evaluation (docs/virtual_suit.md, "Lattice cache"), so it is opt-in.
  static constexpr double kDefaultCacheSpacing = 0.0;
  // m, the recommended spacing when on: interpolation error vs the exact sum 0.03 uT RMS, 0.43 uT max (ice rink,
  // 0.05..2 m height), 0.001 / 0.013 uT (office floor).
  static constexpr double kRecommendedCacheSpacing = 0.02;
  static constexpr double kDefaultCacheMaxMb = 512.0;    // MB
  static constexpr double kMinCacheSpacing = 1e-3;       // m
  static constexpr int kBlockNodes = 8;                  // nodes per block edge

 private:
  // The lazily filled lattice (mutable state behind a const evaluation). Copying gives the settings, not the blocks.
  struct Block {
    double v[3 * kBlockNodes * kBlockNodes * kBlockNodes];  // uT, node (x, y, z) at 3 * (x + 8 (y + 8 z))
    std::uint64_t filled[kBlockNodes * kBlockNodes * kBlockNodes / 64];
    std::uint64_t last_use = 0;
  };
  struct Cache {
    double spacing_m = 0.0;  // 0: off
    double inv_spacing = 0.0;
    double max_mb = kDefaultCacheMaxMb;
    std::unordered_map<std::uint64_t, std::unique_ptr<Block>> blocks;
    std::uint64_t clock = 0;
    std::size_t nodes_computed = 0;
    std::size_t evictions = 0;
    Cache() = default;
    Cache(const Cache& o) : spacing_m(o.spacing_m), inv_spacing(o.inv_spacing), max_mb(o.max_mb) {}
    Cache& operator=(const Cache& o) {
      if (this != &o) {
        spacing_m = o.spacing_m;
        inv_spacing = o.inv_spacing;
        max_mb = o.max_mb;
        blocks.clear();
        clock = nodes_computed = evictions = 0;
      }
      return *this;
    }
    Cache(Cache&&) = default;
    Cache& operator=(Cache&&) = default;
  };
  Eigen::Vector3d cached_disturbance(const Eigen::Vector3d& p_G) const;
  Block* block_at(std::uint64_t key) const;

  // A distributed source: its elements in a 2D bucket grid (x, y) of cell size cutoff_m.
  struct Group {
    std::vector<Element> elements;
    std::vector<Element> uncut;   // always summed exactly
    double cutoff_m = 0.0;        // 0: exact, every element
    double reach_m = 0.0;         // cutoff_m + the largest element half-length
    Eigen::Vector2d origin = Eigen::Vector2d::Zero();
    int nx = 0, ny = 0;
    std::vector<std::uint32_t> cell_start;  // nx * ny + 1 offsets into order
    std::vector<std::uint32_t> order;       // element indices by cell
  };
  static Eigen::Vector3d element_field(const Element& e, const Eigen::Vector3d& p_G);
  static void index_group(Group& g);
  Eigen::Vector3d group_field(const Group& g, const Eigen::Vector3d& p_G) const;

  EarthField earth_;
  Eigen::Vector3d earth_G_ = earth_field_G(EarthField{});
  double threshold_uT_ = 2.0;
  std::vector<Element> exact_;  // dipoles and beams: always summed exactly
  std::vector<Group> groups_;
  std::vector<SourceInfo> info_;
  mutable Cache cache_;
};

// The map under a scene file's `magnetic:` key (docs/virtual_suit.md): earth (inclination_deg, declination_deg,
// magnitude_uT), disturbance_threshold_uT, the lattice cache (cache_spacing_m, default
// MagneticEnvironment::kDefaultCacheSpacing, 0 = exact; cache_max_mb, default kDefaultCacheMaxMb) and the list
// `disturbances:`. `seed` draws the random remanent moments
// (each source from its own stream, by its position in the list). Throws config::ConfigError naming file:line:key.
MagneticEnvironment load_magnetic_environment(const YAML::Node& node, const std::string& file, std::uint64_t seed);
// A file with a top-level `magnetic:` map, or a preset name ("ice_rink" -> sim/suit/presets/magnetic/ice_rink.yaml).
MagneticEnvironment load_magnetic_environment_file(const std::string& name_or_path, std::uint64_t seed);
std::string magnetic_preset_dir();
std::vector<std::string> magnetic_preset_names();

}  // namespace kt::sim
