// The evaluation's reports: JSON, Markdown and the closure figure (SVG).
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/base/text.h"
#include "core/eval/evaluation.h"

namespace speechmesh {
namespace {

std::string Cell(const MetricTable& t, const char* metric, int prec) {
  const auto it = t.find(metric);
  if (it == t.end() || !std::isfinite(it->second.mean)) return "n/a";
  std::ostringstream c;
  c.setf(std::ios::fixed);
  c.precision(prec);
  c << it->second.mean << " ± " << it->second.sd;
  return c.str();
}

// The test audio's channel, when it is not the corpus's own.
std::string ChannelNote(const EvalOptions& o) {
  std::ostringstream n;
  if (o.test_gain_db != 0.0) n << " Test audio gain " << o.test_gain_db << " dB.";
  if (std::isfinite(o.test_noise_dbfs))
    n << " White noise added to the test audio at " << o.test_noise_dbfs << " dBFS.";
  return n.str();
}

}  // namespace

std::string VoiceEvalJson(const VoiceEvalResult& r, const Corpus& corpus, const EvalOptions& o) {
  using nlohmann::json;
  json j;
  j["corpus"] = corpus.manifest().name;
  j["voices"] = r.voices;
  j["test_texts"] = r.test_texts;
  j["trees"] = o.train.forest.n_trees;
  j["norm"] = std::string(NormModeName(o.train.features.norm.mode));
  j["test_gain_db"] = o.test_gain_db;
  j["test_noise_dbfs"] = std::isfinite(o.test_noise_dbfs) ? json(o.test_noise_dbfs) : json(nullptr);
  j["forests_trained"] = r.forests_trained;
  j["seconds"] = r.seconds;
  for (const auto& [voice, setups] : r.by_voice) {
    for (const auto& [setup, groups] : setups) {
      for (const auto& [g, t] : groups) {
        for (const auto& [k, v] : t) {
          j["by_voice"][voice][setup][g][k] = std::isfinite(v.mean) ? json(v.mean) : json(nullptr);
          j["by_voice"][voice][setup][g][k + "_sd"] = std::isfinite(v.sd) ? json(v.sd) : json(nullptr);
          j["by_voice"][voice][setup][g][k + "_n"] = v.n;
        }
      }
    }
    j["trained_on"][voice] = r.trained_on.at(voice);
  }
  return j.dump(2) + "\n";
}

std::string VoiceEvalMarkdown(const VoiceEvalResult& r, const Corpus& corpus, const EvalOptions& o) {
  std::ostringstream md;
  md << "# Leave-voice-out evaluation of '" << corpus.manifest().name << "'\n\n";
  md << r.test_texts.size() << " test texts held out of every model; per test voice, models trained on the "
     << "other voices (" << o.train.forest.n_trees << " trees, norm "
     << NormModeName(o.train.features.norm.mode) << "; " << r.forests_trained << " forests, "
     << static_cast<int>(r.seconds)
     << " s) synthesise the test texts in the held-out voice and in the training voices. Mean ± standard "
     << "deviation over sentences; lengths in " << corpus.manifest().units << "." << ChannelNote(o) << "\n\n";
  md << "| test voice | setup | lve (held-out voice) | lve (training voices) | ratio | param_mse (held-out / "
        "training) | closed % | hold % | closure lag ms |\n|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& [voice, setups] : r.by_voice) {
    for (const auto& setup : o.setups) {
      const auto it = setups.find(setup);
      if (it == setups.end()) continue;
      const auto& g = it->second;
      const MetricTable empty;
      const MetricTable& h = g.count("held_out_voice") ? g.at("held_out_voice") : empty;
      const MetricTable& t = g.count("training_voices") ? g.at("training_voices") : empty;
      std::ostringstream ratio;
      ratio.setf(std::ios::fixed);
      ratio.precision(2);
      if (h.count("lve_mm") && t.count("lve_mm") && t.at("lve_mm").mean > 0.0)
        ratio << h.at("lve_mm").mean / t.at("lve_mm").mean;
      else
        ratio << "n/a";
      md << "| " << voice << " | " << setup << " | " << Cell(h, "lve_mm", 4) << " | " << Cell(t, "lve_mm", 4)
         << " | " << ratio.str() << " | " << Cell(h, "param_mse", 2) << " / " << Cell(t, "param_mse", 2)
         << " | " << Cell(h, "closed_pct", 0) << " | " << Cell(h, "closure_hold_pct", 0) << " | "
         << Cell(h, "closure_lag_ms", 0) << " |\n";
    }
  }
  md << "\n";
  return md.str();
}

std::string EvalResultJson(const EvalResult& r, const Corpus& corpus, const EvalOptions& o) {
  using nlohmann::json;
  auto table = [](const MetricTable& t) {
    json j;
    for (const auto& [k, v] : t) {
      j[k] = std::isfinite(v.mean) ? json(v.mean) : json(nullptr);
      j[k + "_sd"] = std::isfinite(v.sd) ? json(v.sd) : json(nullptr);
      j[k + "_n"] = v.n;
    }
    return j;
  };
  json root;
  for (const auto& [setup, conds] : r.by_jitter) {
    for (const auto& [c, t] : conds) root["setups"][setup]["jitter_ms"][c] = table(t);
  }
  for (const auto& [setup, conds] : r.by_latency) {
    for (const auto& [c, t] : conds) {
      root["latency_ms"][setup][c] = table(t);
      root["latency_ms"][setup][c]["total_ms"] = r.latency_total_ms.count(c) ? r.latency_total_ms.at(c) : 0.0;
    }
  }
  for (const auto& [setup, conds] : r.by_future) {
    for (const auto& [c, t] : conds) root["future_ms"][setup][c] = table(t);
  }
  root["corpus"] = {
      {"name", corpus.manifest().name},   {"dir", corpus.dir()},
      {"sentences", corpus.size()},       {"vertices", corpus.num_vertices()},
      {"units", corpus.manifest().units}, {"mouth_region_vertices", corpus.MouthRegion().size()}};
  root["settings"] = {{"test_sentences", r.test_names},       {"setups", o.setups},
                      {"label_jitter_ms", o.jitter_ms},       {"future_ms", o.future_ms},
                      {"trees", o.train.forest.n_trees},      {"seed", o.seed},
                      {"forests_trained", r.forests_trained}, {"seconds", r.seconds}};
  return root.dump(2) + "\n";
}

std::string EvalResultMarkdown(const EvalResult& r, const Corpus& corpus, const EvalOptions& o) {
  std::ostringstream md;
  md.setf(std::ios::fixed);
  md << "# Evaluation of '" << corpus.manifest().name << "'\n\n";
  md << r.test_names.size() << " test sentences, each synthesised by models trained on all other sentences ("
     << o.train.forest.n_trees << " trees; " << r.forests_trained << " forests, "
     << static_cast<int>(r.seconds)
     << " s). Mean ± standard deviation over the test sentences; lengths in the corpus's units ("
     << corpus.manifest().units << ")." << ChannelNote(o) << "\n\n";
  for (const auto& sigma : o.jitter_ms) {
    std::ostringstream k;
    k << sigma;
    md << "## Label jitter " << k.str() << " ms (future " << NumberKey(o.future_ms.front()) << " ms)\n\n";
    md << "| setup | param_mse | lve | closure | closed % | hold % | closure lag ms | lag ms | open_corr | "
          "jitter "
          "|\n|---|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& setup : o.setups) {
      const auto it = r.by_jitter.find(setup);
      if (it == r.by_jitter.end() || !it->second.count(k.str())) continue;
      const MetricTable& t = it->second.at(k.str());
      md << "| " << setup << " | " << Cell(t, "param_mse", 3) << " | " << Cell(t, "lve_mm", 4) << " | "
         << Cell(t, "closure_mm", 4) << " | " << Cell(t, "closed_pct", 0) << " | "
         << Cell(t, "closure_hold_pct", 0) << " | " << Cell(t, "closure_lag_ms", 0) << " | "
         << Cell(t, "lag_ms", 0) << " | " << Cell(t, "open_corr", 3) << " | " << Cell(t, "jitter", 5)
         << " |\n";
    }
    md << "\n";
  }
  if (o.future_ms.size() > 1) {
    md << "## Look-ahead (no label jitter): param_mse by future extent\n\n| setup |";
    for (double f : o.future_ms) md << " " << NumberKey(f) << " ms |";
    md << "\n|---|";
    for (std::size_t i = 0; i < o.future_ms.size(); ++i) md << "---|";
    md << "\n";
    for (const auto& setup : o.setups) {
      const auto it = r.by_future.find(setup);
      if (it == r.by_future.end()) continue;
      md << "| " << setup << " |";
      for (double f : o.future_ms) {
        std::ostringstream k;
        k << f;
        md << " " << (it->second.count(k.str()) ? Cell(it->second.at(k.str()), "param_mse", 3) : "n/a")
           << " |";
      }
      md << "\n";
    }
    md << "\n";
  }
  if (!o.latency_ms.empty()) {
    md << "## Latency budgets (no label jitter): live total look-ahead and fidelity\n\n"
          "| setup | budget | total ms | param_mse | closed % | hold % | lag ms | jitter |\n"
          "|---|---|---|---|---|---|---|---|\n";
    for (const auto& setup : o.setups) {
      const auto it = r.by_latency.find(setup);
      if (it == r.by_latency.end()) continue;
      for (double l : o.latency_ms) {
        const std::string k = NumberKey(l);
        if (!it->second.count(k)) continue;
        const MetricTable& t = it->second.at(k);
        md << "| " << setup << " | " << k << " ms | "
           << (r.latency_total_ms.count(k) ? NumberKey(r.latency_total_ms.at(k)) : std::string("n/a"))
           << " | " << Cell(t, "param_mse", 3) << " | " << Cell(t, "closed_pct", 0) << " | "
           << Cell(t, "closure_hold_pct", 0) << " | " << Cell(t, "lag_ms", 0) << " | " << Cell(t, "jitter", 5)
           << " |\n";
      }
    }
    md << "\n";
  }
  return md.str();
}

std::string EvalFigureSvg(const EvalResult& r, const PhonemeInventory& inventory) {
  const double w = 900, h = 360, left = 60, right = 20, top = 30, plot_h = 220;
  std::size_t frames = 0;
  double ymax = 0.0;
  for (const auto& [k, v] : r.figure_closure) {
    frames = std::max(frames, v.size());
    for (double x : v) ymax = std::max(ymax, x);
  }
  if (frames < 2 || ymax <= 0.0) return "<svg xmlns=\"http://www.w3.org/2000/svg\"/>\n";
  auto X = [&](double frame) { return left + (w - left - right) * frame / static_cast<double>(frames - 1); };
  auto Y = [&](double v) { return top + plot_h * (1.0 - v / ymax); };
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(1);
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << w << "\" height=\"" << h
    << "\" font-family=\"sans-serif\" font-size=\"11\">\n";
  s << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  s << "<text x=\"" << left
    << "\" y=\"18\" font-size=\"13\">Mouth opening (lip-centre distance) of test sentence "
    << r.figure_sentence << ": GT, Xpost, Ppost; p/b/m shaded</text>\n";
  // Bilabials shaded, labels under the plot.
  for (const auto& l : r.figure_labels.labels) {
    const double a = X(MicrosToSeconds(l.start) * 50.0), b = X(MicrosToSeconds(l.end) * 50.0);
    if (inventory.IsBilabial(l.phone)) {
      s << "<rect x=\"" << a << "\" y=\"" << top << "\" width=\"" << std::max(1.0, b - a) << "\" height=\""
        << plot_h << "\" fill=\"#ffe0e0\"/>\n";
    }
    s << "<line x1=\"" << a << "\" y1=\"" << top + plot_h << "\" x2=\"" << a << "\" y2=\""
      << top + plot_h + 30 << "\" stroke=\"#bbb\"/>\n";
    if (l.phone != inventory.silence()) {
      s << "<text x=\"" << 0.5 * (a + b) << "\" y=\"" << top + plot_h + 20 << "\" text-anchor=\"middle\""
        << (inventory.IsBilabial(l.phone) ? " fill=\"#c00\" font-weight=\"bold\"" : "") << ">"
        << inventory.Name(l.phone) << "</text>\n";
    }
  }
  s << "<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << w - left - right << "\" height=\""
    << plot_h << "\" fill=\"none\" stroke=\"black\"/>\n";
  const std::pair<const char*, const char*> series[] = {
      {"gt", "black"}, {"xpost", "#1f77b4"}, {"ppost", "#ff7f0e"}};
  double ly = top + 15;
  for (const auto& [name, colour] : series) {
    const auto it = r.figure_closure.find(name);
    if (it == r.figure_closure.end()) continue;
    s << "<polyline fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"1.5\" points=\"";
    for (std::size_t k = 0; k < it->second.size(); ++k)
      s << X(static_cast<double>(k)) << "," << Y(it->second[k]) << " ";
    s << "\"/>\n";
    s << "<text x=\"" << w - right - 60 << "\" y=\"" << ly << "\" fill=\"" << colour << "\">" << name
      << "</text>\n";
    ly += 14;
  }
  s << "<text x=\"" << left - 8 << "\" y=\"" << Y(ymax) + 4 << "\" text-anchor=\"end\">" << ymax
    << "</text>\n";
  s << "<text x=\"" << left - 8 << "\" y=\"" << Y(0) + 4 << "\" text-anchor=\"end\">0</text>\n";
  s << "<text x=\"" << 0.5 * (left + w) << "\" y=\"" << h - 8
    << "\" text-anchor=\"middle\">time (frames at 50 fps, " << frames << " frames)</text>\n";
  s << "</svg>\n";
  return s.str();
}

}  // namespace speechmesh
