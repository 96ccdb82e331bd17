#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>

#include "core/base/error.h"
#include "core/face/mouth_channels.h"
#include "core/model/model_io.h"
#include "core/model/stream_synth.h"
#include "core/speech/audio.h"
#include "core/speech/feature_config.h"
#include "exporters/avatar.h"
#include "exporters/csv.h"
#include "exporters/livelink.h"
#include "exporters/tracks.h"
#include "platform/config_paths.h"
#include "platform/thread_pool.h"
#include "tools/cli/commands.h"
#include "tools/cli/progress.h"

namespace speechmesh::cli {
namespace {

// Training stages as lines, the trees as a progress bar.
class TrainProgressPrinter {
 public:
  void operator()(const std::string& stage, int done, int total) {
    if (stage == "trees") {
      bar_.Update(done, total);
    } else if (done == total) {
      std::fprintf(stderr, "train: %s done (%d) at %.1f s\n", stage.c_str(), total, bar_.elapsed());
    }
  }

 private:
  ProgressBar bar_{"trees"};
};

struct TrainCliOptions {
  std::string corpus, out, features = "x", config, regressor = "forest";
  int components = PcaOptions{}.components;
  int trees = 100, threads = 0, min_leaf = ForestOptions{}.min_samples_leaf, max_depth = 0,
      max_bins = ForestOptions{}.max_bins;
  double max_features = 1.0 / 3.0;
  std::uint64_t seed = 1;
  std::vector<std::string> exclude, settings;
  std::string latency;
  std::vector<std::string> live;  // key=value over LiveBudget's defaults
  bool recognized_labels = false;
  std::vector<std::string> recognizer_settings;
};

void RunTrain(const TrainCliOptions& c) {
  TrainOptions o;
  if (!c.config.empty()) {
    ApplyFeatureToml(ReadFileBytes(c.config, "config"), c.config, &o.features);
  }
  // The budget sets the context's and the SPV's future extents and L; --set keys still override.
  if (!c.live.empty() && !c.latency.empty() && c.latency != "live")
    throw Error("train: --live sets the live budget; it does not go with --latency " + c.latency);
  if (c.latency == "live" || !c.live.empty()) {
    ApplyLiveBudget(ParseLiveBudget(c.live), &o);
  } else if (!c.latency.empty()) {
    ApplyLatencyBudget(LatencyBudgetMs(c.latency), &o);
  }
  for (const auto& s : c.settings) ApplyFeatureSetting(s, &o.features);
  o.features.set = ParseFeatureSet(c.features);
  o.regressor = c.regressor;
  o.pca.components = c.components;
  o.forest.n_trees = c.trees;
  o.forest.seed = c.seed;
  o.forest.min_samples_leaf = c.min_leaf;
  o.forest.max_depth = c.max_depth;
  o.forest.max_features = c.max_features;
  o.forest.max_bins = c.max_bins;
  o.exclude = c.exclude;
  const Corpus corpus = Corpus::Open(c.corpus);
  const PhonemeInventory inv = LoadInventory();
  if (c.recognized_labels) {
    o.feature_labels =
        MakeRecognizedLabelProvider(c.recognizer_settings, inv, o.features.mfcc.sample_rate, "train");
  }
  TrainProgressPrinter progress;
  FaceModel m = TrainFaceModel(corpus, inv, o, std::ref(progress), ThreadPoolFor(c.threads));
  for (const auto& w : m.summary.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  SaveModel(c.out, m);
  const double live_ms = LiveLatencyMs(m);
  std::printf(
      "train: wrote %s: %s model on '%s', %d sentences, %d frames x %d features -> %d parameters; training "
      "MSE %.4g; live latency %lld ms%s; %.1f s\n",
      c.out.c_str(), c.features.c_str(), corpus.manifest().name.c_str(), m.summary.sentences,
      m.summary.frames, m.summary.features, m.pca.dim(), m.summary.train_mse,
      static_cast<long long>(live_ms > 0.0 ? std::llround(live_ms) : StreamLookahead(m, {}) / 1000),
      live_ms > 0.0 ? " (mouth to face, the recogniser included)" : "", m.summary.seconds);
}

struct SynthCliOptions {
  std::string model, audio, labels, out, livelink, avatar, weights, channels = "meta";
  bool no_post = false, causal = false, recognize = false;
  std::vector<std::string> recognizer_settings;
  int smoother_frames = -1;
  std::string smoother = "fir", closure = "hold";
};

void RunSynth(const SynthCliOptions& c) {
  const FaceModel m = LoadModel(c.model);
  const PhonemeInventory inv = LoadInventory();
  const Audio audio = ReadAudioFile(c.audio, AudioOptionsFor(m.features.mfcc));
  LabelSequence labels;
  if (c.recognize && !c.labels.empty()) throw Error("synth: --recognize or --labels, not both");
  if (!c.labels.empty()) labels = ReadLabelFile(c.labels, inv);
  // A live-budget model hears its labels as the daemon's recogniser gives them, block by block: the
  // frames are the daemon's for the same audio.
  const bool live = c.recognize && m.live.enabled() && m.needs_labels();
  std::optional<LiveSynthesis> heard;
  if (c.recognize) {
    if (m.features.mfcc.sample_rate != 16000) throw Error("synth: --recognize needs a 16 kHz model");
    if (live) {
      if (c.smoother != "fir")
        throw Error("synth: a live-budget model with --recognize runs the FIR low-pass");
      StreamOptions base;
      base.post = !c.no_post;
      base.smoother_frames = c.smoother_frames;
      heard = SynthesizeLive(c.recognizer_settings, m, audio.samples, inv, base, c.audio);
      labels = heard->labels;
    } else {
      labels = RecognizeRecording(c.recognizer_settings, audio.samples, inv, c.audio);
    }
  }
  const bool have_labels = !c.labels.empty() || c.recognize;
  SynthOptions so;
  so.post = !c.no_post;
  so.causal = c.causal;
  so.smoother_frames = c.smoother_frames;
  so.smoother = c.smoother;
  so.closure = ParseClosureRule(c.closure);
  const Tracks y = live ? heard->y : Synthesize(m, audio.samples, have_labels ? &labels : nullptr, inv, so);
  if (live) {
    std::int64_t degraded = 0;
    for (const char d : heard->degraded) degraded += d;
    std::printf("synth: live budget: %lld of %lld frames computed before their labels were final\n",
                static_cast<long long>(degraded), static_cast<long long>(heard->degraded.size()));
  }
  try {
    // The phoneme at each frame, for Meta's visemes (none without labels).
    const std::vector<std::string> phones =
        have_labels ? FramePhones(labels, inv, m.visual_fps, static_cast<int>(y.rows()))
                    : std::vector<std::string>{};
    if (!c.weights.empty()) {
      const ChannelSet set = ParseChannelSet(c.channels);
      WriteFeatureCsv(c.weights, AvatarChannels(m.channels, set), AvatarWeightTracks(m, set, y, phones),
                      1.0 / m.visual_fps);
      std::printf("synth: wrote %s: %s weights at %.0f fps\n", c.weights.c_str(), c.channels.c_str(),
                  m.visual_fps);
    }
    if (!c.avatar.empty()) {
      // The user's avatar, its morph targets named like the mouth's channels (ARKit's and VRM's) animated.
      if (c.out.size() < 4 || c.out.substr(c.out.size() - 4) != ".glb")
        throw Error("--avatar writes the animated avatar to --out, which must end in .glb");
      std::vector<std::string> names;
      FeatureMatrix w(y.rows(), 0);
      for (const ChannelSet set : {ChannelSet::kArkit, ChannelSet::kVrm, ChannelSet::kMeta}) {
        for (const std::string& n : AvatarChannels(m.channels, set)) names.push_back(n);
        const FeatureMatrix part = AvatarWeightTracks(m, set, y, phones);
        w.conservativeResize(Eigen::NoChange, w.cols() + part.cols());
        w.rightCols(part.cols()) = part;
      }
      const AvatarResult r = AnimateAvatar(c.avatar, c.out, names, w, m.visual_fps);
      std::string driven;
      for (const std::string& d : r.driven) driven += (driven.empty() ? "" : ", ") + d;
      std::printf("synth: wrote %s: %s animated (%s)\n", c.out.c_str(), c.avatar.c_str(), driven.c_str());
    } else {
      WriteTracks(c.out, m, y);
    }
    if (!c.livelink.empty()) {
      // ARKit weights of every frame (core/face/mouth_channels.h), as Live Link Face's CSV at 60 fps.
      WriteLiveLinkCsv(c.livelink, AvatarChannels(m.channels, ChannelSet::kArkit),
                       AvatarWeightTracks(m, ChannelSet::kArkit, y), m.visual_fps);
      std::printf("synth: wrote %s: ARKit weights in Live Link Face's CSV at 60 fps\n", c.livelink.c_str());
    }
  } catch (const Error& e) {
    throw Error(std::string("synth: ") + e.what());
  }
  std::string post = "no post-processing";
  if (so.post) {
    const int half = so.smoother_frames >= 0 ? so.smoother_frames : m.smoother_frames;
    post = so.smoother == "fir" ? "linear-phase low-pass of " + std::to_string(2 * half + 1) + " taps"
                                : std::string("zero-phase Butterworth low-pass");
    if (so.causal) post += ", streaming path";
    if (have_labels && m.needs_labels())
      post += std::string(", bilabial constraint (") + ClosureRuleName(so.closure) + ")";
  }
  std::printf("synth: wrote %s: %d frames at %.0f fps (%s%s)\n", c.out.c_str(), static_cast<int>(y.rows()),
              m.visual_fps, post.c_str(),
              c.recognize
                  ? ("; " + std::to_string(labels.labels.size()) + " recognised phone segments").c_str()
                  : "");
}

void RunInfo(const std::string& path) {
  const FaceModel m = LoadModel(path);
  const auto& s = m.summary;
  std::printf("model %s\n", path.c_str());
  std::printf("  checksum sha256 %s\n", ModelChecksum(path).c_str());
  std::printf("  features: %s, %d values per frame at %.0f fps; context past %.0f ms, future %.0f ms\n",
              m.feature_set.c_str(), m.regressor->input_dim(), m.visual_fps, m.features.context.past_ms,
              m.features.context.future_ms);
  const Lookahead la = FeatureLookahead(m.features);
  {
    const StreamOptions live;
    const int post_frames = m.smoother_frames + (m.needs_labels() ? 1 : 0);
    std::printf(
        "  look-ahead: audio %lld ms, labels %lld ms; post-processing %d frames (low-pass L = %d%s); total "
        "%lld ms\n",
        static_cast<long long>(la.audio_us / 1000), static_cast<long long>(la.labels_us / 1000), post_frames,
        m.smoother_frames, m.needs_labels() ? ", closure 1" : "",
        static_cast<long long>(StreamLookahead(m, live) / 1000));
  }
  if (m.live.enabled() && m.needs_labels()) {
    std::printf(
        "  live budget: recogniser stability %.0f ms, block %.0f ms; a frame waits for its labels until the "
        "recogniser has heard %.0f ms past them; mouth to face at most %.0f ms\n",
        m.live.stability_ms, m.live.block_ms, m.live.label_wait_ms, LiveLatencyMs(m));
  }
  std::printf("  inventory: %s (%zu phonemes)\n", m.inventory_name.c_str(), m.inventory.size());
  if (m.needs_labels()) {
    std::printf("  labels: trained on %s labels%s\n",
                m.label_source == "recognized" ? "the phone recogniser's" : "the corpus's (reference)",
                m.label_source == "recognized" ? " (speechmeshd recognises every stream for it)" : "");
  }
  if (m.is_channels()) {
    std::printf("  blendshape model: %zu channels (lips: %s - %s):", m.channels.size(),
                m.channels[static_cast<std::size_t>(m.landmarks.upper_lip)].c_str(),
                m.channels[static_cast<std::size_t>(m.landmarks.lower_lip)].c_str());
    for (const auto& n : m.channels) std::printf(" %s", n.c_str());
    std::printf("\n");
  }
  std::printf("  PCA: %d components of %d %s, explaining", m.pca.dim(), m.pca.size() / 3,
              m.is_channels() ? "channels" : "vertices");
  double acc = 0;
  for (double e : s.explained) acc += e;
  std::printf(" %.1f %% of the variance; per component (%%):", 100.0 * acc);
  for (double e : s.explained) std::printf(" %.1f", 100.0 * e);
  std::printf("\n");
  if (m.mouth_scale_learned) {
    std::printf(
        "  avatar mouth scale (learned, shares of the mouth width): lips %.3f, jaw %.3f, round %.3f, "
        "stretch %.3f, smile %.3f\n",
        m.mouth_scale.lips_full, m.mouth_scale.jaw_full, m.mouth_scale.round_full, m.mouth_scale.stretch_full,
        m.mouth_scale.smile_full);
  }
  if (const auto* f = dynamic_cast<const RandomForest*>(m.regressor.get())) {
    std::printf("  regressor: forest of %d trees, %zu nodes, depth up to %d\n", f->n_trees(),
                f->nodes().size(), f->max_depth_reached());
  } else {
    std::printf("  regressor: %s\n", m.regressor->kind().c_str());
  }
  std::printf("  low-pass cut-offs (Hz):");
  for (double c : m.lowpass.cutoff_hz()) std::printf(" %.1f", c);
  std::printf("\n  lips: closed %.4g, rest %.4g\n", m.closed_lip, m.rest_lip);
  std::printf("  trained on '%s' (sha256 %s): %d sentences, %d frames, training MSE %.4g, %.1f s\n",
              s.corpus_name.c_str(), s.corpus_hash.substr(0, 16).c_str(), s.sentences, s.frames, s.train_mse,
              s.seconds);
  std::printf(
      "  bilabial constraint on the training tracks: %d p/b/m, %d closed already, %d closed along G, %d "
      "along the "
      "gradient, %d not reached\n",
      s.prep_bilabial.bilabials, s.prep_bilabial.already_closed, s.prep_bilabial.closed,
      s.prep_bilabial.closed_by_gradient, s.prep_bilabial.not_reached);
}

}  // namespace

LiveBudget ParseLiveBudget(const std::vector<std::string>& settings) {
  LiveBudget b;
  for (const std::string& kv : settings) {
    const auto eq = kv.find('=');
    const std::string key = kv.substr(0, eq);
    double v = 0.0;
    const char* first = eq == std::string::npos ? nullptr : kv.data() + eq + 1;
    const char* last = kv.data() + kv.size();
    const bool number = first != nullptr && std::from_chars(first, last, v).ptr == last && first != last;
    if (!number) throw Error("--live '" + kv + "': use key=number");
    if (key == "audio_ms") {
      b.audio_ms = v;
    } else if (key == "labels_ms") {
      b.labels_ms = v;
    } else if (key == "smoother_frames") {
      b.smoother_frames = static_cast<int>(v);
    } else if (key == "wait_ms") {
      b.timing.label_wait_ms = v;
    } else if (key == "stability_ms") {
      b.timing.stability_ms = v;
    } else if (key == "block_ms") {
      b.timing.block_ms = v;
    } else {
      throw Error("--live '" + kv +
                  "': keys are audio_ms, labels_ms, smoother_frames, wait_ms, stability_ms, block_ms");
    }
  }
  return b;
}

Runner AddModelCommands(CLI::App& app) {
  auto t = std::make_shared<TrainCliOptions>();
  CLI::App* train = app.add_subcommand("train", "Train a model (PCA face model + regressor) on a corpus");
  train->add_option("--corpus", t->corpus, "Corpus directory")->required();
  train->add_option("--out", t->out, "Model file to write (atomically)")->required();
  train->add_option("--features", t->features, "x = [C, S] (the paper's), p (one-hot labels), c (MFCC only)")
      ->check(CLI::IsMember({"x", "p", "c"}))
      ->capture_default_str();
  train->add_option("--regressor", t->regressor, "forest or ridge")
      ->check(CLI::IsMember({"forest", "ridge"}))
      ->capture_default_str();
  train
      ->add_option("--components", t->components,
                   "D, the face model's principal components (capped by the data's rank, with a warning)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  train->add_option("--trees", t->trees, "Trees in the forest")->capture_default_str();
  train->add_option("--max-features", t->max_features, "Features tried per split: a share (<= 1) or a count")
      ->capture_default_str();
  train->add_option("--min-leaf", t->min_leaf, "Minimum samples per leaf")->capture_default_str();
  train->add_option("--max-depth", t->max_depth, "Maximum tree depth (0: unlimited)")->capture_default_str();
  train
      ->add_option("--max-bins", t->max_bins,
                   "Split search over each feature cut into this many bins of about equal counts (2-256); 0: "
                   "the exact search over every threshold")
      ->check(CLI::Range(0, 256))
      ->capture_default_str();
  train->add_option("--seed", t->seed, "Seed of the forest")->capture_default_str();
  train->add_option("--threads", t->threads, "Training threads (0: all cores)")->capture_default_str();
  train
      ->add_option("--exclude", t->exclude,
                   "Sentences to leave out (held-out tests); a trailing * matches a name prefix (s040-*)")
      ->delimiter(',');
  train->add_option("--latency", t->latency,
                    "Live latency budget: paper (240 ms), medium (120), low (60) or milliseconds; sets the "
                    "context's and the labels' look-ahead and the low-pass's L (default: the paper's). live: "
                    "the budget from the voice to the face, the phone recogniser included (--live)");
  train->add_option("--live", t->live,
                    "With --latency live: one key=value over its defaults: audio_ms=80 labels_ms=40 "
                    "smoother_frames=1 wait_ms=80 stability_ms=0 block_ms=20 (the recogniser's settings "
                    "and the label wait are stored in the model)");
  train->add_option("--config", t->config, "TOML feature configuration");
  train->add_option("--set", t->settings, "Override one feature configuration key");
  train->add_flag(
      "--recognized-labels", t->recognized_labels,
      "Compute the speech features from the phone recogniser's labels of each sentence instead of "
      "the corpus's (the face is still prepared with the corpus's): trained as it will be used live");
  train->add_option("--recognizer-set", t->recognizer_settings,
                    "With --recognized-labels: one recogniser key, e.g. recognizer.beam=1e-20");

  auto s = std::make_shared<SynthCliOptions>();
  CLI::App* synth = app.add_subcommand("synth", "Synthesise face parameters (or meshes) from a recording");
  synth->add_option("--model", s->model, "Model file")->required();
  synth->add_option("--audio", s->audio, "Audio file")->required();
  synth->add_option("--labels", s->labels, "Phoneme labels (x and p models need them, or --recognize)");
  synth->add_flag("--recognize", s->recognize,
                  "Labels from the audio, by the phone recogniser (as live; a live-budget model hears them "
                  "block by block, as the daemon runs it)");
  synth->add_option("--recognizer-set", s->recognizer_settings,
                    "With --recognize: one recogniser key, e.g. recognizer.stability_ms=200");
  synth->add_flag("--no-post", s->no_post, "Skip the low-pass and the bilabial constraint");
  synth->add_flag("--causal", s->causal,
                  "Run the streaming path (what speechmeshd publishes); gives the same frames as without");
  synth
      ->add_option("--smoother-frames", s->smoother_frames,
                   "Half-length L of the linear-phase low-pass (-1: the model's, set by train --latency)")
      ->capture_default_str();
  synth
      ->add_option(
          "--smoother", s->smoother,
          "fir (linear phase, L frames of look-ahead, as live) or zero-phase (whole-track Butterworth)")
      ->capture_default_str();
  synth
      ->add_option("--closure", s->closure,
                   "Bilabial rule: hold (closed through the occlusion) or paper (one frame, as the paper)")
      ->capture_default_str();
  synth
      ->add_option("--out", s->out,
                   ".csv (t,y1..yD), .npy, .glb (glTF with morph targets), or a directory of OBJ")
      ->required();
  synth->add_option(
      "--avatar", s->avatar,
      "Animate this .glb/.gltf instead: its morph targets named like the mouth's channels (ARKit's "
      "jawOpen, mouthClose, ...; VRM's A I U E O; Meta's sil, PP, ..., ou or viseme_PP, ...) get the "
      "weights; --out is then the .glb written");
  synth->add_option("--weights", s->weights,
                    "Also write the avatar weights of --channels as CSV (t, then the channel names), 50 fps");
  synth
      ->add_option(
          "--channels", s->channels,
          "The set --weights writes: arkit, vrm or meta (Meta's 15 visemes, from the face and --labels)")
      ->check(CLI::IsMember({"arkit", "vrm", "meta"}))
      ->capture_default_str();
  synth->add_option(
      "--livelink", s->livelink,
      "Also write ARKit blendshape weights (jawOpen, mouthClose, ...; core/face/mouth_channels.h) "
      "as Live Link Face's CSV at 60 fps");

  auto path = std::make_shared<std::string>();
  CLI::App* model = app.add_subcommand("model", "Inspect model files");
  model->require_subcommand(1);
  CLI::App* info = model->add_subcommand("info", "Settings, sizes, training summary and checksum of a model");
  info->add_option("model", *path, "Model file")->required();
  return [=] {
    if (train->parsed()) RunTrain(*t);
    if (synth->parsed()) RunSynth(*s);
    if (info->parsed()) RunInfo(*path);
  };
}

}  // namespace speechmesh::cli
