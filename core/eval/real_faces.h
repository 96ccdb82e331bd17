// Judged on real faces: models trained on a landmark corpus (core/face/landmark_take.h, made by
// `corpus import-video`) synthesise held-out takes from their audio, and are compared with the lips tracked
// in those takes' own video. A channels corpus (a face rig's weights animated from an actor's video) is
// judged alike: its opening is the lip distance |lip_open - lip_close|, its mouth error the mean absolute
// weight error over its mouth channels (Corpus::MouthRegion), its still face the training frames' mean.
//
// Folds: each fold holds out some sentences (a speaker's takes, or a take's tail) and trains every setup's
// model on the others. Setups: loudness (the audio's loudness envelope as the opening: a baseline for r
// and the lag), mean (the corpus's rest face, still: a baseline for the landmark error), c (C alone,
// forest), c-ridge, xrec (an x forest trained on the corpus's labels, tested on labels recognised from the
// test audio), xrec-matched (trained on recognised labels too) and xrec-ridge. Every model is synthesised
// with its post-processing (the low-pass, and the closure rule where it has labels). Models trained
// elsewhere and other tools' tracks (RealFaceOptions) are judged beside them.
// Metrics per held-out sentence, each at its captured frames' own times:
//   r          Pearson correlation of the predicted and the true opening (the inner-lip gap over the mouth
//              width; a mesh model's lip-centre distance), lag 0;
//   mouth_err  the mean distance of the 20 mouth points from the true ones (the corpus's units: IOD);
//   closures   the true closures (runs of frames whose normalised gap is at most closed_gap) during which
//              the prediction's normalised gap also falls to closed_gap or less, within closure_slack_ms;
//   lag_ms     the cross-correlation lag of the prediction behind the truth (positive: late).
//
// Pure computation over a corpus; training goes through the ParallelFor handed in.
#pragma once

#include <functional>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "core/model/face_model.h"

namespace speechmesh {

struct RealFaceOptions {
  std::vector<std::string> setups = {"loudness", "mean", "c", "xrec", "xrec-matched", "c-ridge"};
  // Held-out sentences (corpus indices) per fold; every other sentence trains the fold's models.
  std::vector<std::vector<std::size_t>> folds;
  TrainOptions train;
  double closed_gap = 0.04;        // a closed mouth: inner-lip gap at most this share of the mouth width
  double closure_slack_ms = 40.0;  // the prediction may close this much before or after a true closure
  // Models trained elsewhere (the quick start's rig model, say), each a setup of its own name: synthesised
  // from the held-out audio with recognised labels; their opening is the lip-centre distance over the
  // mouth corners' distance on their neutral face (no landmark error: another face).
  std::vector<std::pair<std::string, const FaceModel*>> fixed_models;
  // Labels recognised from a sentence's audio (its index, its audio at the features' rate): for xrec's
  // test labels and xrec-matched's training labels. The caller may cache.
  std::function<LabelSequence(std::size_t sentence, std::span<const float> audio)> recognize;
  // How a live-budget model (FaceModel::live, a fixed one or one trained with train.live) hears its test
  // audio: as the daemon's recogniser gives the labels, block by block (the caller's: core does not
  // recognise; recognizers/live_synthesis.h). Unset: such models hear the whole recognised labels too.
  std::function<Tracks(const FaceModel& model, std::span<const float> audio)> synthesize_live;
  // Other lip-sync tools' output (bench/peers/run.mjs), each a setup of its own name after the models: for
  // a held-out sentence, the tool's mouth opening at times t (seconds into the sentence's audio, rising;
  // any scale, as r and the lag do not depend on it) and whether it shows a closed mouth there (a closure
  // is found where it does). The opening at a frame is interpolated linearly, the closed mouth is the
  // nearest sample's. An empty track: the tool has none for that sentence, which is left out of its means.
  struct PeerTrack {
    std::vector<double> t, opening;
    std::vector<char> closed;
  };
  std::vector<std::string> peers;
  std::function<PeerTrack(const std::string& peer, const std::string& sentence)> peer_track;
};

struct RealFaceSentence {
  std::string name, setup;
  double r = 0.0, mouth_err = 0.0, lag_ms = 0.0;
  int closures = 0, closures_found = 0;
};

struct RealFaceSummary {
  double r = 0.0, r_sd = 0.0, mouth_err = 0.0, lag_ms = 0.0;
  int closures = 0, closures_found = 0, sentences = 0;
};

struct RealFaceResult {
  std::vector<RealFaceSentence> sentences;         // per held-out sentence and setup
  std::map<std::string, RealFaceSummary> summary;  // per setup: means over sentences, closures summed
  std::vector<std::string> setups;
  std::string units = "IOD";  // of the mouth error: IOD (landmarks), weight (a channels corpus)
  int forests_trained = 0;
  double seconds = 0.0;
};

// Throws Error when the corpus is not a landmark corpus of 68 points, a fold is empty or leaves nothing to
// train on, or a setup is unknown.
RealFaceResult EvaluateRealFaces(const Corpus& corpus, const PhonemeInventory& inventory,
                                 const RealFaceOptions& options,
                                 const std::function<void(int done, int total)>& progress = {},
                                 const RandomForest::ParallelFor& parallel = RandomForest::SequentialFor);

// The opening of a 68-point shape sequence (rows of x y z per point): inner-lip gap over mouth width.
std::vector<double> NormalisedLipGap(const FeatureMatrix& points);
// True closures found by a predicted opening, both sampled at the same frames (see the header comment).
void CountClosures(std::span<const double> truth, std::span<const double> predicted,
                   std::span<const double> times, double closed_gap, double slack_s, int* closures,
                   int* found);

std::string RealFaceMarkdown(const RealFaceResult& r, const std::string& title);
std::string RealFaceJson(const RealFaceResult& r);

}  // namespace speechmesh
