#include "core/model/face_model.h"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>

#include "core/base/error.h"
#include "core/base/sha256.h"
#include "core/face/landmark_take.h"
#include "core/model/stream_synth.h"

namespace speechmesh {

FeatureMatrix ChannelWeights(const FaceModel& model, const Tracks& y) {
  if (!model.is_channels()) throw Error("model: not a blendshape model (it has no channels)");
  return PointsAsChannelFrames(model.pca.Reconstruct(y));
}

std::vector<std::string> FramePhones(const LabelSequence& labels, const PhonemeInventory& inventory,
                                     double fps, int frames) {
  std::vector<std::string> out(static_cast<std::size_t>(std::max(frames, 0)),
                               inventory.Name(inventory.silence()));
  std::size_t i = 0;
  for (int k = 0; k < frames; ++k) {
    const auto t = static_cast<Micros>(std::llround(k * 1e6 / fps));
    while (i < labels.labels.size() && labels.labels[i].end <= t) ++i;
    if (i < labels.labels.size() && labels.labels[i].start <= t)
      out[static_cast<std::size_t>(k)] = inventory.Name(labels.labels[i].phone);
  }
  return out;
}

FeatureMatrix AvatarWeightTracks(const FaceModel& model, ChannelSet set, const Tracks& y,
                                 std::span<const std::string> phones) {
  if (!model.is_channels()) {
    const std::span<const float> neutral(model.neutral.data(),
                                         static_cast<std::size_t>(model.neutral.size()));
    return MouthWeightTracks(set, model.pca, model.landmarks, neutral, y, model.mouth_scale, phones);
  }
  const FeatureMatrix w = ChannelWeights(model, y);
  const std::vector<std::string> names = AvatarChannels(model.channels, set);
  FeatureMatrix out(w.rows(), static_cast<Eigen::Index>(names.size()));
  for (Eigen::Index k = 0; k < w.rows(); ++k) {
    const auto at = static_cast<std::size_t>(k);
    BlendshapeAvatarWeights(set, model.channels, {w.row(k).data(), static_cast<std::size_t>(w.cols())},
                            {out.row(k).data(), static_cast<std::size_t>(out.cols())},
                            at < phones.size() ? std::string_view(phones[at]) : std::string_view());
  }
  return out;
}

void CheckInventory(const FaceModel& model, const PhonemeInventory& inventory) {
  bool same = static_cast<int>(model.inventory.size()) == inventory.size();
  for (int i = 0; same && i < inventory.size(); ++i)
    same = model.inventory[static_cast<std::size_t>(i)] == inventory.Name(i);
  if (!same) {
    throw Error("model: it was trained with the phoneme inventory '" + model.inventory_name + "' (" +
                std::to_string(model.inventory.size()) + " phonemes), not '" + inventory.name() + "' (" +
                std::to_string(inventory.size()) + ")");
  }
}

FaceModel TrainFaceModel(const Corpus& corpus, const PhonemeInventory& inventory, const TrainOptions& o,
                         const TrainProgress& progress, const RandomForest::ParallelFor& parallel) {
  const auto t0 = std::chrono::steady_clock::now();
  o.features.Validate();
  if (o.regressor != "forest" && o.regressor != "ridge") {
    throw Error("train: unknown regressor '" + o.regressor + "' (forest or ridge)");
  }
  if (std::abs(o.visual_fps * o.features.mfcc.hop_ms / 1000.0 - 1.0) > 1e-9) {
    throw Error("train: the visual frame rate (" + std::to_string(o.visual_fps) +
                " fps) must match the MFCC hop (" + std::to_string(o.features.mfcc.hop_ms) + " ms)");
  }
  // An entry ending in '*' excludes every sentence whose name starts with the rest (s040-*: s040 in every
  // voice); an entry that matches nothing is an error.
  auto matches = [](const std::string& pattern, const std::string& name) {
    if (!pattern.empty() && pattern.back() == '*')
      return name.rfind(pattern.substr(0, pattern.size() - 1), 0) == 0;
    return pattern == name;
  };
  for (const auto& ex : o.exclude) {
    bool any = false;
    for (const auto& e : corpus.manifest().sentences) any = any || matches(ex, e.name);
    if (!any) corpus.IndexOf(ex);  // throws, naming it
  }
  std::vector<std::size_t> use;
  for (std::size_t i = 0; i < corpus.size(); ++i) {
    const std::string& n = corpus.manifest().sentences[i].name;
    if (std::none_of(o.exclude.begin(), o.exclude.end(),
                     [&](const std::string& ex) { return matches(ex, n); }))
      use.push_back(i);
  }
  if (use.empty()) throw Error("train: no sentences left to train on");

  // Load, and PCA on every training frame.
  std::vector<CorpusSentence> sents;
  std::vector<std::string> m_names;
  Sha256 hash;
  hash.Update(corpus.manifest().ToToml());
  Eigen::Index total_frames = 0;
  std::vector<LabelSequence> feature_labels;  // o.feature_labels' per sentence
  for (std::size_t k = 0; k < use.size(); ++k) {
    sents.push_back(corpus.Load(use[k], inventory, o.features.mfcc.sample_rate));
    if (o.feature_labels) {
      feature_labels.push_back(o.feature_labels(use[k], sents.back().audio.samples));
      hash.Update("feature labels");
      hash.Update(FormatPlainLabels(feature_labels.back(), inventory));
    }
    const auto& e = corpus.manifest().sentences[use[k]];
    hash.Update(e.name);
    m_names.push_back(e.name);
    hash.Update(std::string_view(reinterpret_cast<const char*>(sents.back().mesh.frames.data()),
                                 static_cast<std::size_t>(sents.back().mesh.frames.size()) * sizeof(float)));
    hash.Update(std::string_view(reinterpret_cast<const char*>(sents.back().audio.samples.data()),
                                 sents.back().audio.samples.size() * sizeof(float)));
    hash.Update(FormatPlainLabels(sents.back().labels, inventory));
    total_frames += sents.back().mesh.num_frames();
    if (progress) progress("load", static_cast<int>(k + 1), static_cast<int>(use.size()));
  }
  // A channels corpus's sentences may come without labels: then only what needs none trains on them.
  {
    int unlabelled = 0;
    std::string first;
    for (const auto& s : sents) {
      if (s.labelled) continue;
      if (unlabelled++ == 0) first = s.name;
    }
    if (unlabelled > 0 && o.features.set != FeatureSet::kC && !o.feature_labels) {
      throw Error("train: " + std::to_string(unlabelled) + " sentence(s) of corpus '" + corpus.dir() +
                  "' have no phoneme labels (the first: '" + first +
                  "'): only a c model (--features c) or one on "
                  "recognised labels (--recognized-labels) trains on them");
    }
  }
  FeatureMatrix all(total_frames, 3 * corpus.num_vertices());
  Eigen::Index at = 0;
  for (const auto& s : sents) {
    all.middleRows(at, s.mesh.num_frames()) = s.mesh.frames;
    at += s.mesh.num_frames();
  }
  FaceModel m;
  const bool channels = corpus.manifest().is_channels();
  if (channels) {
    // K weights span at most K dimensions, fewer when channels move together (a rig's left and right):
    // components without variance would only add noise to the regression.
    PcaOptions po = o.pca;
    po.components = std::min(po.components, static_cast<int>(corpus.num_vertices()));
    m.pca = PcaModel::Fit(all, po);
    int rank = 0;
    for (Eigen::Index d = 0; d < m.pca.variances().size(); ++d)
      rank += m.pca.variances()[d] > 1e-6 * m.pca.total_variance() ? 1 : 0;
    if (rank < m.pca.dim() && po.explained_fraction <= 0.0) {
      po.components = std::max(1, rank);
      m.pca = PcaModel::Fit(all, po);
    }
    m.channels = corpus.manifest().channels;
  } else {
    // D is capped by the data's rank (flat landmarks, z = 0, span at most 2N dimensions), with a warning.
    PcaOptions po = o.pca;
    const int most = static_cast<int>(std::min<Eigen::Index>(all.rows() - 1, all.cols()));
    if (po.explained_fraction <= 0.0 && po.components > most) {
      m.summary.warnings.push_back("train: " + std::to_string(po.components) + " components asked for, the " +
                                   "data spans at most " + std::to_string(most) + ": " +
                                   std::to_string(most) + " kept");
      po.components = std::max(1, most);
    }
    m.pca = PcaModel::Fit(all, po);
    int rank = 0;
    for (Eigen::Index d = 0; d < m.pca.variances().size(); ++d)
      rank += m.pca.variances()[d] > 1e-9 * m.pca.total_variance() ? 1 : 0;
    if (rank < m.pca.dim() && po.explained_fraction <= 0.0) {
      m.summary.warnings.push_back("train: the corpus's frames have rank " + std::to_string(rank) + ": " +
                                   std::to_string(m.pca.dim()) + " components asked for, " +
                                   std::to_string(std::max(1, rank)) + " kept");
      po.components = std::max(1, rank);
      m.pca = PcaModel::Fit(all, po);
    }
  }
  all.resize(0, 0);
  if (progress) progress("pca", 1, 1);
  m.feature_set = std::string(FeatureSetName(o.features.set));
  m.features = o.features;
  if (m.features.norm.mode != NormMode::kNone && m.features.norm.prior_mean.empty()) {
    // The normalisation starts from the training speech's own statistics (raw MFCC).
    std::vector<FeatureMatrix> raw;
    std::vector<std::vector<float>> energy(sents.size());
    raw.reserve(sents.size());
    for (std::size_t i = 0; i < sents.size(); ++i)
      raw.push_back(ComputeMfcc(sents[i].audio.samples, m.features.mfcc, nullptr, &energy[i]));
    LearnNormPrior(raw, energy, m.features.mfcc, &m.features.norm);
  }
  for (int i = 0; i < inventory.size(); ++i) m.inventory.push_back(inventory.Name(i));
  m.inventory_name = inventory.name();
  m.landmarks = corpus.manifest().landmarks;
  m.faces = corpus.topology().faces;
  m.visual_fps = o.visual_fps;
  m.bilabial = o.bilabial;

  // Parameter tracks at 50 fps, one row per feature frame.
  const int hop = o.features.mfcc.hop_samples();
  std::vector<Tracks> tracks;
  for (const auto& s : sents) {
    const int k = 1 + static_cast<int>(s.audio.samples.size()) / hop;
    tracks.push_back(UpsampleSentence(s, m.pca.Project(s.mesh.frames), o.visual_fps, k));
  }
  m.closed_lip = ClosedLipDistance(m.pca, tracks, m.lips());
  // The neutral face: the mean of the frames inside long silences (the mean face if there are none).
  m.neutral = Eigen::VectorXf::Zero(m.pca.dim());
  long silent = 0;
  for (std::size_t i = 0; i < sents.size(); ++i) {
    if (!sents[i].labelled) continue;  // no labels, no known silence
    const auto mask = LongSilenceFrames(sents[i].labels, inventory, o.visual_fps,
                                        static_cast<int>(tracks[i].rows()), o.silence);
    for (Eigen::Index r = 0; r < tracks[i].rows(); ++r) {
      if (mask[static_cast<std::size_t>(r)]) {
        m.neutral += tracks[i].row(r).transpose();
        ++silent;
      }
    }
  }
  if (silent > 0) m.neutral /= static_cast<float>(silent);
  if (!corpus.manifest().neutral_frame.empty() && channels) {
    throw Error("train: corpus '" + corpus.dir() + "' is a channels corpus: its neutral_frame is not read");
  }
  if (!corpus.manifest().neutral_frame.empty()) {
    // A neutral face given by the corpus: its projection replaces the mean of the silent frames.
    const std::string path = corpus.PathOf(corpus.manifest().neutral_frame);
    const Mesh neutral = ReadMesh(path);
    if (neutral.num_vertices() != corpus.num_vertices()) {
      throw Error("train: neutral face '" + path + "' has " + std::to_string(neutral.num_vertices()) +
                  " vertices, the corpus " + std::to_string(corpus.num_vertices()));
    }
    m.pca.ProjectFrame({neutral.vertices.data(), static_cast<std::size_t>(neutral.vertices.size())},
                       {m.neutral.data(), static_cast<std::size_t>(m.neutral.size())});
  }
  m.rest_lip = LipDistance(m.pca, {m.neutral.data(), static_cast<std::size_t>(m.neutral.size())}, m.lips());
  for (std::size_t i = 0; i < sents.size(); ++i) {
    if (!sents[i].labelled) continue;  // neither p/b/m nor silences are known
    if (o.bilabial_prep) {
      const auto r = ApplyBilabialConstraint(&tracks[i], sents[i].labels, inventory, m.pca, m.lips(),
                                             m.closed_lip, m.rest_lip, o.visual_fps, o.bilabial);
      m.summary.prep_bilabial.bilabials += r.bilabials;
      m.summary.prep_bilabial.already_closed += r.already_closed;
      m.summary.prep_bilabial.closed += r.closed;
      m.summary.prep_bilabial.closed_by_gradient += r.closed_by_gradient;
      m.summary.prep_bilabial.not_reached += r.not_reached;
    }
    ReplaceSilence(&tracks[i], sents[i].labels, inventory, m.neutral, o.visual_fps, o.silence);
  }

  // A landmark corpus's avatar weights are scaled to its own mouths' range (the demo face's defaults
  // are in another face's proportions).
  const auto layout = corpus.manifest().info.find("layout");
  if (!channels && layout != corpus.manifest().info.end() && layout->second == kLandmarkLayout) {
    Eigen::Index n = 0;
    for (const auto& t : tracks) n += t.rows();
    Eigen::MatrixXf all_y(n, m.pca.dim());
    n = 0;
    for (const auto& t : tracks) {
      all_y.middleRows(n, t.rows()) = t;
      n += t.rows();
    }
    m.mouth_scale = LearnMouthScale(m.pca, m.landmarks,
                                    {m.neutral.data(), static_cast<std::size_t>(m.neutral.size())}, all_y);
    m.mouth_scale_learned = true;
  }

  // Features and the regression.
  std::vector<FeatureMatrix> xs;
  Eigen::Index rows = 0;
  for (std::size_t i = 0; i < sents.size(); ++i) {
    const LabelSequence& fl = o.feature_labels ? feature_labels[i] : sents[i].labels;
    xs.push_back(ComputeFeatures(sents[i].audio.samples, &fl, m.features, inventory));
    rows += xs.back().rows();
    if (progress) progress("features", static_cast<int>(i + 1), static_cast<int>(sents.size()));
  }
  FeatureMatrix x(rows, xs.front().cols());
  FeatureMatrix y(rows, m.pca.dim());
  at = 0;
  for (std::size_t i = 0; i < xs.size(); ++i) {
    x.middleRows(at, xs[i].rows()) = xs[i];
    y.middleRows(at, xs[i].rows()) = tracks[i];
    at += xs[i].rows();
  }
  xs.clear();
  if (o.regressor == "forest") {
    m.regressor = std::make_unique<RandomForest>(RandomForest::Train(
        x, y, o.forest,
        [&](int d, int t) {
          if (progress) progress("trees", d, t);
        },
        parallel));
  } else {
    m.regressor = std::make_unique<RidgeRegression>(RidgeRegression::Train(x, y, o.ridge));
  }
  m.lowpass = LowPassBank::Learn(tracks, o.visual_fps, o.lowpass_share);
  m.smoother_frames = o.smoother_frames;
  m.label_source = o.feature_labels ? "recognized" : "reference";
  m.live = o.live;

  const FeatureMatrix pred = m.regressor->PredictBatch(x);
  m.summary.corpus_name = corpus.manifest().name;
  m.summary.sentence_names = m_names;
  m.summary.corpus_hash = hash.HexDigest();
  m.summary.sentences = static_cast<int>(sents.size());
  m.summary.frames = static_cast<int>(rows);
  m.summary.features = static_cast<int>(x.cols());
  m.summary.train_mse = (pred - y).rowwise().squaredNorm().mean();
  m.summary.explained = m.pca.ExplainedRatio();
  m.summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return m;
}

Tracks Synthesize(const FaceModel& model, std::span<const float> audio, const LabelSequence* labels,
                  const PhonemeInventory& inventory, const SynthOptions& o) {
  CheckInventory(model, inventory);
  if (model.needs_labels() && labels == nullptr) {
    throw Error("synth: this is an '" + model.feature_set +
                "' model: it needs phoneme labels (--labels FILE)");
  }
  if (o.smoother != "fir" && o.smoother != "zero-phase")
    throw Error("synth: smoother '" + o.smoother + "': use fir or zero-phase");
  if (o.post && o.causal) {
    if (o.smoother != "fir" || o.closure != ClosureRule::kHold)
      throw Error("synth: the streaming path runs the fir smoother and the hold rule only");
    StreamOptions so;
    so.smoother_frames = o.smoother_frames;
    return SynthesizeStreaming(model, audio, labels, inventory, so);
  }
  const FeatureMatrix x =
      ComputeFeatures(audio, model.needs_labels() ? labels : nullptr, model.features, inventory);
  Tracks y = model.regressor->PredictBatch(x);
  if (o.post) {
    const int half = o.smoother_frames >= 0 ? o.smoother_frames : model.smoother_frames;
    y = o.smoother == "fir" ? FirSmoother(model.lowpass.cutoff_hz(), model.visual_fps, half).Smooth(y)
                            : model.lowpass.ZeroPhase(y);
    // After the filter, which otherwise reopens the lips; as live, only for a model that uses labels.
    if (labels != nullptr && model.needs_labels()) {
      BilabialOptions bo = model.bilabial;
      bo.rule = o.closure;
      ApplyBilabialConstraint(&y, *labels, inventory, model.pca, model.lips(), model.closed_lip,
                              model.rest_lip, model.visual_fps, bo);
    }
  }
  return y;
}

void ApplyLatencyBudget(double total_ms, TrainOptions* o) {
  const double hop = o->features.mfcc.hop_ms;
  const int budget = std::isfinite(total_ms) ? static_cast<int>(std::floor(total_ms / hop + 1e-9)) : 0;
  if (budget < 2) {
    throw Error("latency budget " + std::to_string(total_ms) + " ms: at least " + std::to_string(2 * hop) +
                " ms (one frame of audio look-ahead and one for the bilabial constraint)");
  }
  const int half = std::min(3, std::max(0, (budget - 2) / 3));
  const int audio = std::min(8, budget - half - 1);
  o->smoother_frames = half;
  o->features.context.future_ms = audio * hop;
  o->features.spv.future_ms = audio * hop;
  o->bilabial.spread_frames = std::min(o->bilabial.spread_frames, audio + half);
}

void LiveTiming::Validate() const {
  if (!std::isfinite(label_wait_ms) || label_wait_ms > 2000.0)
    throw Error("live label_wait_ms = " + std::to_string(label_wait_ms) + ": must be below 2000");
  if (!(stability_ms >= 0.0 && stability_ms <= 2000.0))
    throw Error("live stability_ms = " + std::to_string(stability_ms) + ": must be within 0..2000");
  if (!(block_ms >= 10.0 && block_ms <= 1000.0))
    throw Error("live block_ms = " + std::to_string(block_ms) + ": must be within 10..1000");
}

void ApplyLiveBudget(const LiveBudget& b, TrainOptions* o) {
  const double hop = o->features.mfcc.hop_ms;
  const int audio = static_cast<int>(std::floor(b.audio_ms / hop + 1e-9));
  if (audio < 1 || audio > 8)
    throw Error("live budget: audio look-ahead " + std::to_string(b.audio_ms) + " ms: 1..8 frames of " +
                std::to_string(hop) + " ms");
  if (!(b.labels_ms >= 0.0 && b.labels_ms <= audio * hop))
    throw Error("live budget: label look-ahead " + std::to_string(b.labels_ms) + " ms: 0..the audio's " +
                std::to_string(audio * hop) + " ms");
  if (b.smoother_frames < 0 || b.smoother_frames > 3)
    throw Error("live budget: smoother_frames " + std::to_string(b.smoother_frames) + ": 0..3");
  if (!b.timing.enabled()) throw Error("live budget: label_wait_ms must be at least 0");
  b.timing.Validate();
  o->smoother_frames = b.smoother_frames;
  o->features.context.future_ms = audio * hop;
  o->features.spv.future_ms = b.labels_ms;
  o->bilabial.spread_frames = std::min(o->bilabial.spread_frames, audio + b.smoother_frames);
  o->live = b.timing;
}

double LatencyBudgetMs(const std::string& s) {
  if (s == "paper") return 240.0;
  if (s == "medium") return 120.0;
  if (s == "low") return 60.0;
  double v = 0.0;
  const char* end = s.data() + s.size();
  const auto [ptr, ec] = std::from_chars(s.data(), end, v);
  if (ec != std::errc() || ptr != end || !(v > 0.0))
    throw Error("latency '" + s + "': use paper, medium, low or a number of milliseconds");
  return v;
}

}  // namespace speechmesh
