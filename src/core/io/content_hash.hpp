#pragma once
// FNV-1a 64 of a byte string: the checkpoint's integrity hash (docs/output.md), and the mark by
// which densus tells a script it wrote from one edited since (docs/sweeps.md).
#include <cstddef>
#include <cstdint>
#include <string>

namespace densus {

constexpr std::uint64_t kFnvOffsetBasis = 14695981039346656037ull;

inline std::uint64_t fnv1a64(const char* data, std::size_t size, std::uint64_t basis = kFnvOffsetBasis) {
  std::uint64_t h = basis;
  for (std::size_t k = 0; k < size; ++k) {
    h ^= static_cast<unsigned char>(data[k]);
    h *= 1099511628211ull;
  }
  return h;
}

inline std::uint64_t fnv1a64(const std::string& text) { return fnv1a64(text.data(), text.size()); }

}  // namespace densus
