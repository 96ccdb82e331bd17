// A trained speechmesh model and the two things done with it: training from a corpus, and synthesis of
// face parameters from a recording (paper §3.2-§3.6).
//
// Training: PCA of the corpus meshes (D = 17); each sentence's parameter tracks upsampled from the capture
// rate to 50 fps by cubic splines, the bilabial constraint, long silences replaced by the neutral face;
// speech features X (or P, or C) per 50 fps frame; a multi-output random forest (or ridge) X -> Y; the
// low-pass cut-offs learned from the prepared tracks.
// Synthesis: features of the input, the regressor per frame, then the post-processing: the low-pass
// (zero phase offline, causal on request) and after it the bilabial constraint driven by the labels.
//
// Pure functions over what they are handed (the corpus is read through core/corpus.h); training takes a
// ParallelFor for the forest, so core starts no threads.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/face/corpus.h"
#include "core/face/mouth_channels.h"
#include "core/face/pca.h"
#include "core/face/visual.h"
#include "core/model/regressor.h"
#include "core/speech/features.h"

namespace speechmesh {

// The live budget (`train --latency live`): the phone recogniser's settings a model is made for, and how
// long a frame waits for its labels, counted on the recogniser's own progress (its heard time) rather than
// on the audio's, so that the live output is a function of the input alone (the daemon equals `synth
// --recognize`). The daemon runs its recognisers with these settings for the model.
struct LiveTiming {
  double label_wait_ms = -1.0;  // < 0: not a live model; else the wait past a frame's label need
  double stability_ms = 0.0;    // recognizer.stability_ms
  double block_ms = 20.0;       // recognizer.block_ms
  bool enabled() const { return label_wait_ms >= 0.0; }
  void Validate() const;  // throws speechmesh::Error naming the field
};

struct TrainOptions {
  FeatureConfig features;  // features.set chooses x, p or c
  PcaOptions pca;
  std::string regressor = "forest";  // forest | ridge
  ForestOptions forest;
  RidgeOptions ridge;
  double visual_fps = 50.0;
  bool bilabial_prep = true;  // the constraint on the training tracks
  BilabialOptions bilabial;
  SilenceOptions silence;
  double lowpass_share = 0.95;
  int smoother_frames = 3;           // L of the low-pass synthesis runs (stored in the model)
  std::vector<std::string> exclude;  // sentences left out (held-out tests); "s040-*": by name prefix
  // Labels for the speech features in place of the corpus's, per training sentence (its index in the
  // corpus and its audio at the features' rate): a phone recogniser's, so that the model is trained on
  // labels like those it will get live (the model's label_source becomes "recognized"). The visual
  // preparation (closure, silence) keeps the corpus's labels: they describe the captured face.
  std::function<LabelSequence(std::size_t sentence, std::span<const float> audio)> feature_labels;
  LiveTiming live;  // stored in the model (ApplyLiveBudget)
};

// A latency budget for live synthesis: the total look-ahead, max(audio, labels) + (L + 1) frames, that
// a model trained with these options asks for. Of the budget's B = floor(total / hop) frames, L =
// min(3, (B - 2) / 3) go to the low-pass, one to the bilabial constraint and A = B - L - 1 (at most
// 8, the paper's 160 ms) to the future extent of the MFCC context and of the SPV's label look-ahead; the
// constraint's ramps shrink to at most A + L frames so that the labels they need are in. 240 ms is the
// paper's window (A = 8, L = 3), 120 ms gives A = 4, L = 1, and 60 ms A = 2, L = 0. Throws Error below
// 2 frames (40 ms at 50 fps: A = 1, L = 0).
void ApplyLatencyBudget(double total_ms, TrainOptions* options);
// Named budgets: paper (240 ms), medium (120 ms), low (60 ms); a number is taken as milliseconds.
double LatencyBudgetMs(const std::string& name_or_ms);

// The live budget: everything between the voice and the face, the recogniser's lag included. The audio
// context's future is `audio_ms`, the labels' `labels_ms` (the SPV cut there), L = `smoother_frames`, the
// closure ramps at most audio + L frames, and a frame waits for its labels until the recogniser has heard
// `timing.label_wait_ms` past its label need. Its mouth-to-face bound is LiveLatencyMs().
struct LiveBudget {
  double audio_ms = 80.0;
  double labels_ms = 40.0;
  int smoother_frames = 1;
  LiveTiming timing{80.0, 0.0, 20.0};
};
// Throws Error when a field is out of range (audio below one hop, labels above audio, ...).
void ApplyLiveBudget(const LiveBudget& budget, TrainOptions* options);

struct TrainingSummary {
  std::string corpus_name;
  std::string corpus_hash;  // SHA-256 over the manifest and every sentence's files as used
  int sentences = 0;
  int frames = 0;  // 50 fps training frames
  int features = 0;
  double train_mse = 0.0;  // the paper's loss (2) per frame on the training data
  double seconds = 0.0;
  std::vector<double> explained;  // per component
  BilabialReport prep_bilabial;
  std::vector<std::string> sentence_names;  // the sentences trained on (not stored in the model file)
  std::vector<std::string> warnings;        // what training changed of what it was asked (not stored)
};

struct FaceModel {
  std::string feature_set;  // x, p, c
  FeatureConfig features;
  std::vector<std::string> inventory;  // phoneme names in S / P order
  std::string inventory_name;
  PcaModel pca;
  std::unique_ptr<Regressor> regressor;
  LowPassBank lowpass;
  Landmarks landmarks;
  std::vector<std::array<int, 3>> faces;
  Eigen::VectorXf neutral;  // D: the mean of the frames in long silences, or the corpus's neutral_frame
  double closed_lip = 0.0;
  double rest_lip = 0.0;
  double visual_fps = 50.0;
  BilabialOptions bilabial;
  int smoother_frames = 3;  // L of the linear-phase low-pass (FirSmoother) the model was made for
  // The labels it was trained on and so expects: "reference" (the corpus's) or "recognized" (a phone
  // recogniser's, `train --recognized-labels`); the daemon recognises every stream for the latter.
  std::string label_source = "reference";
  LiveTiming live;  // set for a live-budget model
  // A blendshape model (trained on a channels corpus, core/face/corpus.h): the weight names; the PCA
  // back-projects to one point per channel, its x the weight (ChannelWeights). Empty for a mesh model.
  std::vector<std::string> channels;
  // The mouth's full scales for avatar weights (core/face/mouth_channels.h): learned from the training
  // tracks for a landmark model (mouth_scale_learned), else the demo face's defaults.
  MouthScale mouth_scale;
  bool mouth_scale_learned = false;
  TrainingSummary summary;
  bool needs_labels() const { return feature_set != "c"; }
  bool is_channels() const { return !channels.empty(); }
  LipVertices lips() const { return {landmarks.upper_lip, landmarks.lower_lip}; }
};

using TrainProgress = std::function<void(const std::string& stage, int done, int total)>;

// The prepared 50 fps parameter tracks of one corpus sentence, and its features.
struct PreparedSentence {
  std::string name;
  Tracks y;
  FeatureMatrix x;
  LabelSequence labels;
};

FaceModel TrainFaceModel(const Corpus& corpus, const PhonemeInventory& inventory, const TrainOptions& options,
                         const TrainProgress& progress = {},
                         const RandomForest::ParallelFor& parallel = RandomForest::SequentialFor);

struct SynthOptions {
  bool post = true;  // low-pass and bilabial constraint
  // The streaming form (core/model/stream_synth.h), exactly what the daemon publishes for the same input.
  // With the FIR smoother and the hold rule (the defaults) the whole-track path computes the same frames.
  bool causal = false;
  int smoother_frames =
      -1;  // L, the FIR's half-length (frames of look-ahead of the low-pass); -1: the model's
  // fir (the default, offline and live) | zero-phase (the unbounded Butterworth; offline only, to compare)
  std::string smoother = "fir";
  ClosureRule closure = ClosureRule::kHold;  // kPaper: offline only, to compare
};

// Face parameters (frames x D, 50 fps) for an utterance. `labels` may be null for a "c" model; an "x" or
// "p" model without labels is an error that says so.
Tracks Synthesize(const FaceModel& model, std::span<const float> audio_16k, const LabelSequence* labels,
                  const PhonemeInventory& inventory, const SynthOptions& options = {});

// A blendshape model's weights of every frame of `y` (frames x D): frames x channels.size().
FeatureMatrix ChannelWeights(const FaceModel& model, const Tracks& y);
// What an avatar gets for `set` (core/face/mouth_channels.h) from any model, every frame of `y`:
// frames x AvatarChannels(model.channels, set).size(). A mesh model's are measured on its lips; a
// blendshape model's are its own weights (ARKit) or read from them (VRM).
// `phones` (kMeta): the phoneme labelled at each frame (FramePhones), or empty.
FeatureMatrix AvatarWeightTracks(const FaceModel& model, ChannelSet set, const Tracks& y,
                                 std::span<const std::string> phones = {});
// The phoneme labelled at t_k = k / fps for k = 0 .. frames - 1 (silence where none is), by name.
std::vector<std::string> FramePhones(const LabelSequence& labels, const PhonemeInventory& inventory,
                                     double fps, int frames);

// The inventory of a model: the one it was trained with must match by names.
void CheckInventory(const FaceModel& model, const PhonemeInventory& inventory);

}  // namespace speechmesh
