#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/base/text.h"
#include "core/eval/evaluation.h"
#include "core/eval/phone_metrics.h"
#include "core/eval/real_faces.h"
#include "core/face/corpus.h"
#include "core/model/model_io.h"
#include "core/speech/audio.h"
#include "core/speech/feature_config.h"
#include "demo/corpus_synth.h"
#include "importers/video_take.h"
#include "platform/config_paths.h"
#include "platform/thread_pool.h"
#include "tools/cli/commands.h"
#include "tools/cli/progress.h"

namespace speechmesh::cli {
namespace {

struct EvalCliOptions {
  std::string corpus, out;
  int test = 10, trees = 100, threads = 0, min_leaf = ForestOptions{}.min_samples_leaf;
  std::vector<std::string> setups = EvalOptions{}.setups;
  std::vector<std::string> recognizer_settings;
  std::vector<double> jitter = {0.0, 20.0, 40.0};
  std::vector<double> future = {160.0};
  std::vector<double> latency;
  std::vector<std::string> test_voices, settings, test_sentences;
  std::string config;
  std::uint64_t seed = 1;
  double test_gain_db = 0.0, test_noise_dbfs = -1000.0;
  bool real_faces = false;
  std::vector<std::string> baseline_models;
  std::string peer_tracks;  // a folder of other tools' tracks: <peer>/<sentence>.csv
  bool live_budget = false;
  std::vector<std::string> live;  // key=value over the live budget's defaults
  double test_split = 0.0;
  int components = PcaOptions{}.components;
};

// `eval --test-split F`: a copy of the corpus in which every sentence is cut in two at 1 - F of its
// frames, `<name>-head` and `<name>-tail`; returns its directory. The cut falls on a frame: the tail's
// audio starts at its first frame's time.
std::string SplitCorpus(const Corpus& c, double tail, const std::string& dir) {
  namespace fs = std::filesystem;
  if (!(tail > 0.0 && tail < 1.0)) throw Error("eval: --test-split must be in (0, 1)");
  std::error_code ec;
  fs::remove_all(dir, ec);
  CorpusWriter w = c.manifest().is_channels() ? CorpusWriter::Channels(dir, c.manifest())
                                              : CorpusWriter(dir, c.manifest(), c.topology());
  if (!c.manifest().neutral_frame.empty())
    fs::copy_file(c.PathOf(c.manifest().neutral_frame), fs::path(dir) / c.manifest().neutral_frame,
                  fs::copy_options::overwrite_existing);
  if (!c.manifest().mouth_region.empty()) w.SetMouthRegion(c.MouthRegion());
  const PhonemeInventory inv = LoadInventory();
  for (std::size_t i = 0; i < c.size(); ++i) {
    const CorpusSentence s = c.Load(i, inv);
    const auto& e = c.manifest().sentences[i];
    const int n = s.mesh.num_frames();
    const int cut = static_cast<int>(std::lround(n * (1.0 - tail)));
    if (cut < 2 || n - cut < 2) throw Error("eval: sentence '" + s.name + "' is too short to split");
    auto time = [&](int f) {
      return s.frame_times.empty() ? f / s.fps : s.frame_times[static_cast<std::size_t>(f)];
    };
    const double tc = time(cut);
    const auto ac =
        std::min(s.audio.samples.size(), static_cast<std::size_t>(std::llround(tc * s.audio.sample_rate)));
    for (int part = 0; part < 2; ++part) {
      const int f0 = part == 0 ? 0 : cut, f1 = part == 0 ? cut : n;
      MeshSequence m;
      m.num_vertices = s.mesh.num_vertices;
      m.frames = s.mesh.frames.middleRows(f0, f1 - f0);
      SentenceTiming timing;
      timing.fps = s.fps;
      timing.tracking = e.tracking;
      timing.labelled = s.labelled;
      if (!s.frame_times.empty()) {
        for (int f = f0; f < f1; ++f) timing.frame_times.push_back(time(f) - time(f0));
      }
      const std::span<const float> all(s.audio.samples);
      const std::span<const float> audio = part == 0 ? all.first(ac) : all.subspan(ac);
      const Micros from = part == 0 ? 0 : SecondsToMicros(tc);
      const Micros to = part == 0 ? SecondsToMicros(tc) : kForever;
      const LabelSequence labels = CutLabels(s.labels, from, to);
      // The frames' span may end a fraction of a frame past the audio's cut: held to it.
      w.AddSentence(s.name + (part == 0 ? "-head" : "-tail"), audio, s.audio.sample_rate, labels, inv, m, "",
                    e.text, e.voice, timing);
    }
  }
  return dir;
}

// One peer's track of one sentence (bench/peers/run.mjs writes them): a header line, then "t,opening,closed"
// rows, t rising (LF or CRLF line ends). An absent file is an empty track. Throws Error naming the file and
// line.
RealFaceOptions::PeerTrack ReadPeerTrack(const std::string& path) {
  RealFaceOptions::PeerTrack track;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return track;
  ForEachLine(ReadFileBytes(path, "peer track"), [&](std::string_view line, int n) {
    const std::string row(line);
    if (n == 1) {
      if (row.rfind("t,opening,closed", 0) != 0)
        throw Error("peer track '" + path + "': the first line must be the header t,opening,closed");
      return;
    }
    if (row.empty()) return;
    double t = 0, opening = 0;
    int closed = 0;
    char rest = 0;
    if (std::sscanf(row.c_str(), "%lf,%lf,%d%c", &t, &opening, &closed, &rest) != 3 || !std::isfinite(t) ||
        !std::isfinite(opening) || (closed != 0 && closed != 1)) {
      throw Error("peer track '" + path + "', line " + std::to_string(n) +
                  ": not 't,opening,closed' (seconds, a number, 0 or 1)");
    }
    if (!track.t.empty() && t < track.t.back())
      throw Error("peer track '" + path + "', line " + std::to_string(n) + ": its time goes back");
    track.t.push_back(t);
    track.opening.push_back(opening);
    track.closed.push_back(static_cast<char>(closed));
  });
  return track;
}

void RunRealFaceEval(const EvalCliOptions& c) {
  namespace fs = std::filesystem;
  const PhonemeInventory inv = LoadInventory();
  std::error_code ec;
  fs::create_directories(c.out, ec);
  if (ec) throw Error("eval: cannot create '" + c.out + "': " + ec.message());
  const Corpus original = Corpus::Open(c.corpus);
  const std::string dir =
      c.test_split > 0.0 ? SplitCorpus(original, c.test_split, (fs::path(c.out) / "split-corpus").string())
                         : c.corpus;
  const Corpus corpus = Corpus::Open(dir);
  RealFaceOptions o;
  if (c.setups != EvalOptions{}.setups) {
    o.setups = c.setups;
  } else if (std::any_of(corpus.manifest().sentences.begin(), corpus.manifest().sentences.end(),
                         [](const SentenceEntry& e) { return e.labels.empty(); })) {
    o.setups = {"loudness", "mean", "c", "c-ridge"};  // without labels, only what needs none
  }
  o.train.forest.n_trees = c.trees;
  o.train.forest.min_samples_leaf = c.min_leaf;
  o.train.pca.components = c.components;
  // The live budget: its setups trained for it, and every live-budget model (a baseline one too) hears
  // its test audio as the daemon's recogniser gives the labels.
  if (c.live_budget || !c.live.empty()) ApplyLiveBudget(ParseLiveBudget(c.live), &o.train);
  o.synthesize_live = [&c, &inv](const FaceModel& m, std::span<const float> audio) {
    return SynthesizeLive(c.recognizer_settings, m, audio, inv, {}, "eval").y;
  };
  if (!c.config.empty()) ApplyFeatureToml(ReadFileBytes(c.config, "config"), c.config, &o.train.features);
  for (const auto& s : c.settings) ApplyFeatureSetting(s, &o.train.features);
  o.train.features.Validate();
  // The recogniser only where a setup hears labels: the xrec setups and the models from elsewhere.
  const bool hears_labels = !c.baseline_models.empty() ||
                            std::any_of(o.setups.begin(), o.setups.end(),
                                        [](const std::string& setup) { return setup.rfind("xrec", 0) == 0; });
  if (hears_labels) {
    // xrec-matched's training labels come from the recogniser the model will run with.
    std::vector<std::string> rs;
    if (o.train.live.enabled()) {
      rs = {"recognizer.stability_ms=" + std::to_string(o.train.live.stability_ms),
            "recognizer.block_ms=" + std::to_string(o.train.live.block_ms)};
    }
    rs.insert(rs.end(), c.recognizer_settings.begin(), c.recognizer_settings.end());
    o.recognize = MakeRecognizedLabelProvider(rs, inv, o.train.features.mfcc.sample_rate, "eval");
  }
  std::vector<FaceModel> baselines;
  baselines.reserve(c.baseline_models.size());
  for (const auto& path : c.baseline_models) {
    baselines.push_back(LoadModel(path));
    CheckInventory(baselines.back(), inv);
    o.fixed_models.emplace_back(fs::path(path).stem().string(), &baselines.back());
  }
  if (!c.peer_tracks.empty()) {
    // Each folder of --peer-tracks is a peer, its tracks named after the corpus's sentences (whole takes).
    if (c.test_split > 0.0) throw Error("eval: --peer-tracks needs whole held-out takes, not --test-split");
    std::error_code dir_ec;
    for (const auto& e : fs::directory_iterator(c.peer_tracks, dir_ec))
      if (e.is_directory()) o.peers.push_back(e.path().filename().string());
    if (dir_ec) throw Error("eval: cannot read --peer-tracks '" + c.peer_tracks + "': " + dir_ec.message());
    if (o.peers.empty()) throw Error("eval: --peer-tracks '" + c.peer_tracks + "' holds no peer's folder");
    std::sort(o.peers.begin(), o.peers.end());
    o.peer_track = [dir = c.peer_tracks](const std::string& peer, const std::string& sentence) {
      return ReadPeerTrack((fs::path(dir) / peer / (sentence + ".csv")).string());
    };
  }
  std::string title;
  const auto& sentences = corpus.manifest().sentences;
  if (c.test_split > 0.0) {
    o.folds.emplace_back();
    for (std::size_t i = 0; i < sentences.size(); ++i) {
      if (sentences[i].name.ends_with("-tail")) o.folds.back().push_back(i);
    }
    title = "Held-out tail (" + std::to_string(static_cast<int>(std::lround(100 * c.test_split))) +
            " %) of '" + original.manifest().name + "'";
  } else if (!c.test_sentences.empty()) {
    o.folds.emplace_back();
    for (const auto& n : c.test_sentences) o.folds.back().push_back(corpus.IndexOf(n));
    title = "Held-out sentences of '" + original.manifest().name + "':";
    for (const auto& n : c.test_sentences) title += " " + n;
  } else {
    std::vector<std::string> voices = c.test_voices;
    if (voices.empty() || (voices.size() == 1 && voices.front() == "all")) {
      voices.clear();
      for (const auto& e : sentences) {
        if (!e.voice.empty() && std::find(voices.begin(), voices.end(), e.voice) == voices.end())
          voices.push_back(e.voice);
      }
    }
    for (const auto& v : voices) {
      std::vector<std::size_t> fold;
      for (std::size_t i = 0; i < sentences.size(); ++i) {
        if (sentences[i].voice == v) fold.push_back(i);
      }
      if (fold.empty()) throw Error("eval: corpus '" + c.corpus + "' has no sentence of voice '" + v + "'");
      o.folds.push_back(fold);
    }
    title = "Leave-one-speaker-out on '" + original.manifest().name + "' (" + std::to_string(voices.size()) +
            " speakers held out in turn)";
  }
  const ProgressBar bar("models");
  const RealFaceResult r = EvaluateRealFaces(
      corpus, inv, o, [&](int done, int total) { bar.Update(done, total); }, ThreadPoolFor(c.threads));
  WriteFileAtomically((fs::path(c.out) / "real-faces.json").string(), RealFaceJson(r));
  const std::string md = RealFaceMarkdown(r, title);
  WriteFileAtomically((fs::path(c.out) / "real-faces.md").string(), md);
  std::printf("%s", md.c_str());
  std::printf("eval: wrote real-faces.json and real-faces.md to %s (%d models, %.0f s)\n", c.out.c_str(),
              r.forests_trained, r.seconds);
}

void RunEval(const EvalCliOptions& c) {
  if (c.real_faces || c.test_split > 0.0) {
    RunRealFaceEval(c);
    return;
  }
  const PhonemeInventory inv = LoadInventory();
  const Corpus corpus = Corpus::Open(c.corpus);
  EvalOptions o;
  o.test_sentences = c.test;
  o.setups = c.setups;
  o.jitter_ms = c.jitter;
  o.future_ms = c.future;
  o.latency_ms = c.latency;
  o.seed = c.seed;
  o.train.forest.n_trees = c.trees;
  o.train.forest.min_samples_leaf = c.min_leaf;
  o.test_gain_db = c.test_gain_db;
  if (c.test_noise_dbfs > -1000.0) o.test_noise_dbfs = c.test_noise_dbfs;
  if (!c.config.empty()) ApplyFeatureToml(ReadFileBytes(c.config, "config"), c.config, &o.train.features);
  for (const auto& s : c.settings) ApplyFeatureSetting(s, &o.train.features);
  o.train.features.Validate();
  if (std::find(o.setups.begin(), o.setups.end(), "xrec") != o.setups.end() ||
      std::find(o.setups.begin(), o.setups.end(), "xrec-matched") != o.setups.end()) {
    o.recognize =
        MakeRecognizedLabelProvider(c.recognizer_settings, inv, o.train.features.mfcc.sample_rate, "eval");
  }
  std::error_code ec;
  std::filesystem::create_directories(c.out, ec);
  if (ec) throw Error("eval: cannot create '" + c.out + "': " + ec.message());
  const ProgressBar bar("forests");
  namespace fs = std::filesystem;
  if (!c.test_voices.empty()) {
    std::vector<std::string> voices = c.test_voices;
    if (voices.size() == 1 && voices.front() == "all") voices.clear();
    if (c.setups == EvalOptions{}.setups) o.setups = {"gt", "xpost", "conly"};
    const VoiceEvalResult r = EvaluateVoices(
        corpus, inv, o, voices, [&](int done, int total) { bar.Update(done, total); },
        ThreadPoolFor(c.threads));
    WriteFileAtomically((fs::path(c.out) / "voices.json").string(), VoiceEvalJson(r, corpus, o));
    const std::string md = VoiceEvalMarkdown(r, corpus, o);
    WriteFileAtomically((fs::path(c.out) / "voices.md").string(), md);
    std::printf("%s", md.c_str());
    std::printf("eval: wrote voices.json and voices.md to %s (%d forests, %.0f s)\n", c.out.c_str(),
                r.forests_trained, r.seconds);
    return;
  }
  const EvalResult r = Evaluate(
      corpus, inv, o, [&](int done, int total) { bar.Update(done, total); }, ThreadPoolFor(c.threads));
  WriteFileAtomically((fs::path(c.out) / "results.json").string(), EvalResultJson(r, corpus, o));
  const std::string md = EvalResultMarkdown(r, corpus, o);
  WriteFileAtomically((fs::path(c.out) / "results.md").string(), md);
  WriteFileAtomically((fs::path(c.out) / "closure.svg").string(), EvalFigureSvg(r, inv));
  std::printf("%s", md.c_str());
  std::printf("eval: wrote results.json, results.md and closure.svg to %s (%d forests, %.0f s)\n",
              c.out.c_str(), r.forests_trained, r.seconds);
}

struct CheckSyncOptions {
  std::string model, audio, labels;
  std::string smoother = "fir", closure = "hold", trace;
  bool json = false, rig_reference = false, recognize = false;
  std::vector<std::string> recognizer_settings;
};

void RunCheckSync(const CheckSyncOptions& c) {
  const FaceModel m = LoadModel(c.model);
  const PhonemeInventory inv = LoadInventory();
  const Audio audio = ReadAudioFile(c.audio, AudioOptionsFor(m.features.mfcc));
  const LabelSequence labels = ReadLabelFile(c.labels, inv);
  // With --recognize the model hears labels recognised from the audio; the metrics keep the reference's.
  LabelSequence heard;
  PhoneComparison phones;
  // A live-budget model hears them as the daemon's recogniser gives them (synth --recognize does the same).
  const bool live = c.recognize && m.live.enabled() && m.needs_labels();
  Tracks live_y;
  if (c.recognize) {
    if (m.features.mfcc.sample_rate != 16000) throw Error("check-sync: --recognize needs a 16 kHz model");
    if (live) {
      LiveSynthesis l = SynthesizeLive(c.recognizer_settings, m, audio.samples, inv, {}, c.audio);
      heard = std::move(l.labels);
      live_y = std::move(l.y);
    } else {
      heard = RecognizeRecording(c.recognizer_settings, audio.samples, inv, c.audio);
    }
    phones = ComparePhones(heard, labels, inv);
  }
  SynthOptions so;
  so.smoother = c.smoother;
  so.closure = ParseClosureRule(c.closure);
  const Tracks y = live ? live_y : Synthesize(m, audio.samples, c.recognize ? &heard : &labels, inv, so);
  const std::vector<double> opening = MouthOpening(m.pca, m.lips(), y);
  const double threshold = ClosedThreshold(m);
  const ClosureMetrics cm = MeasureClosure(opening, labels, inv, threshold, m.visual_fps, m.bilabial);
  const std::vector<double> loud =
      LoudnessDb(audio.samples, audio.sample_rate, m.visual_fps, static_cast<int>(y.rows()));
  const double r = Pearson(opening, loud);
  // The demo generator's own face on this recording (a reference for models of the demo face).
  std::vector<double> rig;
  double rig_r = std::numeric_limits<double>::quiet_NaN(), rig_mae = rig_r, rig_corr = rig_r;
  if (c.rig_reference) {
    rig = RigMouthOpening(labels, audio.samples, audio.sample_rate, inv, m.visual_fps,
                          static_cast<int>(y.rows()));
    rig_r = Pearson(rig, loud);
    rig_corr = Pearson(rig, opening);
    rig_mae = 0.0;
    for (std::size_t k = 0; k < rig.size(); ++k) rig_mae += std::abs(rig[k] - opening[k]);
    rig_mae /= static_cast<double>(std::max<std::size_t>(rig.size(), 1));
  }
  if (!c.trace.empty()) {
    std::string csv =
        rig.empty() ? "t,loudness_db,mouth_opening\n" : "t,loudness_db,mouth_opening,rig_opening\n";
    char line[128];
    for (std::size_t k = 0; k < opening.size(); ++k) {
      std::snprintf(line, sizeof(line), "%.3f,%.2f,%.5f", static_cast<double>(k) / m.visual_fps, loud[k],
                    opening[k]);
      csv += line;
      if (!rig.empty()) {
        std::snprintf(line, sizeof(line), ",%.5f", rig[k]);
        csv += line;
      }
      csv += "\n";
    }
    WriteFileAtomically(c.trace, csv);
  }
  auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  if (c.json) {
    nlohmann::json j = {{"audio", c.audio},
                        {"labels", c.labels},
                        {"model", c.model},
                        {"frames", y.rows()},
                        {"bilabials", cm.bilabials},
                        {"closed_threshold", threshold},
                        {"closed_pct", num(cm.closed_pct)},
                        {"closure_hold_pct", num(cm.closure_hold_pct)},
                        {"closure_lag_ms", num(cm.closure_lag_ms)},
                        {"loudness_corr", num(r)}};
    if (c.recognize) {
      j["labels_used"] = "recognized";
      j["phone_error_rate"] = num(phones.per);
      j["bilabials_recognized"] = phones.bilabials_found;
    }
    if (c.rig_reference) {
      j["rig_loudness_corr"] = num(rig_r);
      j["rig_opening_corr"] = num(rig_corr);
      j["rig_opening_mae"] = num(rig_mae);
    }
    std::printf("%s\n", j.dump().c_str());
    return;
  }
  std::printf(
      "check-sync: %s: %d frames, %d p/b/m; closed_pct %.0f %%, closure_hold_pct %.0f %%, closure_lag_ms "
      "%.0f "
      "(closed: lips within %.4g); mouth opening against loudness r = %.2f\n",
      c.audio.c_str(), static_cast<int>(y.rows()), cm.bilabials, cm.closed_pct, cm.closure_hold_pct,
      cm.closure_lag_ms, threshold, r);
  if (c.recognize) {
    std::printf(
        "check-sync: the model heard recognised labels: phone error rate %.3f, %d of %d p/b/m found\n",
        phones.per, phones.bilabials_found, phones.bilabials);
  }
  if (c.rig_reference) {
    std::printf(
        "check-sync: the demo rig's own face on it: mouth opening against loudness r = %.2f; the model's "
        "opening against the rig's r = %.2f, mean absolute difference %.4g\n",
        rig_r, rig_corr, rig_mae);
  }
}

}  // namespace

Runner AddCheckSyncCommand(CLI::App& app) {
  auto o = std::make_shared<CheckSyncOptions>();
  CLI::App* cmd = app.add_subcommand(
      "check-sync", "Judge a synthesis of a recording without ground truth: lip closure at p/b/m, loudness");
  cmd->add_option("--model", o->model, "Model file")->required();
  cmd->add_option("--audio", o->audio, "Audio file")->required();
  cmd->add_option("--labels", o->labels, "Its reference phoneme labels")->required();
  cmd->add_option("--smoother", o->smoother, "fir or zero-phase (as synth)")->capture_default_str();
  cmd->add_option("--closure", o->closure, "hold or paper (as synth)")->capture_default_str();
  cmd->add_flag("--json", o->json, "Print one JSON object");
  cmd->add_option("--trace", o->trace, "Also write the per-frame loudness (dB) and mouth opening as CSV");
  cmd->add_flag(
      "--rig-reference", o->rig_reference,
      "Also drive the demo corpus's rig with this audio and these labels, and compare (for models of "
      "the demo face: its opening is in the procedural face's cm)");
  cmd->add_flag("--recognize", o->recognize,
                "Synthesise from labels recognised from the audio (as live from a microphone); the closure "
                "metrics and the rig still use --labels, the reference");
  cmd->add_option("--recognizer-set", o->recognizer_settings, "With --recognize: one recogniser key");
  return [cmd, o] {
    if (cmd->parsed()) RunCheckSync(*o);
  };
}

Runner AddEvalCommand(CLI::App& app) {
  auto o = std::make_shared<EvalCliOptions>();
  CLI::App* cmd =
      app.add_subcommand("eval", "Reproduce the paper's comparison: leave-one-out synthesis and metrics");
  cmd->add_option("--corpus", o->corpus, "Corpus directory")->required();
  cmd->add_option("--out", o->out, "Output directory (results.json, results.md, closure.svg)")->required();
  cmd->add_option("--test", o->test, "Test sentences, spread evenly over the corpus")->capture_default_str();
  cmd->add_option(
         "--setups", o->setups,
         "gt, xpost, xzero, xpaper, x, ppost, conly, ridge, xrec (recognised test labels), xrec-matched "
         "(trained on recognised labels too)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--label-jitter-ms", o->jitter, "Sigma of the test labels' boundary noise, ms")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--latency-ms", o->latency,
                  "Latency budgets (train --latency) to train and test at, ms, e.g. 240,120,60")
      ->delimiter(',');
  cmd->add_option("--future-ms", o->future, "Future extent of the context window (and S), ms")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--trees", o->trees, "Trees per forest")->capture_default_str();
  cmd->add_option("--min-leaf", o->min_leaf, "Minimum samples per leaf of each forest (train --min-leaf)")
      ->capture_default_str();
  cmd->add_option("--threads", o->threads, "Training threads (0: all cores)")->capture_default_str();
  cmd->add_option("--seed", o->seed, "Seed of the label jitter")->capture_default_str();
  cmd->add_option(
         "--test-voices", o->test_voices,
         "Leave-voice-out instead: for each voice (as the corpus records it, e.g. flite:slt; 'all' for "
         "every one) train on the other voices without the test texts, test on the held-out voice and "
         "on the training voices; writes voices.json and voices.md (setups gt, xpost, conly by default)")
      ->delimiter(',');
  cmd->add_option("--test-gain-db", o->test_gain_db,
                  "Gain applied to the test audio (another microphone's level)")
      ->capture_default_str();
  cmd->add_option("--test-noise-dbfs", o->test_noise_dbfs,
                  "White noise added to the test audio at this RMS level, dBFS (e.g. -50; default none)");
  cmd->add_option("--config", o->config, "TOML feature configuration for every model (e.g. normalisation)");
  cmd->add_option("--set", o->settings, "Override one feature configuration key, e.g. --set norm.mode=cmn");
  cmd->add_option("--recognizer-set", o->recognizer_settings,
                  "For xrec and xrec-matched: one recogniser key, e.g. recognizer.stability_ms=200");
  cmd->add_flag(
      "--real-faces", o->real_faces,
      "Judge against real faces: a landmark corpus (corpus import-video), its speakers held out in "
      "turn (--test-voices, default all) or each take's tail (--test-split); setups loudness, mean, c, "
      "xrec, xrec-matched, c-ridge (also xrec-ridge); writes real-faces.json and real-faces.md");
  cmd->add_option("--baseline-model", o->baseline_models,
                  "With --real-faces: a model trained elsewhere (e.g. the quick start's) judged beside them, "
                  "audio only (recognised labels); a setup named after the file");
  cmd->add_option("--peer-tracks", o->peer_tracks,
                  "With --real-faces: other lip-sync tools' output (bench/peers/run.mjs writes it), a folder "
                  "per tool of <sentence>.csv, each tool a setup judged beside the models");
  cmd->add_flag("--live-budget", o->live_budget,
                "With --real-faces: train the setups for the live budget (train --latency live); live-budget "
                "models hear the test audio's labels as the daemon's recogniser gives them, block by block");
  cmd->add_option("--live", o->live, "With --live-budget: one key=value over its defaults (train --live)");
  cmd->add_option("--test-sentences", o->test_sentences,
                  "With --real-faces: hold out these sentences (one fold), train on the rest")
      ->delimiter(',');
  cmd->add_option("--test-split", o->test_split,
                  "With --real-faces: train on the first 1 - F of every take, test on the rest (e.g. 0.2)");
  cmd->add_option("--components", o->components, "With --real-faces: the face model's D (train --components)")
      ->capture_default_str();
  return [cmd, o] {
    if (cmd->parsed()) RunEval(*o);
  };
}

}  // namespace speechmesh::cli
