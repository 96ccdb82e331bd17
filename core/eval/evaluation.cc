#include "core/eval/evaluation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>

#include "core/base/error.h"
#include "core/base/text.h"
#include "core/model/stream_synth.h"

namespace speechmesh {
namespace {

Eigen::Vector3f CapturedVertex(const MeshSequence& m, int f, int v) {
  const auto r = m.frames.row(f);
  return {r[3 * v], r[3 * v + 1], r[3 * v + 2]};
}

MetricSummary Summarise(const std::vector<double>& v) {
  MetricSummary s;
  std::vector<double> ok;
  for (double x : v) {
    if (std::isfinite(x)) ok.push_back(x);
  }
  s.n = static_cast<int>(ok.size());
  if (ok.empty()) {
    s.mean = std::numeric_limits<double>::quiet_NaN();
    return s;
  }
  for (double x : ok) s.mean += x;
  s.mean /= static_cast<double>(ok.size());
  for (double x : ok) s.sd += (x - s.mean) * (x - s.mean);
  s.sd = ok.size() > 1 ? std::sqrt(s.sd / static_cast<double>(ok.size() - 1)) : 0.0;
  return s;
}

// The prediction of one setup for one test sentence: `models` holds "x", "p", "c", "ridge" as trained;
// `truth` is gt's.
Tracks PredictSetup(const std::string& setup, const std::map<std::string, FaceModel>& models,
                    std::span<const float> audio, const LabelSequence& labels,
                    const PhonemeInventory& inventory, const Tracks& truth,
                    const LabelSequence* recognized = nullptr) {
  SynthOptions post, raw, zero, paper;
  raw.post = false;
  zero.smoother = "zero-phase";
  paper.closure = ClosureRule::kPaper;
  if (setup == "gt") return truth;
  if (setup == "xpost") return Synthesize(models.at("x"), audio, &labels, inventory, post);
  if (setup == "xzero") return Synthesize(models.at("x"), audio, &labels, inventory, zero);
  if (setup == "xpaper") return Synthesize(models.at("x"), audio, &labels, inventory, paper);
  if (setup == "x") return Synthesize(models.at("x"), audio, &labels, inventory, raw);
  if (setup == "ppost") return Synthesize(models.at("p"), audio, &labels, inventory, post);
  if (setup == "conly") return Synthesize(models.at("c"), audio, nullptr, inventory, raw);
  if (setup == "ridge") return Synthesize(models.at("ridge"), audio, &labels, inventory, post);
  if (setup == "xrec" || setup == "xrec-matched") {
    if (recognized == nullptr) throw Error("eval: setup '" + setup + "' needs recognised labels");
    return Synthesize(models.at(setup == "xrec" ? "x" : "xrec"), audio, recognized, inventory, post);
  }
  return {};
}

// "mean ± sd" of a metric at `prec` decimals, or "n/a".
MetricTable Table(const std::vector<SentenceMetrics>& m) {
  std::vector<double> a, b, c, d, e, f, g, h, i;
  for (const auto& x : m) {
    a.push_back(x.param_mse);
    b.push_back(x.lve);
    c.push_back(x.closure);
    d.push_back(x.open_corr);
    e.push_back(x.jitter);
    f.push_back(x.closed_pct);
    g.push_back(x.closure_hold_pct);
    h.push_back(x.closure_lag_ms);
    i.push_back(x.lag_ms);
  }
  return {{"param_mse", Summarise(a)},        {"lve_mm", Summarise(b)},         {"closure_mm", Summarise(c)},
          {"open_corr", Summarise(d)},        {"jitter", Summarise(e)},         {"closed_pct", Summarise(f)},
          {"closure_hold_pct", Summarise(g)}, {"closure_lag_ms", Summarise(h)}, {"lag_ms", Summarise(i)}};
}

}  // namespace

double Pearson(std::span<const double> a, std::span<const double> b) {
  const std::size_t n = std::min(a.size(), b.size());
  if (n < 2) return 0.0;
  double ma = 0, mb = 0;
  for (std::size_t i = 0; i < n; ++i) ma += a[i], mb += b[i];
  ma /= static_cast<double>(n);
  mb /= static_cast<double>(n);
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < n; ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  if (!(saa > 0.0 && sbb > 0.0)) return 0.0;
  return sab / std::sqrt(saa * sbb);
}

ClosureMetrics MeasureClosure(std::span<const double> opening, const LabelSequence& labels,
                              const PhonemeInventory& inventory, double threshold, double fps,
                              const BilabialOptions& o) {
  ClosureMetrics m;
  const auto n = static_cast<std::int64_t>(opening.size());
  const Micros hop = static_cast<Micros>(std::llround(1e6 / fps));
  int centred = 0, lagged = 0;
  Micros previous_end = std::numeric_limits<Micros>::min() / 2;
  double hold = 0.0, lag = 0.0;
  auto closed = [&](std::int64_t k) { return opening[static_cast<std::size_t>(k)] <= threshold; };
  for (const auto& l : labels.labels) {
    if (!inventory.IsBilabial(l.phone)) continue;
    const std::int64_t centre = std::llround(MicrosToSeconds((l.start + l.end) / 2) * fps);
    if (centre < 0 || centre >= n) continue;
    ++m.bilabials;
    centred += closed(centre);
    const ClosureSpan span = HoldSpan(l.start, l.end, IsBilabialStop(inventory, l.phone), hop, o);
    int in = 0, shut = 0;
    for (std::int64_t k = std::max<std::int64_t>(0, span.first); k <= std::min(span.last, n - 1); ++k) {
      ++in;
      shut += closed(k);
    }
    hold += in > 0 ? static_cast<double>(shut) / in : 0.0;
    // The first closed frame near the label: from 100 ms before it, but not before the previous p/b/m
    // ended (whose closure is not this one's).
    const Micros from = std::max(l.start - MillisToMicros(100.0), previous_end);
    const Micros window = MillisToMicros(100.0);
    previous_end = l.end;
    for (std::int64_t k = std::max<std::int64_t>(0, (from + hop - 1) / hop);
         k < n && k * hop <= l.end + window; ++k) {
      if (closed(k)) {
        lag += MicrosToSeconds(k * hop - l.start) * 1000.0;
        ++lagged;
        break;
      }
    }
  }
  if (m.bilabials > 0) {
    m.closed_pct = 100.0 * centred / m.bilabials;
    m.closure_hold_pct = 100.0 * hold / m.bilabials;
  }
  if (lagged > 0) m.closure_lag_ms = lag / lagged;
  return m;
}

double CrossCorrelationLagMs(std::span<const double> a, std::span<const double> b, double fps,
                             double max_lag_ms) {
  const auto n = static_cast<std::int64_t>(std::min(a.size(), b.size()));
  const auto max_lag = static_cast<std::int64_t>(std::floor(max_lag_ms / 1000.0 * fps));
  std::int64_t best_lag = 0;
  double best = -2.0;
  for (std::int64_t lag = -max_lag; lag <= max_lag; ++lag) {
    // a[k] against b[k + lag] over the frames where both exist.
    const std::int64_t lo = std::max<std::int64_t>(0, -lag), hi = std::min(n, n - lag);
    if (hi - lo < 2) continue;
    const double r =
        Pearson(a.subspan(static_cast<std::size_t>(lo), static_cast<std::size_t>(hi - lo)),
                b.subspan(static_cast<std::size_t>(lo + lag), static_cast<std::size_t>(hi - lo)));
    // Ties go to the smaller |lag| (the loop visits -max..max; prefer strictly better, then closer to 0).
    if (r > best + 1e-12 || (std::abs(r - best) <= 1e-12 && std::abs(lag) < std::abs(best_lag))) {
      best = r;
      best_lag = lag;
    }
  }
  return static_cast<double>(best_lag) * 1000.0 / fps;
}

std::vector<double> MouthOpening(const PcaModel& pca, LipVertices lips, const Tracks& y) {
  std::vector<double> out;
  out.reserve(static_cast<std::size_t>(y.rows()));
  for (Eigen::Index k = 0; k < y.rows(); ++k) {
    const Eigen::VectorXf r = y.row(k).transpose();
    out.push_back(LipDistance(pca, {r.data(), static_cast<std::size_t>(r.size())}, lips));
  }
  return out;
}

double ClosedThreshold(const FaceModel& m, double share) {
  const std::span<const float> neutral(m.neutral.data(), static_cast<std::size_t>(m.neutral.size()));
  // A blendshape model's lip distance is |jawOpen - mouthClose|, on the weights' own scale of 1.
  if (m.is_channels()) return share;
  if (m.landmarks.mouth_left < 0 || m.landmarks.mouth_right < 0 || neutral.empty())
    throw Error("closure threshold: the model has no mouth corners or no neutral face");
  const double width =
      (m.pca.Vertex(neutral, m.landmarks.mouth_left) - m.pca.Vertex(neutral, m.landmarks.mouth_right)).norm();
  return share * width;
}

std::vector<double> LoudnessDb(std::span<const float> audio, int rate, double fps, int frames) {
  std::vector<double> out(static_cast<std::size_t>(std::max(frames, 0)), -100.0);
  const auto half = static_cast<std::int64_t>(rate / fps / 2.0);
  for (int k = 0; k < frames; ++k) {
    const auto c = static_cast<std::int64_t>(std::llround(k * rate / fps));
    const std::int64_t lo = std::max<std::int64_t>(0, c - half);
    const std::int64_t hi = std::min<std::int64_t>(static_cast<std::int64_t>(audio.size()), c + half);
    if (hi <= lo) continue;
    double e = 0.0;
    for (std::int64_t i = lo; i < hi; ++i)
      e += static_cast<double>(audio[static_cast<std::size_t>(i)]) * audio[static_cast<std::size_t>(i)];
    const double rms = std::sqrt(e / static_cast<double>(hi - lo));
    out[static_cast<std::size_t>(k)] = std::max(-100.0, 20.0 * std::log10(std::max(rms, 1e-10)));
  }
  return out;
}

LabelSequence JitterLabels(const LabelSequence& labels, double sigma_ms, Rng& rng, double min_ms) {
  LabelSequence out = labels;
  auto& L = out.labels;
  if (L.size() < 2 || sigma_ms <= 0.0) return out;
  const Micros min_us = MillisToMicros(min_ms);
  // Boundary i sits between label i - 1 and label i (i = 1 .. n - 1).
  const std::size_t n = L.size();
  std::vector<Micros> b(n + 1);
  b[0] = L.front().start;
  b[n] = L.back().end;
  for (std::size_t i = 1; i < n; ++i) b[i] = L[i].start + MillisToMicros(sigma_ms * rng.Normal());
  // Every label lasts at least min_ms (when the whole sequence is long enough for that; otherwise each keeps
  // at least its own length): forward, then backward.
  const bool fits = b[n] - b[0] >= static_cast<Micros>(n) * min_us;
  auto need = [&](std::size_t i) {
    return fits ? min_us : std::min(min_us, labels.labels[i].end - labels.labels[i].start);
  };
  for (std::size_t i = 1; i < n; ++i) b[i] = std::max(b[i], b[i - 1] + need(i - 1));
  for (std::size_t i = n - 1; i >= 1; --i) b[i] = std::min(b[i], b[i + 1] - need(i));
  for (std::size_t i = 0; i < n; ++i) {
    L[i].start = b[i];
    L[i].end = b[i + 1];
  }
  return out;
}

SentenceMetrics ComputeMetrics(const Tracks& pred, const Tracks& truth, const MeshSequence& cap,
                               const LabelSequence& labels, const PhonemeInventory& inventory,
                               const MetricInput& in) {
  const PcaModel& pca = *in.pca;
  SentenceMetrics m;
  const Eigen::Index k = std::min(pred.rows(), truth.rows());
  if (k == 0) throw Error("metrics: no frames");
  m.param_mse = (pred.topRows(k) - truth.topRows(k)).rowwise().squaredNorm().mean();
  std::vector<int> mouth = in.mouth;
  if (mouth.empty()) {
    for (int v = 0; v < pca.size() / 3; ++v) mouth.push_back(v);
  }
  auto row = [&](Eigen::Index i) {
    const Eigen::VectorXf r = pred.row(i).transpose();
    return r;
  };
  // Captured frame f sits at visual frame round(f * visual / mesh).
  std::vector<double> opening_pred, opening_true;
  double lve = 0.0;
  int frames = 0;
  for (int f = 0; f < cap.num_frames(); ++f) {
    const auto i = static_cast<Eigen::Index>(
        std::llround(in.frame_times.empty() ? f * in.visual_fps / in.mesh_fps
                                            : in.frame_times[static_cast<std::size_t>(f)] * in.visual_fps));
    if (i < 0) continue;
    if (i >= pred.rows()) break;
    const Eigen::VectorXf y = row(i);
    const std::span<const float> ys(y.data(), static_cast<std::size_t>(y.size()));
    double worst = 0.0;
    for (int v : mouth)
      worst = std::max(worst, static_cast<double>((pca.Vertex(ys, v) - CapturedVertex(cap, f, v)).norm()));
    lve += worst;
    ++frames;
    opening_pred.push_back(LipDistance(pca, ys, in.lips));
    opening_true.push_back(
        (CapturedVertex(cap, f, in.lips.upper) - CapturedVertex(cap, f, in.lips.lower)).norm());
  }
  m.lve = frames ? lve / frames : 0.0;
  m.open_corr = Pearson(opening_pred, opening_true);
  double closure = 0.0;
  int bilabials = 0;
  for (const auto& l : labels.labels) {
    if (!inventory.IsBilabial(l.phone)) continue;
    const auto i =
        static_cast<Eigen::Index>(std::llround(MicrosToSeconds((l.start + l.end) / 2) * in.visual_fps));
    if (i < 0 || i >= pred.rows()) continue;
    const Eigen::VectorXf y = row(i);
    closure += LipDistance(pca, {y.data(), static_cast<std::size_t>(y.size())}, in.lips);
    ++bilabials;
  }
  m.closure = bilabials ? closure / bilabials : std::numeric_limits<double>::quiet_NaN();
  // Closure and timing over every 50 fps frame.
  const std::vector<double> open_pred = MouthOpening(pca, in.lips, pred),
                            open_truth = MouthOpening(pca, in.lips, truth);
  const ClosureMetrics cm = MeasureClosure(open_pred, labels, inventory, in.closed_threshold, in.visual_fps);
  m.closed_pct = cm.closed_pct;
  m.closure_hold_pct = cm.closure_hold_pct;
  m.closure_lag_ms = cm.closure_lag_ms;
  m.lag_ms = CrossCorrelationLagMs(open_truth, open_pred, in.visual_fps);
  // Jitter: mean norm of the second difference of the mouth vertices.
  double jitter = 0.0;
  long count = 0;
  if (pred.rows() >= 3) {
    const Eigen::MatrixXf basis_rows = [&] {
      Eigen::MatrixXf b(3 * static_cast<Eigen::Index>(mouth.size()), pca.dim());
      for (std::size_t j = 0; j < mouth.size(); ++j)
        b.middleRows(3 * static_cast<Eigen::Index>(j), 3) = pca.basis().middleRows(3 * mouth[j], 3);
      return b;
    }();
    for (Eigen::Index i = 1; i + 1 < pred.rows(); ++i) {
      const Eigen::VectorXf dd =
          basis_rows * (pred.row(i + 1) - 2.0f * pred.row(i) + pred.row(i - 1)).transpose();
      for (std::size_t j = 0; j < mouth.size(); ++j)
        jitter += dd.segment<3>(3 * static_cast<Eigen::Index>(j)).norm();
      count += static_cast<long>(mouth.size());
    }
  }
  m.jitter = count ? jitter / static_cast<double>(count) : 0.0;
  return m;
}

void DegradeAudio(std::vector<float>* audio, double gain_db, double noise_dbfs, std::uint64_t seed) {
  const auto gain = static_cast<float>(std::pow(10.0, gain_db / 20.0));
  const bool noise = std::isfinite(noise_dbfs);
  const double sigma = noise ? std::pow(10.0, noise_dbfs / 20.0) : 0.0;
  Rng rng(seed);
  for (float& x : *audio) {
    x *= gain;
    if (noise) x += static_cast<float>(sigma * rng.Normal());
  }
}

std::vector<std::size_t> ChooseTestSentences(std::size_t size, int n) {
  if (n < 1) throw Error("eval: --test must be at least 1");
  if (static_cast<std::size_t>(n) >= size) {
    throw Error("eval: " + std::to_string(n) + " test sentences need a corpus of more than " +
                std::to_string(n) + " sentences (it has " + std::to_string(size) + ")");
  }
  std::vector<std::size_t> out;
  for (int k = 0; k < n; ++k)
    out.push_back(static_cast<std::size_t>(k) * size / static_cast<std::size_t>(n) +
                  size / (2 * static_cast<std::size_t>(n)));
  return out;
}

EvalResult Evaluate(const Corpus& corpus, const PhonemeInventory& inventory, const EvalOptions& o,
                    const EvalProgress& progress, const RandomForest::ParallelFor& parallel) {
  const auto t0 = std::chrono::steady_clock::now();
  static const std::vector<std::string> kKnown = {"gt",    "xpost", "xzero", "xpaper", "x",
                                                  "ppost", "conly", "ridge", "xrec",   "xrec-matched"};
  for (const auto& s : o.setups) {
    if (std::find(kKnown.begin(), kKnown.end(), s) == kKnown.end()) {
      throw Error("eval: unknown setup '" + s +
                  "' (gt, xpost, xzero, xpaper, x, ppost, conly, ridge, xrec, xrec-matched)");
    }
    if ((s == "xrec" || s == "xrec-matched") && !o.recognize) {
      throw Error("eval: setup '" + s + "' needs a phone recogniser");
    }
  }
  if (o.future_ms.empty() || o.jitter_ms.empty()) throw Error("eval: empty --future-ms or --label-jitter-ms");
  auto wants = [&](const char* s) {
    return std::find(o.setups.begin(), o.setups.end(), s) != o.setups.end();
  };
  const bool need_x = wants("xpost") || wants("xzero") || wants("xpaper") || wants("x") || wants("xrec"),
             need_p = wants("ppost"), need_c = wants("conly"), need_xm = wants("xrec-matched");
  const bool need_ridge = wants("ridge");
  const bool need_rec = wants("xrec") || need_xm;
  const int forests_per = (need_x ? 1 : 0) + (need_p ? 1 : 0) + (need_c ? 1 : 0) + (need_xm ? 1 : 0);
  EvalResult res;
  const auto tests = ChooseTestSentences(corpus.size(), o.test_sentences);
  for (auto i : tests) res.test_names.push_back(corpus.manifest().sentences[i].name);
  // The conditions: each future extent (the first also under label jitter), then each latency budget.
  struct Condition {
    bool latency;
    double value;
  };
  std::vector<Condition> conditions;
  for (double f : o.future_ms) conditions.push_back({false, f});
  for (double l : o.latency_ms) conditions.push_back({true, l});
  const int total = static_cast<int>(conditions.size() * tests.size()) * std::max(1, forests_per);
  std::vector<int> mouth = corpus.MouthRegion();
  const double default_future = TrainOptions{}.features.context.future_ms;

  // setup -> condition -> per-sentence metrics
  std::map<std::string, std::map<std::string, std::vector<SentenceMetrics>>> by_jitter, by_future, by_latency;
  for (std::size_t fi = 0; fi < conditions.size(); ++fi) {
    const Condition cond = conditions[fi];
    const double future = cond.value;
    for (std::size_t ti = 0; ti < tests.size(); ++ti) {
      const std::size_t idx = tests[ti];
      const std::string name = corpus.manifest().sentences[idx].name;
      CorpusSentence s = corpus.Load(idx, inventory, o.train.features.mfcc.sample_rate);
      DegradeAudio(&s.audio.samples, o.test_gain_db, o.test_noise_dbfs, o.seed + idx);
      TrainOptions base = o.train;
      base.exclude = {name};  // leave-one-out: never trained on the test sentence
      if (cond.latency) {
        ApplyLatencyBudget(cond.value, &base);
      } else {
        base.features.context.future_ms = future;
        base.features.spv.future_ms = future < default_future ? future : -1.0;
      }
      auto train = [&](FeatureSet set, const std::string& regressor, bool recognized = false) {
        TrainOptions t = base;
        t.features.set = set;
        t.regressor = regressor;
        if (recognized) t.feature_labels = o.recognize;
        FaceModel m = TrainFaceModel(corpus, inventory, t, {}, parallel);
        if (regressor == "forest") {
          ++res.forests_trained;
          if (progress) progress(res.forests_trained, total);
        }
        return m;
      };
      std::map<std::string, FaceModel> models;
      if (need_x) models.emplace("x", train(FeatureSet::kX, "forest"));
      if (need_p) models.emplace("p", train(FeatureSet::kP, "forest"));
      if (need_c) models.emplace("c", train(FeatureSet::kC, "forest"));
      if (need_ridge) models.emplace("ridge", train(FeatureSet::kX, "ridge"));
      if (need_xm) models.emplace("xrec", train(FeatureSet::kX, "forest", true));
      if (!need_x && !need_p && !need_c && !need_ridge && !need_xm)
        models.emplace("x", train(FeatureSet::kX, "ridge"));
      // The test sentence's labels as the recogniser hears its (test channel) audio.
      const LabelSequence recognized = need_rec ? o.recognize(idx, s.audio.samples) : LabelSequence{};
      const FaceModel& any = models.begin()->second;
      for (const auto& [k, m] : models) {
        if (std::find(m.summary.sentence_names.begin(), m.summary.sentence_names.end(), name) !=
            m.summary.sentence_names.end()) {
          throw Error("eval: the model for test sentence '" + name + "' was trained on it");
        }
      }
      res.trained_on[name] = any.summary.sentence_names;
      if (cond.latency)
        res.latency_total_ms[NumberKey(future)] = static_cast<double>(StreamLookahead(any, {})) / 1000.0;
      // Every model of this sentence shares the PCA (same frames): the ground truth in its space.
      const int frames = 1 + static_cast<int>(s.audio.samples.size()) / o.train.features.mfcc.hop_samples();
      const Tracks truth = UpsampleSentence(s, any.pca.Project(s.mesh.frames), any.visual_fps, frames);
      MetricInput in{&any.pca, any.lips(), mouth, any.visual_fps, s.fps, ClosedThreshold(any), s.frame_times};
      const std::vector<double> jitters = fi == 0 ? o.jitter_ms : std::vector<double>{0.0};
      for (double sigma : jitters) {
        Rng rng(o.seed * 7919ULL + idx * 131ULL + static_cast<std::uint64_t>(sigma * 10.0));
        const LabelSequence lab = sigma > 0.0 ? JitterLabels(s.labels, sigma, rng) : s.labels;
        for (const auto& setup : o.setups) {
          const bool rec = setup == "xrec" || setup == "xrec-matched";
          if (rec && sigma > 0.0) continue;  // reference-label jitter does not reach recognised labels
          const Tracks pred =
              PredictSetup(setup, models, s.audio.samples, lab, inventory, truth, &recognized);
          const SentenceMetrics m = ComputeMetrics(pred, truth, s.mesh, s.labels, inventory, in);
          if (fi == 0) by_jitter[setup][NumberKey(sigma)].push_back(m);
          if (sigma == 0.0) (cond.latency ? by_latency : by_future)[setup][NumberKey(future)].push_back(m);
          if (fi == 0 && ti == 0 && sigma == 0.0) {
            std::vector<double> lip;
            for (Eigen::Index k = 0; k < pred.rows(); ++k) {
              const Eigen::VectorXf r = pred.row(k).transpose();
              lip.push_back(LipDistance(any.pca, {r.data(), static_cast<std::size_t>(r.size())}, any.lips()));
            }
            res.figure_closure[setup] = lip;
            res.figure_labels = s.labels;
            res.figure_sentence = name;
          }
        }
      }
    }
  }
  for (const auto& [setup, conds] : by_jitter) {
    for (const auto& [c, v] : conds) res.by_jitter[setup][c] = Table(v);
  }
  for (const auto& [setup, conds] : by_latency) {
    for (const auto& [c, v] : conds) res.by_latency[setup][c] = Table(v);
  }
  for (const auto& [setup, conds] : by_future) {
    for (const auto& [c, v] : conds) res.by_future[setup][c] = Table(v);
  }
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

namespace {

// A sentence's text, for leave-voice-out: its transcript, or its name before the first '-'.
std::string TextOf(const SentenceEntry& e) {
  if (!e.text.empty()) return e.text;
  return e.name.substr(0, e.name.find('-'));
}

}  // namespace

VoiceEvalResult EvaluateVoices(const Corpus& corpus, const PhonemeInventory& inventory, const EvalOptions& o,
                               const std::vector<std::string>& test_voices, const EvalProgress& progress,
                               const RandomForest::ParallelFor& parallel) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto& entries = corpus.manifest().sentences;
  VoiceEvalResult res;
  std::vector<std::string> texts;
  for (const auto& e : entries) {
    if (!e.voice.empty() && std::find(res.voices.begin(), res.voices.end(), e.voice) == res.voices.end())
      res.voices.push_back(e.voice);
    const std::string t = TextOf(e);
    if (std::find(texts.begin(), texts.end(), t) == texts.end()) texts.push_back(t);
  }
  if (res.voices.size() < 2) {
    throw Error(
        "eval --test-voices: corpus '" + corpus.dir() + "' records " + std::to_string(res.voices.size()) +
        " voice(s); leave-voice-out needs two or more (corpus synth --voices, corpus import --voice)");
  }
  std::vector<std::string> tests = test_voices.empty() ? res.voices : test_voices;
  for (const auto& v : tests) {
    if (std::find(res.voices.begin(), res.voices.end(), v) == res.voices.end()) {
      std::string list;
      for (const auto& x : res.voices) list += (list.empty() ? "" : ", ") + x;
      throw Error("eval --test-voices: corpus '" + corpus.dir() + "' has no voice '" + v +
                  "' (voices: " + list + ")");
    }
  }
  for (const std::size_t i : ChooseTestSentences(texts.size(), o.test_sentences))
    res.test_texts.push_back(texts[i]);
  auto is_test_text = [&](const SentenceEntry& e) {
    return std::find(res.test_texts.begin(), res.test_texts.end(), TextOf(e)) != res.test_texts.end();
  };
  auto wants = [&](const char* s) {
    return std::find(o.setups.begin(), o.setups.end(), s) != o.setups.end();
  };
  for (const auto& s : o.setups) {
    if (s != "gt" && s != "xpost" && s != "x" && s != "ppost" && s != "conly")
      throw Error("eval --test-voices: setup '" + s +
                  "' is not evaluated per voice (gt, xpost, x, ppost, conly)");
  }
  const bool need_x = wants("xpost") || wants("x"), need_p = wants("ppost"), need_c = wants("conly");
  const int per_voice = (need_x ? 1 : 0) + (need_p ? 1 : 0) + (need_c ? 1 : 0);
  const int total = per_voice * static_cast<int>(tests.size());
  const std::vector<int> mouth = corpus.MouthRegion();
  for (const auto& voice : tests) {
    TrainOptions base = o.train;
    base.features.context.future_ms =
        o.future_ms.empty() ? base.features.context.future_ms : o.future_ms.front();
    base.exclude.clear();
    for (const auto& e : entries) {
      if (e.voice == voice || is_test_text(e)) base.exclude.push_back(e.name);
    }
    auto train = [&](FeatureSet set) {
      TrainOptions t = base;
      t.features.set = set;
      FaceModel m = TrainFaceModel(corpus, inventory, t, {}, parallel);
      ++res.forests_trained;
      if (progress) progress(res.forests_trained, total);
      return m;
    };
    std::map<std::string, FaceModel> models;
    if (need_x) models.emplace("x", train(FeatureSet::kX));
    if (need_p) models.emplace("p", train(FeatureSet::kP));
    if (need_c) models.emplace("c", train(FeatureSet::kC));
    if (models.empty()) {
      TrainOptions t = base;
      t.regressor = "ridge";
      models.emplace("x", TrainFaceModel(corpus, inventory, t, {}, parallel));
    }
    const FaceModel& any = models.begin()->second;
    res.trained_on[voice] = any.summary.sentence_names;
    std::map<std::string, std::map<std::string, std::vector<SentenceMetrics>>> metrics;
    for (std::size_t i = 0; i < entries.size(); ++i) {
      const SentenceEntry& e = entries[i];
      if (e.voice.empty() || !is_test_text(e)) continue;
      for (const auto& [k, m] : models) {
        const auto& names = m.summary.sentence_names;
        if (std::find(names.begin(), names.end(), e.name) != names.end())
          throw Error("eval: the model for voice '" + voice + "' was trained on test sentence '" + e.name +
                      "'");
      }
      CorpusSentence s = corpus.Load(i, inventory, base.features.mfcc.sample_rate);
      DegradeAudio(&s.audio.samples, o.test_gain_db, o.test_noise_dbfs, o.seed + i);
      const int frames = 1 + static_cast<int>(s.audio.samples.size()) / base.features.mfcc.hop_samples();
      const Tracks truth = UpsampleSentence(s, any.pca.Project(s.mesh.frames), any.visual_fps, frames);
      const MetricInput in{&any.pca, any.lips(),           mouth,        any.visual_fps,
                           s.fps,    ClosedThreshold(any), s.frame_times};
      const std::string group = e.voice == voice ? "held_out_voice" : "training_voices";
      for (const auto& setup : o.setups) {
        const Tracks pred = PredictSetup(setup, models, s.audio.samples, s.labels, inventory, truth);
        metrics[setup][group].push_back(ComputeMetrics(pred, truth, s.mesh, s.labels, inventory, in));
      }
    }
    for (const auto& [setup, groups] : metrics) {
      for (const auto& [g, v] : groups) res.by_voice[voice][setup][g] = Table(v);
    }
  }
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace speechmesh
