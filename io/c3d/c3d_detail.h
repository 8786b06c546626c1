#pragma once
// Internal to io/c3d: byte order of the three C3D processor formats (c3d.h) and the header word layout shared by
// the reader and the writer.
#include <bit>
#include <cctype>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

#include "io/c3d/c3d.h"

namespace kt::io::c3d_detail {

inline constexpr std::size_t kBlock = 512;
inline constexpr std::uint8_t kKey = 0x50;          // header byte 2: 'P'
inline constexpr int kProcessorBase = 83;           // parameter header byte 4 = 83 + processor type
inline constexpr std::uint16_t kEventKey = 0x3039;  // 12345: header words 148 and 150
inline constexpr int kMaxHeaderEvents = 18;
inline constexpr int kLabelsPerParameter = 255;     // LABELS, LABELS2, ...
inline constexpr long kMaxCount = 65535;            // points, analog values per frame: 16-bit header words

// Byte offsets (0-based) of header words (1-based in the spec): word w starts at 2 (w - 1).
constexpr std::size_t word(int w) { return static_cast<std::size_t>(w - 1) * 2; }

// Encoding and decoding of 16-bit integers and 32-bit floats for one processor format.
struct ByteOrder {
  C3dProcessor processor = C3dProcessor::kIntel;

  bool big_endian() const { return processor == C3dProcessor::kMips; }

  std::uint16_t u16(const std::uint8_t* p) const {
    return big_endian() ? static_cast<std::uint16_t>((p[0] << 8) | p[1])
                        : static_cast<std::uint16_t>((p[1] << 8) | p[0]);
  }
  std::int16_t i16(const std::uint8_t* p) const { return static_cast<std::int16_t>(u16(p)); }
  float f32(const std::uint8_t* p) const {
    if (processor == C3dProcessor::kDec) return decode_dec_float(p);
    std::uint32_t bits = 0;
    if (big_endian()) {
      bits = (static_cast<std::uint32_t>(p[0]) << 24) | (static_cast<std::uint32_t>(p[1]) << 16) |
             (static_cast<std::uint32_t>(p[2]) << 8) | static_cast<std::uint32_t>(p[3]);
    } else {
      bits = (static_cast<std::uint32_t>(p[3]) << 24) | (static_cast<std::uint32_t>(p[2]) << 16) |
             (static_cast<std::uint32_t>(p[1]) << 8) | static_cast<std::uint32_t>(p[0]);
    }
    return std::bit_cast<float>(bits);
  }

  void put_u16(std::uint8_t* p, std::uint16_t v) const {
    if (big_endian()) {
      p[0] = static_cast<std::uint8_t>(v >> 8);
      p[1] = static_cast<std::uint8_t>(v);
    } else {
      p[0] = static_cast<std::uint8_t>(v);
      p[1] = static_cast<std::uint8_t>(v >> 8);
    }
  }
  void put_i16(std::uint8_t* p, int v) const { put_u16(p, static_cast<std::uint16_t>(static_cast<std::int16_t>(v))); }
  void put_f32(std::uint8_t* p, float v) const {
    if (processor == C3dProcessor::kDec) {
      encode_dec_float(v, p);
      return;
    }
    const std::uint32_t bits = std::bit_cast<std::uint32_t>(v);
    if (big_endian()) {
      p[0] = static_cast<std::uint8_t>(bits >> 24);
      p[1] = static_cast<std::uint8_t>(bits >> 16);
      p[2] = static_cast<std::uint8_t>(bits >> 8);
      p[3] = static_cast<std::uint8_t>(bits);
    } else {
      p[0] = static_cast<std::uint8_t>(bits);
      p[1] = static_cast<std::uint8_t>(bits >> 8);
      p[2] = static_cast<std::uint8_t>(bits >> 16);
      p[3] = static_cast<std::uint8_t>(bits >> 24);
    }
  }
};

// Case-insensitive equality of group and parameter names (the guide: names are case insensitive).
inline bool iequal(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::toupper(static_cast<unsigned char>(a[i])) != std::toupper(static_cast<unsigned char>(b[i]))) return false;
  }
  return true;
}

// The name of the k-th label parameter (k = 0: "LABELS", 1: "LABELS2", ...).
inline std::string numbered(const std::string& base, int k) { return k == 0 ? base : base + std::to_string(k + 1); }

}  // namespace kt::io::c3d_detail
