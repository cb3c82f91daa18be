#pragma once

// SplitMix64 (Steele, Lea and Flood 2014): the counter-based hash behind every seeded stream of
// synth/ (volumes, transport paths, camera noise, sweep plans, truth renders), so that a value
// depends only on its seed and counter, never on which thread draws it.

#include <cstdint>

namespace lucent {

// SplitMix64's increment, the golden-ratio gamma.
inline constexpr uint64_t kSplitMixGamma = 0x9e3779b97f4a7c15ULL;

// SplitMix64's finaliser: a bijective 64-bit mix.
inline uint64_t SplitMixFinalise(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// One SplitMix64 output for state x: the finaliser of x + gamma.
inline uint64_t SplitMix64(uint64_t x) { return SplitMixFinalise(x + kSplitMixGamma); }

// A uniform number in [0, 1) of (seed, stream, counter): stream `stream` of a generator whose
// streams are told apart by `salt` (a constant of the caller's, e.g. the bytes of its name).
inline double SplitMixUniform(uint64_t seed, uint64_t salt, uint64_t stream, uint64_t counter) {
  const uint64_t key = SplitMixFinalise(seed ^ SplitMixFinalise(salt + stream));
  return static_cast<double>(SplitMixFinalise(key + kSplitMixGamma * (counter + 1)) >> 11) *
         0x1.0p-53;
}

}  // namespace lucent
