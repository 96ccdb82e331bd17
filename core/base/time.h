// Time inside speechmesh is an integer: microseconds for label times, sample indices for audio and
// frame indices for features. Seconds (double) exist only at the edges, for humans and files.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>

namespace speechmesh {

using Micros = std::int64_t;

inline constexpr Micros kMicrosPerSecond = 1'000'000;
inline constexpr Micros kForever = std::numeric_limits<Micros>::max() / 4;

inline Micros SecondsToMicros(double seconds) { return static_cast<Micros>(std::llround(seconds * 1e6)); }
inline double MicrosToSeconds(Micros us) { return static_cast<double>(us) / 1e6; }
inline Micros MillisToMicros(double ms) { return static_cast<Micros>(std::llround(ms * 1e3)); }

}  // namespace speechmesh
