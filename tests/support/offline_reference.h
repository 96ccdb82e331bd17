// What the daemon tests check streams against: a sentence of the shared demo corpus, its audio and labels,
// and its offline synthesis (`synth --causal`, the same core code the daemon runs).
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "clients/clients.h"
#include "core/model/face_model.h"
#include "core/model/stream_synth.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "tests/support/daemon_util.h"
#include "tests/support/trained_model.h"

namespace speechmesh::test {

struct Input {
  std::string audio, labels;
  std::int64_t frames = 0;
  Tracks offline;  // synth --causal
  std::vector<float> samples;
};

// The sentence's offline synthesis by model `m`.
inline Input Prepare(const FaceModel& m, const std::string& audio, const std::string& labels) {
  Input in{audio, labels, 0, {}, {}};
  in.samples = ReadAudioFile(audio).samples;
  const LabelSequence l = ReadLabelFile(labels, test::DefaultInventory());
  SynthOptions so;
  so.causal = true;
  in.offline = Synthesize(m, in.samples, &l, test::DefaultInventory(), so);
  in.frames = 1 + static_cast<std::int64_t>(in.samples.size()) / 320;
  return in;
}

// ... by the shared trained model.
inline Input Prepare(const std::string& audio, const std::string& labels) {
  return Prepare(test::SharedTrainedModel().model, audio, labels);
}

inline const Input& HeldOutSentence() {
  static const Input in = [] {
    const std::string dir = test::SharedTrainedModel().corpus + "/sentences/s008/";
    return Prepare(dir + "audio.wav", dir + "labels.lab");
  }();
  return in;
}

// The sentence replayed as fast as possible into `to` (an ingest endpoint) as `stream`.
inline clients::ReplayOptions ReplayOf(const std::string& to, const Input& in, const std::string& stream) {
  clients::ReplayOptions r;
  r.audio = in.audio;
  r.labels = in.labels;
  r.to = to;
  r.stream = stream;
  r.speed = 0.0;
  return r;
}
inline clients::ReplayOptions ReplayOf(const PrivateDaemon& d, const Input& in, const std::string& stream) {
  return ReplayOf(d.ingest, in, stream);
}

// Frames complete, in order, and equal to the offline path.
inline void ExpectMatchesOffline(const clients::SubscribeResult& r, const Input& in,
                                 const std::string& what) {
  ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), in.frames) << what;
  double worst = 0.0;
  for (std::size_t i = 0; i < r.frames.size(); ++i) {
    ASSERT_EQ(r.frames[i].seq, static_cast<std::int64_t>(i)) << what;
    EXPECT_NEAR(r.frames[i].t_media, 0.02 * static_cast<double>(i), 1e-9);
    for (int d = 0; d < in.offline.cols(); ++d) {
      worst = std::max(worst, std::abs(static_cast<double>(r.frames[i].coeffs[static_cast<std::size_t>(d)]) -
                                       in.offline(static_cast<Eigen::Index>(i), d)));
    }
  }
  EXPECT_LE(worst, 1e-4) << what;
  EXPECT_EQ(r.gaps, 0);
}

}  // namespace speechmesh::test
