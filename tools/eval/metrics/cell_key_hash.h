#pragma once

#include <cstddef>
#include <cstdint>

namespace semedge::eval {

// Packs the grid-cell coordinates (ix, iy) into one key (their low 32 bits each).
inline uint64_t CellKey(int64_t ix, int64_t iy) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(ix)) << 32) | static_cast<uint64_t>(static_cast<uint32_t>(iy));
}

// Hash of a packed pair of grid-cell coordinates, for unordered maps of sparse grids. Packed
// coordinates are far from uniform; splitmix64's finalizer spreads them.
struct CellKeyHash {
  size_t operator()(uint64_t key) const {
    key ^= key >> 30;
    key *= 0xbf58476d1ce4e5b9ULL;
    key ^= key >> 27;
    key *= 0x94d049bb133111ebULL;
    key ^= key >> 31;
    return static_cast<size_t>(key);
  }
};

}  // namespace semedge::eval
