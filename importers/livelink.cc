#include "importers/livelink.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <optional>

#include "core/base/error.h"
#include "core/base/text.h"
#include "core/face/corpus.h"
#include "core/face/mouth_channels.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "importers/take.h"
#include "platform/config_paths.h"

namespace speechmesh {
namespace {

constexpr std::string_view kRotations[] = {"HeadYaw",     "HeadPitch",     "HeadRoll",
                                           "LeftEyeYaw",  "LeftEyePitch",  "LeftEyeRoll",
                                           "RightEyeYaw", "RightEyePitch", "RightEyeRoll"};

std::vector<std::string_view> SplitCsv(std::string_view line) {
  std::vector<std::string_view> out;
  for (std::size_t from = 0;;) {
    const std::size_t comma = line.find(',', from);
    std::string_view f = line.substr(from, comma == std::string_view::npos ? comma : comma - from);
    while (!f.empty() && std::isspace(static_cast<unsigned char>(f.back()))) f.remove_suffix(1);
    while (!f.empty() && std::isspace(static_cast<unsigned char>(f.front()))) f.remove_prefix(1);
    out.push_back(f);
    if (comma == std::string_view::npos) return out;
    from = comma + 1;
  }
}

bool Lower(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

struct Timecode {
  long long h, m, s, ff;
  double sub;
};

std::optional<Timecode> ParseTimecode(std::string_view t) {
  Timecode tc{};
  long long* parts[] = {&tc.h, &tc.m, &tc.s, &tc.ff};
  std::size_t at = 0;
  for (int i = 0; i < 4; ++i) {
    const char* b = t.data() + at;
    const char* e = t.data() + t.size();
    auto [p, ec] = std::from_chars(b, e, *parts[i]);
    if (ec != std::errc() || p == b || *parts[i] < 0) return std::nullopt;
    at = static_cast<std::size_t>(p - t.data());
    if (i < 3) {
      if (at >= t.size() || t[at] != ':') return std::nullopt;
      ++at;
    }
  }
  tc.sub = 0.0;
  if (at < t.size()) {
    if (t[at] != '.' || at + 1 >= t.size()) return std::nullopt;
    std::string_view digits = t.substr(at + 1);
    double scale = 0.1;
    for (char c : digits) {
      if (c < '0' || c > '9') return std::nullopt;
      tc.sub += scale * (c - '0');
      scale /= 10.0;
    }
  }
  if (tc.m > 59 || tc.s > 59) return std::nullopt;
  return tc;
}

}  // namespace

LiveLinkTake ReadLiveLinkCsv(const std::string& path, double fps) {
  const std::string text = ReadFileBytes(path, "Live Link Face CSV");
  auto where = [&](int line) { return "'" + path + "' line " + std::to_string(line) + ": "; };
  std::vector<std::string_view> lines;
  for (std::size_t from = 0; from < text.size();) {
    std::size_t nl = text.find('\n', from);
    if (nl == std::string::npos) nl = text.size();
    std::string_view l(text.data() + from, nl - from);
    if (!l.empty() && l.back() == '\r') l.remove_suffix(1);
    lines.push_back(l);
    from = nl + 1;
  }
  while (!lines.empty() && lines.back().empty()) lines.pop_back();
  if (lines.empty()) throw Error("'" + path + "': empty, not a Live Link Face CSV");
  const auto header = SplitCsv(lines[0]);
  if (header.size() < 3 || !Lower(header[0], "Timecode") || !Lower(header[1], "BlendShapeCount")) {
    throw Error(where(1) + "not a Live Link Face CSV (the header starts Timecode,BlendShapeCount,...)");
  }
  LiveLinkTake take;
  std::vector<int> column(header.size(), -1);  // >= 0: blendshape k; <= -2: rotation -2 - k
  const auto arkit = ArkitBlendshapeNames();
  for (std::size_t c = 2; c < header.size(); ++c) {
    const auto b =
        std::find_if(arkit.begin(), arkit.end(), [&](std::string_view n) { return Lower(n, header[c]); });
    if (b != arkit.end()) {
      column[c] = static_cast<int>(take.names.size());
      take.names.emplace_back(*b);
      continue;
    }
    const auto r = std::find_if(std::begin(kRotations), std::end(kRotations),
                                [&](std::string_view n) { return Lower(n, header[c]); });
    if (r == std::end(kRotations)) {
      throw Error(where(1) + "column " + std::to_string(c + 1) + " '" + std::string(header[c].substr(0, 40)) +
                  "' is neither an ARKit blendshape nor a head or eye rotation");
    }
    column[c] = -2 - static_cast<int>(take.rotations.size());
    take.rotations.emplace_back(*r);
  }
  const auto rows = static_cast<Eigen::Index>(lines.size() - 1);
  take.weights.resize(rows, static_cast<Eigen::Index>(take.names.size()));
  take.rotation_values.resize(rows, static_cast<Eigen::Index>(take.rotations.size()));
  std::vector<Timecode> codes;
  long long max_ff = -1;
  for (Eigen::Index r = 0; r < rows; ++r) {
    const int line = static_cast<int>(r) + 2;
    const auto f = SplitCsv(lines[static_cast<std::size_t>(r) + 1]);
    if (f.size() != header.size()) {
      throw Error(where(line) + std::to_string(f.size()) + " fields, the header has " +
                  std::to_string(header.size()));
    }
    const auto tc = ParseTimecode(f[0]);
    if (!tc)
      throw Error(where(line) + "timecode '" + std::string(f[0].substr(0, 32)) +
                  "' is not HH:MM:SS:FF[.mmm]");
    codes.push_back(*tc);
    max_ff = std::max(max_ff, tc->ff);
    for (std::size_t c = 2; c < f.size(); ++c) {
      double v = 0.0;
      const auto [p, ec] = std::from_chars(f[c].data(), f[c].data() + f[c].size(), v);
      if (ec != std::errc() || p != f[c].data() + f[c].size() || !std::isfinite(v)) {
        throw Error(where(line) + "column " + std::to_string(c + 1) + " (" + std::string(header[c]) + "): '" +
                    std::string(f[c].substr(0, 32)) + "' is not a number");
      }
      if (column[c] >= 0) {
        take.weights(r, column[c]) = static_cast<float>(v);
      } else {
        take.rotation_values(r, -2 - column[c]) = static_cast<float>(v);
      }
    }
  }
  if (fps <= 0.0) {
    fps = 60.0;
    const long long seen = max_ff + 1;
    bool full_second =
        !codes.empty() && (codes.back().h * 3600 + codes.back().m * 60 + codes.back().s) >
                              (codes.front().h * 3600 + codes.front().m * 60 + codes.front().s);
    if (full_second) {
      for (double candidate : {24.0, 25.0, 30.0, 48.0, 50.0, 60.0, 120.0}) {
        if (candidate >= static_cast<double>(seen)) {
          fps = candidate;
          break;
        }
      }
    }
  }
  take.fps = fps;
  for (std::size_t i = 0; i < codes.size(); ++i) {
    const Timecode& c = codes[i];
    if (static_cast<double>(c.ff) >= fps) {
      throw Error(where(static_cast<int>(i) + 2) + "frame " + std::to_string(c.ff) + " in a second of " +
                  std::to_string(static_cast<int>(fps)) + " frames");
    }
    const double t =
        static_cast<double>(c.h * 3600 + c.m * 60 + c.s) + (static_cast<double>(c.ff) + c.sub) / fps;
    take.times.push_back(t);
  }
  const double t0 = take.times.empty() ? 0.0 : take.times.front();
  for (std::size_t i = 0; i < take.times.size(); ++i) {
    take.times[i] -= t0;
    if (i > 0 && !(take.times[i] > take.times[i - 1])) {
      throw Error(where(static_cast<int>(i) + 2) + "the timecode does not advance");
    }
  }
  return take;
}

LiveLinkImportResult ImportLiveLinkTake(const LiveLinkImportOptions& o) {
  const PhonemeInventory inventory = LoadInventory();
  const LiveLinkTake take = ReadLiveLinkCsv(o.csv, o.fps);
  LiveLinkImportResult r;
  r.name = o.name.empty() ? std::filesystem::path(o.csv).stem().string() : o.name;
  r.fps = take.fps;
  std::vector<std::string> names = take.names;
  if (o.rotations) names.insert(names.end(), take.rotations.begin(), take.rotations.end());
  r.channels = static_cast<int>(names.size());

  const Take t = ReadTake({o.audio, o.labels, o.label_format, o.symbol_set, o.lenient}, inventory);
  const Audio& audio = t.audio;
  const LabelSequence& labels = t.labels;
  r.warnings = labels.warnings;

  // The uniform grid k / fps over the audio's length, each frame from the take's by its time.
  const double audio_s = static_cast<double>(audio.samples.size()) / audio.sample_rate;
  const int frames = std::max(1, static_cast<int>(std::lround(audio_s * take.fps)));
  const auto n = static_cast<Eigen::Index>(take.times.size());
  FeatureMatrix w(frames, static_cast<Eigen::Index>(names.size()));
  const auto value = [&](Eigen::Index f, std::size_t c) {
    return c < take.names.size() ? take.weights(f, static_cast<Eigen::Index>(c))
                                 : take.rotation_values(f, static_cast<Eigen::Index>(c - take.names.size()));
  };
  Eigen::Index j = 0;
  for (int k = 0; k < frames; ++k) {
    const double t = k / take.fps;
    while (j + 1 < n && take.times[static_cast<std::size_t>(j + 1)] <= t + 1e-9) ++j;
    const double t0 = take.times[static_cast<std::size_t>(j)];
    double a = 0.0;
    Eigen::Index j1 = j;
    if (j + 1 < n && t > t0) {
      j1 = j + 1;
      a = std::clamp((t - t0) / (take.times[static_cast<std::size_t>(j1)] - t0), 0.0, 1.0);
    }
    for (std::size_t c = 0; c < names.size(); ++c)
      w(k, static_cast<Eigen::Index>(c)) = static_cast<float>((1.0 - a) * value(j, c) + a * value(j1, c));
  }
  const double take_s = take.times.back() + 1.0 / take.fps;
  const int stored = static_cast<int>(std::lround(take_s * take.fps));
  r.filled = std::max(0, std::min(stored, frames) - static_cast<int>(n));
  r.padded = std::max(0, frames - stored);
  r.trimmed = std::max(0, stored - frames);
  r.frames = frames;

  std::error_code ec;
  if (!std::filesystem::exists(std::filesystem::path(o.corpus) / kManifestName, ec)) {
    CorpusManifest m;
    m.name = std::filesystem::path(o.corpus).filename().string();
    m.mesh_fps = take.fps;
    m.audio_rate = o.audio_rate;
    m.units = "weight";
    m.inventory = inventory.name();
    m.info["source"] = "speechmesh corpus import-livelink";
    m.SetChannels(names, "corpus '" + o.corpus + "'");
    CorpusWriter::Channels(o.corpus, m);
  }
  CorpusWriter writer = CorpusWriter::Append(o.corpus);
  const CorpusManifest& m = writer.manifest();
  if (!m.is_channels())
    throw Error("corpus '" + o.corpus + "' is a mesh corpus: a Live Link take goes into a channels corpus");
  if (m.channels != names) {
    throw Error("take '" + o.csv + "': its " + std::to_string(names.size()) + " channels are not corpus '" +
                o.corpus + "''s " + std::to_string(m.channels.size()) +
                (o.rotations ? "" : " (rotations dropped; --rotations keeps them)"));
  }
  if (std::abs(m.mesh_fps - take.fps) > 1e-6) {
    throw Error("take '" + o.csv + "': " + std::to_string(take.fps) + " fps, corpus '" + o.corpus +
                "' is at " + std::to_string(m.mesh_fps) + " fps");
  }
  SentenceTiming timing;
  timing.labelled = !o.labels.empty();  // without labels: only c models train on it
  writer.AddSentence(r.name, audio.samples, audio.sample_rate, labels, inventory, ChannelFramesAsPoints(w),
                     "", "", o.voice, timing);
  return r;
}

}  // namespace speechmesh
