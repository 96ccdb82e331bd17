// Evaluation of the paper's comparison (§4) with objective metrics: leave-one-out synthesis of test
// sentences for several setups, under label errors and cut look-ahead.
//
// Setups: xrec and xrec-matched (EvalOptions::recognize: the x model with recognised test labels, and an x
// model trained on recognised labels too), gt (the ground truth projected into the truncated PCA space),
// xpost (X with post-processing: the linear-phase low-pass and the hold rule, what live synthesis gives),
// xzero (X with the unbounded zero-phase Butterworth instead: what the bounded low-pass costs), xpaper (X
// with the paper's one-frame closure rule), x (X without post-processing), ppost (P with post-processing),
// conly (C alone, no post-processing), ridge (X with the linear model and post-processing). Metrics per
// sentence: param_mse (the paper's loss (2) per frame on the PCA parameters against gt), lve (lip vertex
// error: per captured frame the largest vertex error over the mouth region against the captured mesh,
// averaged), closure (lip distance at the centre of every p/b/m, mean), closed_pct, closure_hold_pct and
// closure_lag_ms (MeasureClosure below), lag_ms (the cross-correlation lag of the mouth opening against
// gt's), open_corr (correlation of the predicted and the captured mouth opening over time), jitter (mean
// absolute second difference of the mouth-region vertices at 50 fps).
//
// Pure computation over a corpus; training goes through the ParallelFor handed in.
#pragma once

#include <functional>
#include <limits>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "core/base/random.h"
#include "core/model/face_model.h"

namespace speechmesh {

// Moves every internal boundary by N(0, sigma_ms) ms, keeping the order and every label at least min_ms
// long (also those that were shorter; if the sequence is too short for that, each keeps at least its own
// length); the first start and the last end stay. Deterministic for the Rng.
LabelSequence JitterLabels(const LabelSequence& labels, double sigma_ms, Rng& rng, double min_ms = 10.0);

// Lip closure at the p/b/m labels of a mouth-opening track (lip-centre distance per frame at `fps`); a
// frame is closed when its distance is at most `closed_threshold`.
struct ClosureMetrics {
  int bilabials = 0;                                             // labels inside the track
  double closed_pct = std::numeric_limits<double>::quiet_NaN();  // % of labels closed at their centre frame
  // Per label, the % of its occlusion's frames (HoldSpan: a nasal's whole label, a stop's without its
  // release) that are closed, averaged over the labels.
  double closure_hold_pct = std::numeric_limits<double>::quiet_NaN();
  // Signed time from a label's start to its first closed frame within the label +- 100 ms (but not before
  // the previous p/b/m's end), averaged over the labels that close there (NaN when none does).
  double closure_lag_ms = std::numeric_limits<double>::quiet_NaN();
};
ClosureMetrics MeasureClosure(std::span<const double> opening, const LabelSequence& labels,
                              const PhonemeInventory& inventory, double closed_threshold, double fps,
                              const BilabialOptions& options = {});
// The lag in ms (a multiple of the frame period) at which b best follows a: the argmax over |lag| <=
// max_lag_ms of the correlation of a[k] with b[k + lag]; positive when b is late.
double CrossCorrelationLagMs(std::span<const double> a, std::span<const double> b, double fps,
                             double max_lag_ms = 200.0);
// Pearson correlation over the common length (0 when either is constant or shorter than 2).
double Pearson(std::span<const double> a, std::span<const double> b);
// The lip-centre distance of every frame of `y`.
std::vector<double> MouthOpening(const PcaModel& pca, LipVertices lips, const Tracks& y);
// The closed-lip threshold of a model: `share` of its mouth width (the corners' distance on the neutral
// face), 2 % by default; of a blendshape model, `share` itself (its lip
// distance, |jawOpen - mouthClose|, is on the weights' scale of 1).
double ClosedThreshold(const FaceModel& model, double share = 0.02);
// Loudness of `audio` in dB (RMS over 20 ms frames centred on the frame times k / fps), floored at -100.
std::vector<double> LoudnessDb(std::span<const float> audio, int sample_rate, double fps, int frames);

struct SentenceMetrics {
  double param_mse = 0.0;
  double lve = 0.0;
  double closure = 0.0;  // NaN when the sentence has no p/b/m
  double closed_pct = 0.0;
  double closure_hold_pct = 0.0;
  double closure_lag_ms = 0.0;
  double lag_ms = 0.0;
  double open_corr = 0.0;
  double jitter = 0.0;
};

struct MetricInput {
  const PcaModel* pca = nullptr;
  LipVertices lips;
  std::vector<int> mouth;  // mouth-region vertices (all vertices when empty)
  double visual_fps = 50.0;
  double mesh_fps = 25.0;
  double closed_threshold = 0.0;      // for the closure metrics (ClosedThreshold)
  std::vector<double> frame_times{};  // the captured frames' times (seconds); empty: f / mesh_fps
};
// Metrics of predicted parameters (50 fps) against the ground-truth parameters (50 fps) and the captured
// mesh frames (mesh_fps, or at frame_times); `labels` for the p/b/m centres.
SentenceMetrics ComputeMetrics(const Tracks& predicted, const Tracks& truth, const MeshSequence& captured,
                               const LabelSequence& labels, const PhonemeInventory& inventory,
                               const MetricInput& in);

struct EvalOptions {
  int test_sentences = 10;
  std::vector<std::string> setups = {"gt", "xpost", "xzero", "xpaper", "x", "ppost", "conly", "ridge"};
  std::vector<double> jitter_ms = {0.0, 20.0, 40.0};
  std::vector<double> future_ms = {160.0};
  std::vector<double>
      latency_ms;      // latency budgets (ApplyLatencyBudget), each trained and tested at jitter 0
  TrainOptions train;  // features.set is chosen per setup; exclude is set per test sentence
  std::uint64_t seed = 1;
  // The test audio's channel (DegradeAudio): a gain, and white noise at this level (dBFS RMS; -inf: none).
  double test_gain_db = 0.0;
  double test_noise_dbfs = -std::numeric_limits<double>::infinity();
  // Labels recognised from audio (a sentence's index and its audio at the features' rate), for the
  // setups xrec (the x model, test labels from the recogniser) and xrec-matched (an x model trained on
  // recognised labels too, tested like xrec). Called for every test sentence and, for xrec-matched, for
  // every training sentence of every model: the caller may cache.
  std::function<LabelSequence(std::size_t sentence, std::span<const float> audio)> recognize;
};

// Applies a gain of `gain_db` to `audio` and adds white Gaussian noise of RMS `noise_dbfs` (none when it is
// -inf), deterministic for `seed`: another microphone's level and noise floor.
void DegradeAudio(std::vector<float>* audio, double gain_db, double noise_dbfs, std::uint64_t seed);

struct MetricSummary {
  double mean = 0.0;
  double sd = 0.0;
  int n = 0;
};
using MetricTable = std::map<std::string, MetricSummary>;  // metric -> summary

struct EvalResult {
  std::vector<std::string> test_names;
  // setup -> jitter (ms, as text) -> metrics, at the default (first) future extent
  std::map<std::string, std::map<std::string, MetricTable>> by_jitter;
  // setup -> future (ms, as text) -> metrics, at jitter 0
  std::map<std::string, std::map<std::string, MetricTable>> by_future;
  // setup -> latency budget (ms, as text) -> metrics, at jitter 0; and each budget's live total look-ahead
  std::map<std::string, std::map<std::string, MetricTable>> by_latency;
  std::map<std::string, double> latency_total_ms;
  // For the figure: the first test sentence's lip distance over time (50 fps) per setup, and its labels.
  std::map<std::string, std::vector<double>> figure_closure;
  LabelSequence figure_labels;
  std::string figure_sentence;
  // Test sentence -> the sentences its models were trained on (the leave-one-out record).
  std::map<std::string, std::vector<std::string>> trained_on;
  int forests_trained = 0;
  double seconds = 0.0;
};

// The test sentences: `n` indices spread evenly over the corpus.
std::vector<std::size_t> ChooseTestSentences(std::size_t corpus_size, int n);

using EvalProgress = std::function<void(int done, int total)>;
EvalResult Evaluate(const Corpus& corpus, const PhonemeInventory& inventory, const EvalOptions& options,
                    const EvalProgress& progress = {},
                    const RandomForest::ParallelFor& parallel = RandomForest::SequentialFor);

// Leave-voice-out (`eval --test-voices`): for each test voice V, one model per feature set is trained on
// every other voice's sentences except those of the test texts (a text is a sentence's transcript, or its
// name before the first '-' when it has none); it then synthesises the test texts in V (the held-out voice)
// and in every training voice (held-out sentences of voices it was trained on). The ratio of the two lip
// vertex errors says what an unheard voice costs. Sentences without a recorded voice are never tested and
// train every model.
struct VoiceEvalResult {
  std::vector<std::string> voices;      // every voice in the corpus, in order of appearance
  std::vector<std::string> test_texts;  // the held-out texts
  // test voice -> setup -> "held_out_voice" | "training_voices" -> metrics
  std::map<std::string, std::map<std::string, std::map<std::string, MetricTable>>> by_voice;
  std::map<std::string, std::vector<std::string>> trained_on;  // test voice -> training sentences
  int forests_trained = 0;
  double seconds = 0.0;
};
// `test_voices` empty: every voice in turn. options.test_sentences is the number of test texts; its
// setups, the first future extent and options.train apply (jitter and latency budgets do not).
VoiceEvalResult EvaluateVoices(const Corpus& corpus, const PhonemeInventory& inventory,
                               const EvalOptions& options, const std::vector<std::string>& test_voices,
                               const EvalProgress& progress = {},
                               const RandomForest::ParallelFor& parallel = RandomForest::SequentialFor);
std::string VoiceEvalJson(const VoiceEvalResult& r, const Corpus& corpus, const EvalOptions& options);
std::string VoiceEvalMarkdown(const VoiceEvalResult& r, const Corpus& corpus, const EvalOptions& options);

// results.json and results.md of an evaluation.
std::string EvalResultJson(const EvalResult& r, const Corpus& corpus, const EvalOptions& options);
std::string EvalResultMarkdown(const EvalResult& r, const Corpus& corpus, const EvalOptions& options);
// The figure after the paper's Fig. 2: mouth closure over time for gt, xpost and ppost, labels under it.
std::string EvalFigureSvg(const EvalResult& r, const PhonemeInventory& inventory);

}  // namespace speechmesh
