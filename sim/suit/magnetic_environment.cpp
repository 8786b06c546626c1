#include "sim/suit/magnetic_environment.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <stdexcept>
#include <system_error>
#include <utility>

#include "config/config.h"
#include "sim/errors/imu_error_model.h"
#include "sim/suit/yaml_read.h"

#ifndef KINETRACK_SOURCE_DIR
#error "KINETRACK_SOURCE_DIR must be defined (sim/suit/CMakeLists.txt)"
#endif

namespace kt::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kHuge = 1e300;
// The random streams of the suit live above the IMU error model's (0..15): 1001 draws the remanent moments of a
// magnetic source (sensor_index = the source's position in `disturbances:`).
constexpr auto kMagneticStream = static_cast<ErrorStream>(1001);
// A distributed source larger than this is a mistake (memory), not a scene.
constexpr double kMaxElements = 5e6;

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

double distance_to_segment(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double l2 = ab.squaredNorm();
  const double s = l2 > 0.0 ? std::clamp((p - a).dot(ab) / l2, 0.0, 1.0) : 0.0;
  return (p - (a + s * ab)).norm();
}

// Horizontal (x, y) distance from p to an element: the cut-off of a planar source is a disc around p, so that the
// field far above the source still sees every element below it within the disc.
double horizontal_distance(const Eigen::Vector3d& p, const MagneticEnvironment::Element& e) {
  const Eigen::Vector3d flat(p.x(), p.y(), 0.0);
  const Eigen::Vector3d a(e.a_G.x(), e.a_G.y(), 0.0);
  const Eigen::Vector3d b(e.b_G.x(), e.b_G.y(), 0.0);
  return e.line ? distance_to_segment(flat, a, b) : (flat - a).norm();
}

// 1 inside 0.75 cutoff, 0 beyond the cutoff, C1 smoothstep between.
double taper(double d, double cutoff) {
  const double r0 = 0.75 * cutoff;
  if (d <= r0) return 1.0;
  if (d >= cutoff) return 0.0;
  const double x = (cutoff - d) / (cutoff - r0);
  return x * x * (3.0 - 2.0 * x);
}

}  // namespace

Eigen::Vector3d earth_field_G(const EarthField& e) {
  const double i = e.inclination_deg * kDeg;
  const double d = e.declination_deg * kDeg;
  return e.magnitude_uT * Eigen::Vector3d(std::cos(i) * std::cos(d), -std::cos(i) * std::sin(d), -std::sin(i));
}

Eigen::Vector3d dipole_field_uT(const Eigen::Vector3d& r_G, const Eigen::Vector3d& m_G) {
  const double r2 = r_G.squaredNorm();
  if (r2 < kCoreRadius * kCoreRadius) return Eigen::Vector3d::Zero();
  const double r = std::sqrt(r2);
  const double inv_r3 = 1.0 / (r2 * r);
  return kMu0Over4PiUt * inv_r3 * (3.0 * m_G.dot(r_G) / r2 * r_G - m_G);
}

Eigen::Vector3d line_dipole_field_uT(const Eigen::Vector3d& p_G, const Eigen::Vector3d& a_G,
                                     const Eigen::Vector3d& b_G, const Eigen::Vector3d& lambda_G) {
  const double length = (b_G - a_G).norm();
  if (length < 1e-9) return dipole_field_uT(p_G - a_G, lambda_G * length);
  const Eigen::Vector3d ra = p_G - a_G;
  const Eigen::Vector3d rb = p_G - b_G;
  const double Ra = ra.norm();
  const double Rb = rb.norm();
  const double S = Ra + Rb;
  // S - L <= 2 d (d the distance to the segment), so only points with S - L < 2 kCoreRadius can be in the core.
  if (S - length < 2.0 * kCoreRadius && distance_to_segment(p_G, a_G, b_G) < kCoreRadius) {
    return Eigen::Vector3d::Zero();
  }
  const Eigen::Vector3d ea = ra / Ra;
  const Eigen::Vector3d eb = rb / Rb;
  // S - L cancels near the segment; (S - L) = (S^2 - L^2) / (S + L) with S^2 - L^2 = Ra^2 + Rb^2 + 2 Ra Rb - L^2
  // is no better, so it is used directly: its relative error is eps L / (S - L), 1e-11 at 0.1 m from a 60 m line.
  const double D = (S - length) * (S + length);
  const double g = -2.0 * length / D;
  const double g_prime = 4.0 * length * S / (D * D);
  const Eigen::Vector3d u = ea + eb;
  const Eigen::Vector3d h_lambda = g_prime * u.dot(lambda_G) * u +
                                   g * ((lambda_G - ea.dot(lambda_G) * ea) / Ra + (lambda_G - eb.dot(lambda_G) * eb) / Rb);
  return kMu0Over4PiUt * h_lambda;
}

// ---- MagneticEnvironment --------------------------------------------------------------------------------------------

MagneticEnvironment::MagneticEnvironment(const EarthField& earth) : earth_(earth), earth_G_(earth_field_G(earth)) {
  if (!earth_G_.allFinite()) throw std::invalid_argument("MagneticEnvironment: non-finite earth field");
}

void MagneticEnvironment::add_dipole(const Eigen::Vector3d& position_G, const Eigen::Vector3d& moment_G,
                                     const std::string& name) {
  if (!finite(position_G) || !finite(moment_G)) throw std::invalid_argument("add_dipole: non-finite input");
  exact_.push_back(Element{position_G, position_G, moment_G, false});
  info_.push_back({"dipole", name.empty() ? fmt::format("dipole[{}]", info_.size()) : name, 1, 0.0});
}

void MagneticEnvironment::add_line(const Eigen::Vector3d& a_G, const Eigen::Vector3d& b_G,
                                   const Eigen::Vector3d& lambda_G, const std::string& name, const std::string& type) {
  if (!finite(a_G) || !finite(b_G) || !finite(lambda_G)) throw std::invalid_argument("add_line: non-finite input");
  exact_.push_back(Element{a_G, b_G, lambda_G, true});
  info_.push_back({type, name.empty() ? fmt::format("{}[{}]", type, info_.size()) : name, 1, 0.0});
}

void MagneticEnvironment::add_group(std::vector<Element> elements, double cutoff_m, const std::string& type,
                                    const std::string& name, std::vector<Element> uncut) {
  if (!(cutoff_m >= 0.0) || !std::isfinite(cutoff_m)) {
    throw std::invalid_argument(fmt::format("add_group: cutoff_m must be finite and >= 0, got {}", cutoff_m));
  }
  for (const auto* list : {&elements, &uncut}) {
    for (const Element& e : *list) {
      if (!finite(e.a_G) || !finite(e.b_G) || !finite(e.moment_G)) {
        throw std::invalid_argument("add_group: non-finite element");
      }
    }
  }
  const std::size_t n = elements.size() + uncut.size();
  Group g;
  g.elements = std::move(elements);
  g.uncut = std::move(uncut);
  g.cutoff_m = cutoff_m;
  index_group(g);
  groups_.push_back(std::move(g));
  info_.push_back({type, name.empty() ? fmt::format("{}[{}]", type, info_.size()) : name, n, cutoff_m});
}

void MagneticEnvironment::set_disturbance_threshold_uT(double threshold_uT) {
  if (!(threshold_uT >= 0.0) || !std::isfinite(threshold_uT)) {
    throw std::invalid_argument("set_disturbance_threshold_uT: must be finite and >= 0");
  }
  threshold_uT_ = threshold_uT;
}

std::size_t MagneticEnvironment::element_count() const {
  std::size_t n = exact_.size();
  for (const Group& g : groups_) n += g.elements.size() + g.uncut.size();
  return n;
}

Eigen::Vector3d MagneticEnvironment::element_field(const Element& e, const Eigen::Vector3d& p_G) {
  return e.line ? line_dipole_field_uT(p_G, e.a_G, e.b_G, e.moment_G) : dipole_field_uT(p_G - e.a_G, e.moment_G);
}

void MagneticEnvironment::index_group(Group& g) {
  if (g.cutoff_m <= 0.0 || g.elements.empty()) return;  // exact: no index
  double half = 0.0;
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(kHuge), hi = Eigen::Vector2d::Constant(-kHuge);
  for (const Element& e : g.elements) {
    half = std::max(half, 0.5 * (e.b_G - e.a_G).norm());
    const Eigen::Vector2d mid = 0.5 * (e.a_G + e.b_G).head<2>();
    lo = lo.cwiseMin(mid);
    hi = hi.cwiseMax(mid);
  }
  g.reach_m = g.cutoff_m + half;
  const double cell = g.cutoff_m;
  g.origin = lo;
  g.nx = static_cast<int>(std::floor((hi.x() - lo.x()) / cell)) + 1;
  g.ny = static_cast<int>(std::floor((hi.y() - lo.y()) / cell)) + 1;
  const auto cell_of = [&](const Element& e) {
    const Eigen::Vector2d mid = 0.5 * (e.a_G + e.b_G).head<2>();
    const int ix = std::clamp(static_cast<int>(std::floor((mid.x() - g.origin.x()) / cell)), 0, g.nx - 1);
    const int iy = std::clamp(static_cast<int>(std::floor((mid.y() - g.origin.y()) / cell)), 0, g.ny - 1);
    return static_cast<std::size_t>(iy) * static_cast<std::size_t>(g.nx) + static_cast<std::size_t>(ix);
  };
  const std::size_t cells = static_cast<std::size_t>(g.nx) * static_cast<std::size_t>(g.ny);
  g.cell_start.assign(cells + 1, 0);
  for (const Element& e : g.elements) ++g.cell_start[cell_of(e) + 1];
  for (std::size_t c = 0; c < cells; ++c) g.cell_start[c + 1] += g.cell_start[c];
  g.order.resize(g.elements.size());
  std::vector<std::uint32_t> fill(g.cell_start.begin(), g.cell_start.end() - 1);
  for (std::size_t i = 0; i < g.elements.size(); ++i) {
    g.order[fill[cell_of(g.elements[i])]++] = static_cast<std::uint32_t>(i);
  }
}

Eigen::Vector3d MagneticEnvironment::group_field(const Group& g, const Eigen::Vector3d& p_G) const {
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const Element& e : g.uncut) b += element_field(e, p_G);
  if (g.cutoff_m <= 0.0) {
    for (const Element& e : g.elements) b += element_field(e, p_G);
    return b;
  }
  // Every element whose midpoint is within reach (cutoff + half-length) of p horizontally: the cells around p.
  const double cell = g.cutoff_m;
  const int x0 = std::max(0, static_cast<int>(std::floor((p_G.x() - g.reach_m - g.origin.x()) / cell)));
  const int x1 = std::min(g.nx - 1, static_cast<int>(std::floor((p_G.x() + g.reach_m - g.origin.x()) / cell)));
  const int y0 = std::max(0, static_cast<int>(std::floor((p_G.y() - g.reach_m - g.origin.y()) / cell)));
  const int y1 = std::min(g.ny - 1, static_cast<int>(std::floor((p_G.y() + g.reach_m - g.origin.y()) / cell)));
  for (int iy = y0; iy <= y1; ++iy) {
    for (int ix = x0; ix <= x1; ++ix) {
      const std::size_t c = static_cast<std::size_t>(iy) * static_cast<std::size_t>(g.nx) + static_cast<std::size_t>(ix);
      for (std::uint32_t k = g.cell_start[c]; k < g.cell_start[c + 1]; ++k) {
        const Element& e = g.elements[g.order[k]];
        const double d = horizontal_distance(p_G, e);
        if (d >= g.cutoff_m) continue;
        b += taper(d, g.cutoff_m) * element_field(e, p_G);
      }
    }
  }
  return b;
}

Eigen::Vector3d MagneticEnvironment::disturbance_exact_G(const Eigen::Vector3d& p_G) const {
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const Element& e : exact_) b += element_field(e, p_G);
  for (const Group& g : groups_) b += group_field(g, p_G);
  return b;
}

Eigen::Vector3d MagneticEnvironment::disturbance_G(const Eigen::Vector3d& p_G) const {
  if (cache_.spacing_m > 0.0 && (!exact_.empty() || !groups_.empty())) return cached_disturbance(p_G);
  return disturbance_exact_G(p_G);
}

// ---- lattice cache --------------------------------------------------------------------------------------------------

namespace {

constexpr int kB = MagneticEnvironment::kBlockNodes;
constexpr int kBlockBits = 21;                                  // per axis in the key
constexpr std::int64_t kBlockLimit = std::int64_t{1} << 20;    // |block index| < 2^20
constexpr std::uint64_t kBlockMask = (std::uint64_t{1} << kBlockBits) - 1;

std::uint64_t block_key(std::int64_t bx, std::int64_t by, std::int64_t bz) {
  return (static_cast<std::uint64_t>(bx) & kBlockMask) | ((static_cast<std::uint64_t>(by) & kBlockMask) << kBlockBits) |
         ((static_cast<std::uint64_t>(bz) & kBlockMask) << (2 * kBlockBits));
}

// floor division by kB for negative indices too
std::int64_t block_of(std::int64_t i) { return i >= 0 ? i / kB : -((-i + kB - 1) / kB); }

// The cubic convolution (Catmull-Rom, a = -1/2) weights of the nodes i-1, i, i+1, i+2 at t in [0, 1).
void catmull_rom(double t, double w[4]) {
  const double t2 = t * t, t3 = t2 * t;
  w[0] = 0.5 * (-t3 + 2.0 * t2 - t);
  w[1] = 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0);
  w[2] = 0.5 * (-3.0 * t3 + 4.0 * t2 + t);
  w[3] = 0.5 * (t3 - t2);
}

constexpr std::size_t kBytesPerBlock = 3 * kB * kB * kB * sizeof(double) + kB * kB * kB / 8 + 64;

}  // namespace

void MagneticEnvironment::set_cache(double spacing_m, double max_mb) {
  if (!std::isfinite(spacing_m) || spacing_m < 0.0 || (spacing_m > 0.0 && spacing_m < kMinCacheSpacing)) {
    throw std::invalid_argument(
        fmt::format("set_cache: spacing_m must be 0 (off) or >= {} m, got {}", kMinCacheSpacing, spacing_m));
  }
  if (!std::isfinite(max_mb) || !(max_mb > 0.0)) {
    throw std::invalid_argument(fmt::format("set_cache: max_mb must be finite and > 0, got {}", max_mb));
  }
  cache_ = Cache{};
  cache_.spacing_m = spacing_m;
  cache_.inv_spacing = spacing_m > 0.0 ? 1.0 / spacing_m : 0.0;
  cache_.max_mb = max_mb;
}

MagneticEnvironment::CacheStats MagneticEnvironment::cache_stats() const {
  CacheStats s;
  s.blocks = cache_.blocks.size();
  s.nodes_computed = cache_.nodes_computed;
  s.evictions = cache_.evictions;
  s.bytes = s.blocks * kBytesPerBlock;
  return s;
}

void MagneticEnvironment::clear_cache() const {
  cache_.blocks.clear();
  cache_.clock = 0;
}

MagneticEnvironment::Block* MagneticEnvironment::block_at(std::uint64_t key) const {
  auto it = cache_.blocks.find(key);
  if (it != cache_.blocks.end()) return it->second.get();
  const std::size_t cap = static_cast<std::size_t>(cache_.max_mb * 1048576.0 / static_cast<double>(kBytesPerBlock));
  if (cache_.blocks.size() + 1 > std::max<std::size_t>(cap, 16)) {
    // Drop the least recently used quarter (amortised O(1) per block); the values of a block never change, so a
    // dropped block comes back identical when a stencil needs it again.
    std::vector<std::pair<std::uint64_t, std::uint64_t>> age;  // (last use, key)
    age.reserve(cache_.blocks.size());
    for (const auto& [k, b] : cache_.blocks) age.emplace_back(b->last_use, k);
    const std::size_t drop = std::max<std::size_t>(1, age.size() / 4);
    std::nth_element(age.begin(), age.begin() + static_cast<std::ptrdiff_t>(drop - 1), age.end());
    for (std::size_t i = 0; i < drop; ++i) cache_.blocks.erase(age[i].second);
    cache_.evictions += drop;
  }
  auto block = std::make_unique<Block>();
  std::fill(std::begin(block->filled), std::end(block->filled), std::uint64_t{0});
  Block* raw = block.get();
  cache_.blocks.emplace(key, std::move(block));
  return raw;
}

Eigen::Vector3d MagneticEnvironment::cached_disturbance(const Eigen::Vector3d& p_G) const {
  const double h = cache_.spacing_m;
  const Eigen::Vector3d u = p_G * cache_.inv_spacing;
  constexpr double kLimit = static_cast<double>(kBlockLimit * kB - 4);
  if (!u.allFinite() || u.cwiseAbs().maxCoeff() >= kLimit) return disturbance_exact_G(p_G);
  std::int64_t i0[3];
  double w[3][4];
  for (int a = 0; a < 3; ++a) {
    const double f = std::floor(u[a]);
    i0[a] = static_cast<std::int64_t>(f) - 1;  // the first of the 4 stencil nodes
    catmull_rom(u[a] - f, w[a]);
  }
  const std::uint64_t now = ++cache_.clock;
  // The 4 nodes of an axis lie in one or two blocks: for each axis, the block of each node and its local index.
  std::int64_t blk[3][4];
  int loc[3][4];
  for (int a = 0; a < 3; ++a) {
    for (int n = 0; n < 4; ++n) {
      const std::int64_t i = i0[a] + n;
      blk[a][n] = block_of(i);
      loc[a][n] = static_cast<int>(i - blk[a][n] * kB);
    }
  }
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  std::uint64_t last_key = ~std::uint64_t{0};
  Block* block = nullptr;
  for (int c = 0; c < 4; ++c) {
    for (int bb = 0; bb < 4; ++bb) {
      const double wyz = w[1][bb] * w[2][c];
      for (int a = 0; a < 4; ++a) {
        const std::uint64_t key = block_key(blk[0][a], blk[1][bb], blk[2][c]);
        if (key != last_key) {
          block = block_at(key);
          block->last_use = now;
          last_key = key;
        }
        const int idx = loc[0][a] + kB * (loc[1][bb] + kB * loc[2][c]);
        double* v = block->v + 3 * idx;
        std::uint64_t& word = block->filled[idx >> 6];
        const std::uint64_t bit = std::uint64_t{1} << (idx & 63);
        if (!(word & bit)) {
          const Eigen::Vector3d node(static_cast<double>(i0[0] + a) * h, static_cast<double>(i0[1] + bb) * h,
                                     static_cast<double>(i0[2] + c) * h);
          const Eigen::Vector3d d = disturbance_exact_G(node);
          v[0] = d.x();
          v[1] = d.y();
          v[2] = d.z();
          word |= bit;
          ++cache_.nodes_computed;
        }
        const double wt = w[0][a] * wyz;
        b.x() += wt * v[0];
        b.y() += wt * v[1];
        b.z() += wt * v[2];
      }
    }
  }
  return b;
}

// ---- YAML -----------------------------------------------------------------------------------------------------------

namespace {

using suit_yaml::check_map;
using suit_yaml::fail;
using suit_yaml::read_double;
using suit_yaml::read_string;
using suit_yaml::read_vector2;
using suit_yaml::read_vector3;

const std::vector<std::string> kTypes = {"dipole", "steel_beam", "steel_floor", "ice_rink"};

// The optional double `name` of map `node`, or `fallback`.
double opt_double(const std::string& file, const YAML::Node& node, const std::string& prefix, const std::string& name,
                  double fallback, const std::string& unit, double min, double max) {
  const YAML::Node v = node[name];
  if (!v.IsDefined()) return fallback;
  return read_double(file, v, prefix + "." + name, unit, min, max);
}
const YAML::Node& required(const std::string& file, const YAML::Node& node, const YAML::Node& v,
                           const std::string& key) {
  if (!v.IsDefined()) fail(file, node, key, "missing required key");
  return v;
}

void read_dipole(const std::string& file, const YAML::Node& n, const std::string& p, const std::string& name,
                 MagneticEnvironment& env) {
  check_map(file, n, p, {"type", "name", "position", "moment_Am2"});
  const Eigen::Vector3d c = read_vector3(file, required(file, n, n["position"], p + ".position"), p + ".position", "m");
  const Eigen::Vector3d m =
      read_vector3(file, required(file, n, n["moment_Am2"], p + ".moment_Am2"), p + ".moment_Am2", "A m^2");
  env.add_dipole(c, m, name);
}

void read_beam(const std::string& file, const YAML::Node& n, const std::string& p, const std::string& name,
               MagneticEnvironment& env) {
  check_map(file, n, p, {"type", "name", "start", "end", "moment_per_m_Am", "induced_Am2_per_uT_m"});
  const Eigen::Vector3d a = read_vector3(file, required(file, n, n["start"], p + ".start"), p + ".start", "m");
  const Eigen::Vector3d b = read_vector3(file, required(file, n, n["end"], p + ".end"), p + ".end", "m");
  if ((b - a).norm() < 1e-3) fail(file, n["end"], p + ".end", "a steel_beam must be at least 1 mm long");
  const double remanent = opt_double(file, n, p, "moment_per_m_Am", 0.0, "A m^2/m", -1e6, 1e6);
  const double induced = opt_double(file, n, p, "induced_Am2_per_uT_m", 0.0, "A m^2/(uT m)", 0.0, 1e6);
  const Eigen::Vector3d t = (b - a).normalized();
  env.add_line(a, b, (remanent + induced * env.earth_G().dot(t)) * t, name, "steel_beam");
}

// The rectangle corner + size_m, checked.
void read_area(const std::string& file, const YAML::Node& n, const std::string& p, Eigen::Vector2d& corner,
               Eigen::Vector2d& size) {
  corner = read_vector2(file, required(file, n, n["corner"], p + ".corner"), p + ".corner", "m");
  size = read_vector2(file, required(file, n, n["size_m"], p + ".size_m"), p + ".size_m", "m");
  if (!(size.x() > 0.0 && size.y() > 0.0)) fail(file, n["size_m"], p + ".size_m", "both sizes must be positive");
}

void read_floor(const std::string& file, const YAML::Node& n, const std::string& p, const std::string& name,
                std::uint64_t seed, std::size_t index, MagneticEnvironment& env) {
  check_map(file, n, p,
            {"type", "name", "corner", "size_m", "depth_m", "spacing_m", "moment_sigma_Am2", "induced_Am2_per_uT",
             "cutoff_m"});
  Eigen::Vector2d corner, size;
  read_area(file, n, p, corner, size);
  const double depth = opt_double(file, n, p, "depth_m", 0.1, "m", 0.0, 1e3);
  const double spacing = opt_double(file, n, p, "spacing_m", 0.2, "m", 0.01, 1e3);
  const double sigma = opt_double(file, n, p, "moment_sigma_Am2", 0.2, "A m^2", 0.0, 1e6);
  const double induced = opt_double(file, n, p, "induced_Am2_per_uT", 0.0, "A m^2/uT", 0.0, 1e6);
  const double cutoff = opt_double(file, n, p, "cutoff_m", 2.0, "m", 0.0, 1e6);
  const double nx = std::floor(size.x() / spacing) + 1.0;
  const double ny = std::floor(size.y() / spacing) + 1.0;
  if (nx * ny > kMaxElements) {
    fail(file, n["spacing_m"].IsDefined() ? n["spacing_m"] : n, p + ".spacing_m",
         fmt::format("{:.0f} dipoles exceed the limit of {:.0f}: use a coarser spacing or a smaller area", nx * ny,
                     kMaxElements));
  }
  NoiseStream s(stream_seed(seed, index, kMagneticStream));
  std::vector<MagneticEnvironment::Element> el;
  el.reserve(static_cast<std::size_t>(nx * ny));
  const Eigen::Vector3d m_induced = induced * env.earth_G();
  for (int j = 0; j < static_cast<int>(ny); ++j) {
    for (int i = 0; i < static_cast<int>(nx); ++i) {
      const Eigen::Vector3d c(corner.x() + i * spacing, corner.y() + j * spacing, -depth);
      const double mx = s.normal(), my = s.normal(), mz = s.normal();
      el.push_back({c, c, sigma * Eigen::Vector3d(mx, my, mz) + m_induced, false});
    }
  }
  env.add_group(std::move(el), cutoff, "steel_floor", name);
}

void read_rink(const std::string& file, const YAML::Node& n, const std::string& p, const std::string& name,
               std::uint64_t seed, std::size_t index, MagneticEnvironment& env) {
  check_map(file, n, p,
            {"type", "name", "corner", "size_m", "pipe_axis", "pipe_spacing_m", "depth_m", "segment_length_m",
             "remanent_sigma_Am", "induced_Am2_per_uT_m", "cutoff_m"});
  Eigen::Vector2d corner, size;
  read_area(file, n, p, corner, size);
  std::string axis = "x";
  if (n["pipe_axis"].IsDefined()) {
    axis = read_string(file, n["pipe_axis"], p + ".pipe_axis");
    if (axis != "x" && axis != "y") fail(file, n["pipe_axis"], p + ".pipe_axis", "expected x or y");
  }
  const double spacing = opt_double(file, n, p, "pipe_spacing_m", 0.1, "m", 0.01, 1e3);
  const double depth = opt_double(file, n, p, "depth_m", 0.05, "m", 0.0, 1e3);
  const double piece = opt_double(file, n, p, "segment_length_m", 1.0, "m", 0.01, 1e3);
  const double sigma = opt_double(file, n, p, "remanent_sigma_Am", 4.0, "A m^2/m", 0.0, 1e6);
  const double induced = opt_double(file, n, p, "induced_Am2_per_uT_m", 0.2, "A m^2/(uT m)", 0.0, 1e6);
  const double cutoff = opt_double(file, n, p, "cutoff_m", 1.5, "m", 0.0, 1e6);
  const bool along_x = axis == "x";
  const double length = along_x ? size.x() : size.y();
  const double width = along_x ? size.y() : size.x();
  const double pipes = std::floor(width / spacing) + 1.0;
  const double pieces = std::ceil(length / piece);
  if (pipes * pieces > kMaxElements) {
    fail(file, n, p, fmt::format("{:.0f} pipe pieces exceed the limit of {:.0f}", pipes * pieces, kMaxElements));
  }
  const Eigen::Vector3d t = along_x ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d across = along_x ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitX();
  const Eigen::Vector3d lambda_induced = induced * env.earth_G().dot(t) * t;
  NoiseStream s(stream_seed(seed, index, kMagneticStream));
  std::vector<MagneticEnvironment::Element> el, whole;
  el.reserve(static_cast<std::size_t>(pipes * pieces));
  const Eigen::Vector3d base(corner.x(), corner.y(), -depth);
  for (int i = 0; i < static_cast<int>(pipes); ++i) {
    for (int k = 0; k < static_cast<int>(pieces); ++k) {
      const double s0 = k * piece;
      const double s1 = std::min(length, (k + 1) * piece);
      const Eigen::Vector3d a = base + i * spacing * across + s0 * t;
      const Eigen::Vector3d b = base + i * spacing * across + s1 * t;
      const double lx = s.normal(), ly = s.normal(), lz = s.normal();
      el.push_back({a, b, sigma * Eigen::Vector3d(lx, ly, lz), true});
    }
    // The induced part, uniform along the whole pipe: one line (= two poles at its ends), never cut off.
    if (lambda_induced.squaredNorm() > 0.0) {
      whole.push_back({base + i * spacing * across, base + i * spacing * across + length * t, lambda_induced, true});
    }
  }
  env.add_group(std::move(el), cutoff, "ice_rink", name, std::move(whole));
}

}  // namespace

MagneticEnvironment load_magnetic_environment(const YAML::Node& node, const std::string& file, std::uint64_t seed) {
  const std::string p = "magnetic";
  check_map(file, node, p,
            {"description", "inclination_deg", "declination_deg", "magnitude_uT", "disturbance_threshold_uT",
             "cache_spacing_m", "cache_max_mb", "disturbances"});
  if (node["description"].IsDefined()) read_string(file, node["description"], p + ".description");
  EarthField earth;
  earth.inclination_deg = opt_double(file, node, p, "inclination_deg", earth.inclination_deg, "deg", -90.0, 90.0);
  earth.declination_deg = opt_double(file, node, p, "declination_deg", earth.declination_deg, "deg", -180.0, 180.0);
  earth.magnitude_uT = opt_double(file, node, p, "magnitude_uT", earth.magnitude_uT, "uT", 0.0, 1e4);
  MagneticEnvironment env(earth);
  env.set_disturbance_threshold_uT(opt_double(file, node, p, "disturbance_threshold_uT", 2.0, "uT", 0.0, 1e6));
  const double spacing =
      opt_double(file, node, p, "cache_spacing_m", MagneticEnvironment::kDefaultCacheSpacing, "m", 0.0, 10.0);
  if (spacing > 0.0 && spacing < MagneticEnvironment::kMinCacheSpacing) {
    fail(file, node["cache_spacing_m"], p + ".cache_spacing_m",
         fmt::format("must be 0 (exact evaluation) or at least {} m", MagneticEnvironment::kMinCacheSpacing));
  }
  const double max_mb = opt_double(file, node, p, "cache_max_mb", MagneticEnvironment::kDefaultCacheMaxMb, "MB",
                                   1.0, 1048576.0);
  env.set_cache(spacing, max_mb);
  const YAML::Node list = node["disturbances"];
  if (!list.IsDefined()) return env;
  if (!list.IsSequence()) fail(file, list, p + ".disturbances", "expected a list of typed items (- type: ...)");
  for (std::size_t i = 0; i < list.size(); ++i) {
    const YAML::Node n = list[i];
    const std::string key = fmt::format("{}.disturbances[{}]", p, i);
    if (!n.IsMap()) fail(file, n, key, "expected a map with a `type:`");
    const YAML::Node type_node = n["type"];
    if (!type_node.IsDefined()) fail(file, n, key + ".type", "missing required key (one of: " + config::join_names(kTypes) + ")");
    const std::string type = read_string(file, type_node, key + ".type");
    std::string name;
    if (n["name"].IsDefined()) name = read_string(file, n["name"], key + ".name");
    if (type == "dipole") {
      read_dipole(file, n, key, name, env);
    } else if (type == "steel_beam") {
      read_beam(file, n, key, name, env);
    } else if (type == "steel_floor") {
      read_floor(file, n, key, name, seed, i, env);
    } else if (type == "ice_rink") {
      read_rink(file, n, key, name, seed, i, env);
    } else {
      fail(file, type_node, key + ".type",
           fmt::format("unknown disturbance type '{}'{} (known: {})", type, suit_yaml::did_you_mean(type, kTypes),
                       config::join_names(kTypes)));
    }
  }
  return env;
}

std::string magnetic_preset_dir() { return std::string(KINETRACK_SOURCE_DIR) + "/sim/suit/presets/magnetic"; }

std::vector<std::string> magnetic_preset_names() {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(magnetic_preset_dir(), ec)) {
    if (entry.path().extension() == ".yaml") names.push_back(entry.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

MagneticEnvironment load_magnetic_environment_file(const std::string& name_or_path, std::uint64_t seed) {
  const bool is_path = name_or_path.find('/') != std::string::npos || name_or_path.ends_with(".yaml");
  std::string path = name_or_path;
  if (!is_path) {
    path = magnetic_preset_dir() + "/" + name_or_path + ".yaml";
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      const auto names = magnetic_preset_names();
      throw config::ConfigError(name_or_path, 0, 0, "",
                                fmt::format("no magnetic environment preset '{}'{} (available: {})", name_or_path,
                                            suit_yaml::did_you_mean(name_or_path, names), config::join_names(names)));
    }
  }
  const YAML::Node root = config::load_file(path);
  check_map(path, root, "", {"magnetic"});
  const YAML::Node m = root["magnetic"];
  if (!m.IsDefined()) fail(path, root, "magnetic", "missing required key");
  return load_magnetic_environment(m, path, seed);
}

}  // namespace kt::sim
