#pragma once
// Straight-line kernels of the core (payload update, velocity closed forms): the unroll pragma and
// the two-double vector they share.
#include <cstring>

/// Unrolls the small fixed-length loop that follows into straight-line code (GCC and Clang honour
/// this pragma; at -O2 GCC keeps most such loops otherwise).
#define SM_UNROLL _Pragma("GCC unroll 8")

namespace safetymap {

/// Two doubles in one SSE register (the GCC/Clang vector extension); lane-wise arithmetic.
using DoublePair = double __attribute__((vector_size(16)));

/// Loads p[0], p[1] as one pair (no alignment needed).
inline DoublePair load_pair(const double* p) {
  DoublePair v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}

/// Stores a pair into p[0], p[1] (no alignment needed).
inline void store_pair(double* p, const DoublePair& v) {
  std::memcpy(p, &v, sizeof(v));
}

}  // namespace safetymap
