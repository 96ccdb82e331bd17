// Articulator motion from phoneme labels and audio, for the demo corpus's synthetic performance capture.
//
// Coarticulation by dominance functions (Cohen & Massaro 1993): every labelled phoneme has a target value
// and a dominance for each articulator; the dominance peaks at the phoneme's centre and decays before it
// (anticipation) and after it (carry-over) at phoneme-specific rates, and an articulator's value is the
// dominance-weighted mean of the targets. Lip rounding anticipates far ahead, as in real speech.
// Bilabials (p, b, m) close the lips completely over their closure; labiodentals (f, v) tuck the lower lip.
// The acoustics shape the motion too: the jaw opens with the audio's short-time loudness, so the audio
// carries what the labels do not. Blinks and small brow and jaw motions in silences come from a seeded
// generator.
//
// Pure functions; thread-safe. ArticulationModel keeps a reference to its inventory.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "core/speech/labels.h"
#include "core/speech/phonemes.h"
#include "demo/face_rig.h"

namespace speechmesh {

struct MotionConfig {
  double jaw_loudness_gain = 0.6;    // share of the jaw opening that follows loudness
  double loudness_floor_db = -42.0;  // RMS level (dBFS) that counts as silent
  double loudness_range_db = 30.0;   // dB above the floor that count as fully loud
  double blink_rate_hz = 0.25;
  double idle_motion = 1.0;  // scale of the small motions in silences
  std::uint64_t seed = 1;
};

// Articulator targets and dominances per inventory phoneme.
class ArticulationModel {
 public:
  explicit ArticulationModel(const PhonemeInventory& inventory, MotionConfig config = {});

  // The articulation at times t_k = k / fps, k = 0 .. frames - 1. `audio` at `rate` gives the loudness.
  std::vector<Articulation> Track(const LabelSequence& labels, std::span<const float> audio, int rate,
                                  double fps, int frames) const;
  // The loudness envelope in [0, 1.3] at the same times (30 ms RMS windows).
  std::vector<double> Loudness(std::span<const float> audio, int rate, double fps, int frames) const;

 private:
  struct Target {
    std::array<double, Articulation::kCount> value{};
    std::array<double, Articulation::kCount> alpha{};   // dominance magnitude
    std::array<double, Articulation::kCount> before{};  // decay rate before the centre, 1/s
    std::array<double, Articulation::kCount> after{};   // decay rate after the centre, 1/s
  };
  MotionConfig config_;
  const PhonemeInventory& inventory_;
  std::vector<Target> targets_;  // per PhoneId
};

// Gaussian temporal smoothing of a track sampled at `fps` (sigma in seconds): what a capture system's
// temporal filtering does.
std::vector<Articulation> SmoothTrack(const std::vector<Articulation>& track, double fps, double sigma_s);
// Linear interpolation of a track at time t (seconds).
Articulation SampleTrack(const std::vector<Articulation>& track, double fps, double t);

}  // namespace speechmesh
