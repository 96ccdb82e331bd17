#include "core/eval/real_faces.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "core/base/error.h"
#include "core/eval/evaluation.h"
#include "core/face/landmark_take.h"

namespace speechmesh {
namespace {

const std::set<std::string> kSetups = {"loudness", "mean",         "c",         "c-ridge",
                                       "xrec",     "xrec-matched", "xrec-ridge"};

bool IsModelSetup(const std::string& s) { return s != "loudness" && s != "mean"; }

Points2 ShapeOf(const FeatureMatrix& points, Eigen::Index row) {
  Points2 p(2, points.cols() / 3);
  for (Eigen::Index k = 0; k < p.cols(); ++k) p.col(k) << points(row, 3 * k), points(row, 3 * k + 1);
  return p;
}

double MeanOf(const std::vector<double>& v) {
  double s = 0.0;
  int n = 0;
  for (double x : v) {
    if (std::isfinite(x)) {
      s += x;
      ++n;
    }
  }
  return n ? s / n : std::nan("");
}

double SdOf(const std::vector<double>& v) {
  const double m = MeanOf(v);
  double s = 0.0;
  int n = 0;
  for (double x : v) {
    if (std::isfinite(x)) {
      s += (x - m) * (x - m);
      ++n;
    }
  }
  return n > 1 ? std::sqrt(s / (n - 1)) : 0.0;
}

// What a corpus's frames are judged by: a landmark corpus's normalised inner-lip gap and its mouth points'
// distance, or a channels corpus's lip distance |lip_open - lip_close| and its mouth channels' mean
// absolute weight error.
struct Judge {
  bool channels = false;
  int open = -1, close = -1;
  std::vector<int> mouth;
  std::vector<double> Opening(const FeatureMatrix& pts) const {
    if (!channels) return NormalisedLipGap(pts);
    std::vector<double> out;
    for (Eigen::Index f = 0; f < pts.rows(); ++f)
      out.push_back(std::abs(pts(f, 3 * open) - pts(f, 3 * close)));
    return out;
  }
  double MouthError(const FeatureMatrix& a, Eigen::Index ra, const FeatureMatrix& b, Eigen::Index rb) const {
    double e = 0.0;
    if (channels) {
      for (int k : mouth) e += std::abs(a(ra, 3 * k) - b(rb, 3 * k));
      return mouth.empty() ? 0.0 : e / static_cast<double>(mouth.size());
    }
    const Points2 p = ShapeOf(a, ra), q = ShapeOf(b, rb);
    for (int k : face68::MouthPoints()) e += (p.col(k) - q.col(k)).norm();
    return e / static_cast<double>(face68::MouthPoints().size());
  }
};

}  // namespace

std::vector<double> NormalisedLipGap(const FeatureMatrix& points) {
  std::vector<double> out;
  out.reserve(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index f = 0; f < points.rows(); ++f) {
    const Points2 p = ShapeOf(points, f);
    const double w = MouthWidth(p);
    out.push_back(w > 0.0 ? InnerLipGap(p) / w : 0.0);
  }
  return out;
}

void CountClosures(std::span<const double> truth, std::span<const double> predicted,
                   std::span<const double> times, double closed_gap, double slack_s, int* closures,
                   int* found) {
  const std::size_t n = std::min({truth.size(), predicted.size(), times.size()});
  *closures = 0;
  *found = 0;
  std::size_t i = 0;
  while (i < n) {
    if (truth[i] > closed_gap) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j + 1 < n && truth[j + 1] <= closed_gap) ++j;
    ++*closures;
    const double from = times[i] - slack_s, to = times[j] + slack_s;
    for (std::size_t k = 0; k < n; ++k) {
      if (times[k] >= from && times[k] <= to && predicted[k] <= closed_gap) {
        ++*found;
        break;
      }
    }
    i = j + 1;
  }
}

RealFaceResult EvaluateRealFaces(const Corpus& corpus, const PhonemeInventory& inventory,
                                 const RealFaceOptions& o, const std::function<void(int, int)>& progress,
                                 const RandomForest::ParallelFor& parallel) {
  const auto t0 = std::chrono::steady_clock::now();
  Judge judge;
  judge.channels = corpus.manifest().is_channels();
  if (!judge.channels && corpus.num_vertices() != face68::kPoints) {
    throw Error("eval: corpus '" + corpus.dir() + "' is neither a landmark corpus of " +
                std::to_string(face68::kPoints) +
                " points (corpus import-video makes one) nor a channels corpus");
  }
  if (judge.channels) {
    judge.open = corpus.manifest().landmarks.upper_lip;
    judge.close = corpus.manifest().landmarks.lower_lip;
    judge.mouth = corpus.MouthRegion();
  }
  bool need_rec = false;
  int model_setups = 0;
  for (const auto& s : o.setups) {
    if (!kSetups.count(s)) throw Error("eval: unknown real-face setup '" + s + "'");
    need_rec = need_rec || s.rfind("xrec", 0) == 0;
    model_setups += IsModelSetup(s) ? 1 : 0;
  }
  need_rec = need_rec || !o.fixed_models.empty();
  const auto live = [&o](const FaceModel& m) {
    return m.live.enabled() && m.needs_labels() && static_cast<bool>(o.synthesize_live);
  };
  if (need_rec && !o.recognize) throw Error("eval: the xrec setups need a phone recogniser");
  if (o.folds.empty()) throw Error("eval: no held-out sentences");
  RealFaceResult res;
  res.setups = o.setups;
  res.units = judge.channels ? "weight" : "IOD";
  for (const auto& [name, model] : o.fixed_models) res.setups.push_back(name);
  if (!o.peers.empty() && !o.peer_track) throw Error("eval: peer setups without their tracks");
  for (const auto& peer : o.peers) {
    if (std::find(res.setups.begin(), res.setups.end(), peer) != res.setups.end())
      throw Error("eval: the peer '" + peer + "' has the name of another setup");
    res.setups.push_back(peer);
  }
  const int total = static_cast<int>(o.folds.size()) * model_setups;
  // The still face of the "mean" setup: a landmark corpus's rest shape; a channels corpus's mean weights
  // over the fold's training frames (its models' PCA mean).
  FeatureMatrix still(1, 3 * corpus.num_vertices());
  for (int k = 0; k < corpus.num_vertices(); ++k)
    for (int c = 0; c < 3; ++c) still(0, 3 * k + c) = corpus.topology().vertices(k, c);
  std::map<std::string, std::vector<double>> rs, errs, lags;
  for (const auto& fold : o.folds) {
    if (fold.empty()) throw Error("eval: a fold holds no sentences");
    TrainOptions base = o.train;
    base.exclude.clear();
    for (std::size_t i : fold) base.exclude.push_back(corpus.manifest().sentences.at(i).name);
    if (base.exclude.size() >= corpus.size()) throw Error("eval: a fold leaves no sentence to train on");
    std::map<std::string, FaceModel> models;
    for (const auto& s : o.setups) {
      if (!IsModelSetup(s)) continue;
      TrainOptions t = base;
      t.features.set = s[0] == 'c' ? FeatureSet::kC : FeatureSet::kX;
      t.regressor = s.find("ridge") != std::string::npos ? "ridge" : "forest";
      if (s == "xrec-matched") t.feature_labels = o.recognize;
      models.emplace(s, TrainFaceModel(corpus, inventory, t, {}, parallel));
      ++res.forests_trained;
      if (progress) progress(res.forests_trained, total);
    }
    for (std::size_t idx : fold) {
      const CorpusSentence s = corpus.Load(idx, inventory, o.train.features.mfcc.sample_rate);
      const int frames = 1 + static_cast<int>(s.audio.samples.size()) / o.train.features.mfcc.hop_samples();
      const double vfps = o.train.visual_fps;
      std::vector<double> times(static_cast<std::size_t>(s.mesh.num_frames()));
      for (int f = 0; f < s.mesh.num_frames(); ++f)
        times[static_cast<std::size_t>(f)] =
            s.frame_times.empty() ? f / s.fps : s.frame_times[static_cast<std::size_t>(f)];
      if (judge.channels && std::find(o.setups.begin(), o.setups.end(), "mean") != o.setups.end()) {
        if (models.empty())
          throw Error("eval: a channels corpus's 'mean' setup needs a model setup beside it");
        still.row(0) = models.begin()->second.pca.mean().transpose();
      }
      const std::vector<double> truth = judge.Opening(s.mesh.frames);
      // The truth at 50 fps, for the lag.
      Tracks tg(static_cast<Eigen::Index>(truth.size()), 1);
      for (std::size_t k = 0; k < truth.size(); ++k)
        tg(static_cast<Eigen::Index>(k), 0) = static_cast<float>(truth[k]);
      const Tracks tg50 = UpsampleSentence(s, tg, vfps, frames);
      const std::vector<double> truth50(tg50.data(), tg50.data() + tg50.rows());
      const LabelSequence recognized = need_rec ? o.recognize(idx, s.audio.samples) : LabelSequence{};
      auto at = [&](std::size_t f) {
        return std::clamp<Eigen::Index>(std::llround(times[f] * vfps), 0, frames - 1);
      };
      for (const auto& setup : res.setups) {
        RealFaceSentence m;
        m.name = s.name;
        m.setup = setup;
        std::vector<double> pred(truth.size()), pred50;
        double err = std::nan("");
        int closures = 0, found = 0;
        if (std::find(o.peers.begin(), o.peers.end(), setup) != o.peers.end()) {
          const RealFaceOptions::PeerTrack track = o.peer_track(setup, s.name);
          if (track.t.empty()) continue;
          if (track.opening.size() != track.t.size() || track.closed.size() != track.t.size())
            throw Error("eval: the track of peer '" + setup + "' for '" + s.name +
                        "' has columns of unequal length");
          std::vector<double> closed50(static_cast<std::size_t>(frames));
          pred50.resize(static_cast<std::size_t>(frames));
          std::size_t j = 0;  // track.t[j] <= t < track.t[j + 1], once t is inside the track
          for (int k = 0; k < frames; ++k) {
            const double t = k / vfps;
            while (j + 1 < track.t.size() && track.t[j + 1] <= t) ++j;
            const auto uk = static_cast<std::size_t>(k);
            if (t <= track.t.front() || j + 1 == track.t.size()) {
              const std::size_t e = t <= track.t.front() ? 0 : track.t.size() - 1;
              pred50[uk] = track.opening[e];
              closed50[uk] = track.closed[e] ? 0.0 : 1.0;
              continue;
            }
            const double span = track.t[j + 1] - track.t[j];
            const double w = span > 0.0 ? (t - track.t[j]) / span : 0.0;
            pred50[uk] = track.opening[j] + w * (track.opening[j + 1] - track.opening[j]);
            closed50[uk] = track.closed[w < 0.5 ? j : j + 1] ? 0.0 : 1.0;
          }
          std::vector<double> closed(truth.size());
          for (std::size_t f = 0; f < truth.size(); ++f) {
            pred[f] = pred50[static_cast<std::size_t>(at(f))];
            closed[f] = closed50[static_cast<std::size_t>(at(f))];
          }
          CountClosures(truth, closed, times, o.closed_gap, o.closure_slack_ms / 1000.0, &closures, &found);
        } else if (setup == "loudness") {
          pred50 = LoudnessDb(s.audio.samples, s.audio.sample_rate, vfps, frames);
          for (std::size_t f = 0; f < truth.size(); ++f) pred[f] = pred50[static_cast<std::size_t>(at(f))];
          closures = found = -1;
        } else if (setup == "mean") {
          pred.assign(truth.size(), judge.Opening(still).front());
          pred50.assign(static_cast<std::size_t>(frames), pred.front());
          double e = 0.0;
          for (int f = 0; f < s.mesh.num_frames(); ++f) e += judge.MouthError(still, 0, s.mesh.frames, f);
          err = e / static_cast<double>(s.mesh.num_frames());
          closures = found = -1;
        } else if (const auto fixed = std::find_if(o.fixed_models.begin(), o.fixed_models.end(),
                                                   [&](const auto& f) { return f.first == setup; });
                   fixed != o.fixed_models.end()) {
          const FaceModel& model = *fixed->second;
          const Tracks y =
              live(model) ? o.synthesize_live(model, s.audio.samples)
                          : Synthesize(model, s.audio.samples, model.needs_labels() ? &recognized : nullptr,
                                       inventory, SynthOptions{});
          const std::span<const float> neutral(model.neutral.data(),
                                               static_cast<std::size_t>(model.neutral.size()));
          const double width = (model.pca.Vertex(neutral, model.landmarks.mouth_left) -
                                model.pca.Vertex(neutral, model.landmarks.mouth_right))
                                   .norm();
          pred50 = MouthOpening(model.pca, model.lips(), y);
          for (double& v : pred50) v /= width;
          for (std::size_t f = 0; f < truth.size(); ++f) pred[f] = pred50[static_cast<std::size_t>(at(f))];
          CountClosures(truth, pred, times, o.closed_gap, o.closure_slack_ms / 1000.0, &closures, &found);
        } else {
          const FaceModel& model = models.at(setup);
          const LabelSequence* labels = model.feature_set == "c" ? nullptr : &recognized;
          const Tracks y = live(model)
                               ? o.synthesize_live(model, s.audio.samples)
                               : Synthesize(model, s.audio.samples, labels, inventory, SynthOptions{});
          const FeatureMatrix pts = model.pca.Reconstruct(y);
          pred50 = judge.Opening(pts);
          double e = 0.0;
          for (std::size_t f = 0; f < truth.size(); ++f) {
            const Eigen::Index k = at(f);
            pred[f] = pred50[static_cast<std::size_t>(k)];
            e += judge.MouthError(pts, k, s.mesh.frames, static_cast<Eigen::Index>(f));
          }
          err = e / static_cast<double>(truth.size());
          CountClosures(truth, pred, times, o.closed_gap, o.closure_slack_ms / 1000.0, &closures, &found);
        }
        m.r = Pearson(pred, truth);
        m.mouth_err = err;
        m.lag_ms = CrossCorrelationLagMs(truth50, pred50, vfps);
        m.closures = closures;
        m.closures_found = found;
        rs[setup].push_back(m.r);
        errs[setup].push_back(m.mouth_err);
        lags[setup].push_back(m.lag_ms);
        auto& sum = res.summary[setup];
        ++sum.sentences;
        if (closures >= 0) {
          sum.closures += closures;
          sum.closures_found += found;
        } else {
          sum.closures = sum.closures_found = -1;
        }
        res.sentences.push_back(m);
      }
    }
  }
  for (auto& [setup, sum] : res.summary) {
    sum.r = MeanOf(rs[setup]);
    sum.r_sd = SdOf(rs[setup]);
    sum.mouth_err = MeanOf(errs[setup]);
    sum.lag_ms = MeanOf(lags[setup]);
  }
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

std::string RealFaceMarkdown(const RealFaceResult& r, const std::string& title) {
  std::ostringstream o;
  o.setf(std::ios::fixed);
  o << "### " << title << "\n\n";
  o << "| setup | lip-opening r (mean ± sd) | mouth error (" << r.units
    << ") | true closures made | lag (ms) | sentences "
       "|\n";
  o << "|---|---|---|---|---|---|\n";
  for (const auto& setup : r.setups) {
    const auto it = r.summary.find(setup);
    if (it == r.summary.end()) continue;
    const RealFaceSummary& s = it->second;
    o.precision(3);
    const auto zero = [](double v) { return std::abs(v) < 5e-4 ? 0.0 : v; };  // no "-0.000"
    o << "| " << setup << " | " << zero(s.r) << " ± " << zero(s.r_sd) << " | ";
    if (std::isfinite(s.mouth_err)) {
      o.precision(4);
      o << s.mouth_err;
    } else {
      o << "n/a";
    }
    o << " | ";
    if (s.closures >= 0) {
      o << s.closures_found << " of " << s.closures;
    } else {
      o << "n/a";
    }
    o.precision(0);
    o << " | " << s.lag_ms << " | " << s.sentences << " |\n";
  }
  return o.str();
}

std::string RealFaceJson(const RealFaceResult& r) {
  nlohmann::json j;
  j["setups"] = r.setups;
  j["forests_trained"] = r.forests_trained;
  j["seconds"] = r.seconds;
  j["units"] = r.units;
  auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  for (const auto& [setup, s] : r.summary) {
    j["summary"][setup] = {
        {"r", num(s.r)},           {"r_sd", num(s.r_sd)},    {"mouth_err", num(s.mouth_err)},
        {"lag_ms", num(s.lag_ms)}, {"closures", s.closures}, {"closures_found", s.closures_found},
        {"sentences", s.sentences}};
  }
  for (const auto& m : r.sentences) {
    j["sentences"].push_back({{"name", m.name},
                              {"setup", m.setup},
                              {"r", num(m.r)},
                              {"mouth_err", num(m.mouth_err)},
                              {"lag_ms", num(m.lag_ms)},
                              {"closures", m.closures},
                              {"closures_found", m.closures_found}});
  }
  return j.dump(2) + "\n";
}

}  // namespace speechmesh
