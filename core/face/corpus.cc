#include "core/face/corpus.h"

#include <fnmatch.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/face/mouth_channels.h"

namespace speechmesh {
namespace fs = std::filesystem;
namespace {

std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out + "\"";
}

std::string Num(double v) {
  std::ostringstream s;
  s.precision(12);
  s << v;
  std::string r = s.str();
  if (r.find_first_of(".eE") == std::string::npos) r += ".0";
  return r;
}

toml::table ParseTomlOrThrow(std::string_view text, const std::string& source, const std::string& what) {
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    std::ostringstream msg;
    msg << what << " '" << source << "', line " << e.source().begin.line << ": " << e.description();
    throw Error(msg.str());
  }
}

bool IsMeshFile(const fs::path& p) {
  const std::string ext = AsciiLower(p.extension().string());
  return ext == ".obj" || ext == ".ply" || ext == ".vl";
}

void CheckFinite(const float* v, int n, const std::string& sentence, const std::string& file, int frame) {
  for (int i = 0; i < 3 * n; ++i) {
    if (!std::isfinite(v[i])) {
      throw Error("sentence '" + sentence + "', frames '" + file + "': frame " + std::to_string(frame) +
                  ", vertex " + std::to_string(i / 3) + ": " + (std::isnan(v[i]) ? "NaN" : "infinite") +
                  " coordinate");
    }
  }
}

// Mesh and audio durations may disagree by at most one frame.
void CheckDurations(const std::string& sentence, const std::string& frames_what, int frames, double fps,
                    const std::string& audio_what, double audio_s) {
  const double mesh_s = frames / fps;
  if (std::abs(audio_s - mesh_s) <= 1.0 / fps + 1e-9) return;
  std::ostringstream msg;
  msg.precision(4);
  msg << "sentence '" << sentence << "': " << frames_what << " last " << mesh_s << " s (" << frames
      << " frames at " << fps << " fps) but " << audio_what << " lasts " << audio_s
      << " s: they disagree by more than one frame";
  throw Error(msg.str());
}

// A (frames,) .npy of frame times: finite, increasing, one per frame.
std::vector<double> ReadFrameTimes(const std::string& path, int frames, const std::string& sentence) {
  NpyArray a;
  try {
    a = ReadNpy(path);
  } catch (const Error& err) {
    throw Error("sentence '" + sentence + "': " + err.what());
  }
  if (a.shape.size() != 1 || a.shape[0] != frames) {
    throw Error("sentence '" + sentence + "': frame times '" + path + "' must hold one time per frame (" +
                std::to_string(frames) + ")");
  }
  std::vector<double> t(a.data.begin(), a.data.end());
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (!std::isfinite(t[k]) || (k > 0 && !(t[k] > t[k - 1]))) {
      throw Error("sentence '" + sentence + "': frame times '" + path + "': time " + std::to_string(k) +
                  " is not finite or not after the one before");
    }
  }
  return t;
}

void ValidateName(const std::string& name) {
  if (name.empty() || name.find('/') != std::string::npos || name == "." || name == ".." ||
      name.find('\\') != std::string::npos) {
    throw Error("sentence name '" + name + "' must be non-empty and hold no path separators");
  }
}

bool IsArkitName(const std::string& name) {
  const auto all = ArkitBlendshapeNames();
  return std::find(all.begin(), all.end(), name) != all.end();
}

// Live Link Face's head and eye rotation columns (normalised to [-1, 1]).
bool IsRotationName(const std::string& name) {
  for (const char* r : {"HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
                        "RightEyeYaw", "RightEyePitch", "RightEyeRoll"}) {
    if (name == r) return true;
  }
  return false;
}

// A channel named like an ARKit blendshape but spelled otherwise (JawOpen, jaw_open) is a mistake that
// would leave the avatar's jawOpen unanimated; other names (a custom rig's) are the user's.
void CheckChannelNames(const std::vector<std::string>& names, std::vector<CorpusProblem>* problems) {
  const auto squash = [](const std::string& s) {
    std::string out;
    for (char c : s) {
      if (c != '_' && c != '-' && c != ' ')
        out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    }
    return out;
  };
  for (const std::string& n : names) {
    if (IsArkitName(n) || IsRotationName(n)) continue;
    for (std::string_view a : ArkitBlendshapeNames()) {
      if (squash(n) == squash(std::string(a))) {
        problems->push_back(
            {"", kManifestName,
             "channel '" + n + "' is not spelled as ARKit spells it: '" + std::string(a) + "'"});
      }
    }
  }
}

// ARKit weights lie in [0, 1], rotations in [-1, 1] (a little rounding allowed).
// One problem per channel out of range, with its worst frame.
void CheckChannelRanges(const CorpusSentence& s, const std::vector<std::string>& names,
                        const std::string& file, std::vector<CorpusProblem>* problems) {
  const FeatureMatrix w = PointsAsChannelFrames(s.mesh.frames);
  constexpr float kSlack = 1e-3f;
  for (Eigen::Index c = 0; c < w.cols(); ++c) {
    const std::string& n = names[static_cast<std::size_t>(c)];
    const float lo = IsRotationName(n) ? -1.0f : 0.0f;
    if (!IsArkitName(n) && !IsRotationName(n)) continue;  // a custom channel's range is its own
    Eigen::Index fmin = 0, fmax = 0;
    const float vmin = w.col(c).minCoeff(&fmin), vmax = w.col(c).maxCoeff(&fmax);
    char msg[200];
    if (vmin < lo - kSlack) {
      std::snprintf(msg, sizeof(msg), "channel '%s' is %.4g at frame %ld, below %g", n.c_str(),
                    static_cast<double>(vmin), static_cast<long>(fmin), static_cast<double>(lo));
      problems->push_back({s.name, file, msg});
    } else if (vmax > 1.0f + kSlack) {
      std::snprintf(msg, sizeof(msg), "channel '%s' is %.4g at frame %ld, above 1", n.c_str(),
                    static_cast<double>(vmax), static_cast<long>(fmax));
      problems->push_back({s.name, file, msg});
    }
  }
}

}  // namespace

bool NaturalLess(const std::string& a, const std::string& b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) && std::isdigit(static_cast<unsigned char>(b[j]))) {
      std::size_t ie = i, je = j;
      while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
      while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
      std::string_view da(a.data() + i, ie - i), db(b.data() + j, je - j);
      while (da.size() > 1 && da.front() == '0') da.remove_prefix(1);
      while (db.size() > 1 && db.front() == '0') db.remove_prefix(1);
      if (da.size() != db.size()) return da.size() < db.size();
      if (da != db) return da < db;
      i = ie;
      j = je;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i;
      ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

std::optional<int> Landmarks::Find(const std::string& name) const {
  if (name == "upper_lip") return upper_lip;
  if (name == "lower_lip") return lower_lip;
  if (name == "mouth_left") return mouth_left;
  if (name == "mouth_right") return mouth_right;
  if (name == "chin") return chin;
  auto it = extra.find(name);
  if (it == extra.end()) return std::nullopt;
  return it->second;
}

Landmarks Landmarks::ParseToml(std::string_view text, const std::string& source) {
  const toml::table doc = ParseTomlOrThrow(text, source, "landmarks");
  const toml::table* t = doc.get_as<toml::table>("landmarks");
  if (t == nullptr) t = &doc;
  Landmarks l;
  for (const auto& [k, v] : *t) {
    const std::string key(k.str());
    const auto iv = v.value<std::int64_t>();
    if (!v.is_integer() || !iv)
      throw Error("landmarks '" + source + "': '" + key + "' must be a vertex index");
    const int idx = static_cast<int>(*iv);
    if (key == "upper_lip")
      l.upper_lip = idx;
    else if (key == "lower_lip")
      l.lower_lip = idx;
    else if (key == "mouth_left")
      l.mouth_left = idx;
    else if (key == "mouth_right")
      l.mouth_right = idx;
    else if (key == "chin")
      l.chin = idx;
    else
      l.extra[key] = idx;
  }
  return l;
}

std::string Landmarks::ToToml() const {
  std::string out =
      "upper_lip = " + std::to_string(upper_lip) + "\nlower_lip = " + std::to_string(lower_lip) +
      "\nmouth_left = " + std::to_string(mouth_left) + "\nmouth_right = " + std::to_string(mouth_right) +
      "\nchin = " + std::to_string(chin) + "\n";
  for (const auto& [k, v] : extra) out += k + " = " + std::to_string(v) + "\n";
  return out;
}

void Landmarks::Validate(int num_vertices, const std::string& where, bool lips_only) const {
  const std::pair<const char*, int> required[] = {{"upper_lip", upper_lip},
                                                  {"lower_lip", lower_lip},
                                                  {"mouth_left", mouth_left},
                                                  {"mouth_right", mouth_right},
                                                  {"chin", chin}};
  for (const auto& [name, v] : std::span(required, lips_only ? 2 : 5)) {
    if (v < 0) throw Error(where + ": landmark '" + name + "' is missing");
    if (v >= num_vertices) {
      throw Error(where + ": landmark '" + std::string(name) + "' = " + std::to_string(v) +
                  " is out of range for a mesh of " + std::to_string(num_vertices) + " vertices");
    }
  }
  for (const auto& [name, v] : extra) {
    if (v < 0 || v >= num_vertices) {
      throw Error(where + ": landmark '" + name + "' = " + std::to_string(v) +
                  " is out of range for a mesh of " + std::to_string(num_vertices) + " vertices");
    }
  }
  if (upper_lip == lower_lip)
    throw Error(where + ": landmarks 'upper_lip' and 'lower_lip' are the same vertex");
}

CorpusManifest CorpusManifest::Parse(std::string_view text, const std::string& source) {
  const toml::table t = ParseTomlOrThrow(text, source, "corpus manifest");
  const std::string where = "corpus manifest '" + source + "'";
  if (t["format"].value_or(std::string()) != "speechmesh-corpus") {
    throw Error(where + ": not a speechmesh corpus (format must be \"speechmesh-corpus\")");
  }
  const auto version = t["version"].value_or(std::int64_t{0});
  if (version != 1)
    throw Error(where + ": unsupported version " + std::to_string(version) + " (this build reads 1)");
  CorpusManifest m;
  m.name = t["name"].value_or(m.name);
  const std::string kind = t["kind"].value_or(std::string("mesh"));
  if (kind == "channels") {
    m.kind = CorpusKind::kChannels;
  } else if (kind != "mesh") {
    throw Error(where + ": 'kind' is '" + kind + "': mesh or channels");
  }
  m.mesh_fps = t["mesh_fps"].value_or(m.mesh_fps);
  if (!(m.mesh_fps > 0.0 && m.mesh_fps <= 1000.0)) throw Error(where + ": 'mesh_fps' must be in (0, 1000]");
  m.audio_rate = static_cast<int>(t["audio_rate"].value_or(std::int64_t{m.audio_rate}));
  if (m.audio_rate < 1000 || m.audio_rate > 384000)
    throw Error(where + ": 'audio_rate' must be in [1000, 384000]");
  m.topology = t["topology"].value_or(m.topology);
  m.units = t["units"].value_or(m.units);
  try {
    m.label_format = ParseLabelFormat(t["label_format"].value_or(std::string("plain")));
  } catch (const Error& e) {
    throw Error(where + ": " + e.what());
  }
  m.inventory = t["inventory"].value_or(m.inventory);
  m.symbol_set = t["symbol_set"].value_or(std::string());
  m.mouth_region = t["mouth_region"].value_or(std::string());
  m.neutral_frame = t["neutral_frame"].value_or(std::string());
  if (m.is_channels()) {
    m.lip_open = t["lip_open"].value_or(m.lip_open);
    m.lip_close = t["lip_close"].value_or(m.lip_close);
    const toml::array* names = t["channels"].as_array();
    if (names == nullptr || names->empty())
      throw Error(where + ": a channels corpus needs 'channels', the list of its weight names");
    std::vector<std::string> list;
    for (const auto& n : *names) {
      if (!n.is_string()) throw Error(where + ": 'channels' must hold names (strings)");
      list.push_back(*n.value<std::string>());
    }
    m.SetChannels(std::move(list), where);
  } else {
    const toml::table* lt = t["landmarks"].as_table();
    if (lt == nullptr) throw Error(where + ": the [landmarks] table is missing");
    std::ostringstream ls;
    ls << *lt;
    m.landmarks = Landmarks::ParseToml(ls.str(), source);
  }
  if (const toml::table* info = t["info"].as_table()) {
    for (const auto& [k, v] : *info) m.info[std::string(k.str())] = v.value_or(std::string());
  }
  if (const toml::array* arr = t["sentence"].as_array()) {
    for (const auto& node : *arr) {
      const toml::table* st = node.as_table();
      if (st == nullptr) throw Error(where + ": [[sentence]] entries must be tables");
      SentenceEntry e;
      e.name = (*st)["name"].value_or(std::string());
      e.audio = (*st)["audio"].value_or(std::string());
      e.labels = (*st)["labels"].value_or(std::string());
      e.frames = (*st)["frames"].value_or(std::string());
      e.tracks = (*st)["tracks"].value_or(std::string());
      e.text = (*st)["text"].value_or(std::string());
      e.voice = (*st)["voice"].value_or(std::string());
      e.fps = (*st)["fps"].value_or(0.0);
      e.times = (*st)["times"].value_or(std::string());
      if (e.name.empty()) throw Error(where + ": a sentence has no name");
      if (!(e.fps >= 0.0 && e.fps <= 1000.0))
        throw Error(where + ": sentence '" + e.name + "': 'fps' must be in (0, 1000]");
      if (const toml::table* tr = (*st)["tracking"].as_table()) {
        for (const auto& [k, v] : *tr) {
          const auto num = v.value<double>();
          if (!num)
            throw Error(where + ": sentence '" + e.name + "': tracking." + std::string(k.str()) +
                        " must be a number");
          e.tracking[std::string(k.str())] = *num;
        }
      }
      for (const auto& other : m.sentences) {
        if (other.name == e.name) throw Error(where + ": sentence '" + e.name + "' is listed twice");
      }
      m.sentences.push_back(std::move(e));
    }
  }
  return m;
}

std::string CorpusManifest::ToToml() const {
  std::string o = "# speechmesh corpus manifest (docs/corpus-format.md)\n";
  o += "format = \"speechmesh-corpus\"\nversion = 1\n";
  o += "name = " + Quote(name) + "\n";
  if (is_channels()) o += "kind = \"channels\"\n";
  o += "mesh_fps = " + Num(mesh_fps) + "\n";
  o += "audio_rate = " + std::to_string(audio_rate) + "\n";
  if (!is_channels()) o += "topology = " + Quote(topology) + "\n";
  o += "units = " + Quote(units) + "\n";
  o += "label_format = " + Quote(std::string(LabelFormatName(label_format))) + "\n";
  o += "inventory = " + Quote(inventory) + "\n";
  if (!symbol_set.empty()) o += "symbol_set = " + Quote(symbol_set) + "\n";
  if (!mouth_region.empty()) o += "mouth_region = " + Quote(mouth_region) + "\n";
  if (!neutral_frame.empty()) o += "neutral_frame = " + Quote(neutral_frame) + "\n";
  if (is_channels()) {
    o += "lip_open = " + Quote(lip_open) + "\nlip_close = " + Quote(lip_close) + "\nchannels = [";
    for (std::size_t i = 0; i < channels.size(); ++i) o += (i ? ", " : "") + Quote(channels[i]);
    o += "]\n";
  } else {
    o += "\n[landmarks]\n" + landmarks.ToToml();
  }
  if (!info.empty()) {
    o += "\n[info]\n";
    for (const auto& [k, v] : info) o += k + " = " + Quote(v) + "\n";
  }
  for (const auto& s : sentences) {
    o += "\n[[sentence]]\nname = " + Quote(s.name) + "\naudio = " + Quote(s.audio) +
         (s.labels.empty() ? std::string() : "\nlabels = " + Quote(s.labels)) +
         "\nframes = " + Quote(s.frames) + "\n";
    if (!s.tracks.empty()) o += "tracks = " + Quote(s.tracks) + "\n";
    if (!s.text.empty()) o += "text = " + Quote(s.text) + "\n";
    if (!s.voice.empty()) o += "voice = " + Quote(s.voice) + "\n";
    if (s.fps > 0.0) o += "fps = " + Num(s.fps) + "\n";
    if (!s.times.empty()) o += "times = " + Quote(s.times) + "\n";
    if (!s.tracking.empty()) {
      o += "[sentence.tracking]\n";
      for (const auto& [k, v] : s.tracking) o += k + " = " + Num(v) + "\n";
    }
  }
  return o;
}

void CorpusManifest::SetChannels(std::vector<std::string> names, const std::string& where) {
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i].empty()) throw Error(where + ": channel " + std::to_string(i) + " has no name");
    for (std::size_t j = 0; j < i; ++j) {
      if (names[j] == names[i]) throw Error(where + ": channel '" + names[i] + "' is listed twice");
    }
  }
  const auto index = [&](const std::string& n, const char* key) {
    const auto it = std::find(names.begin(), names.end(), n);
    if (it == names.end()) {
      throw Error(where + ": the lip channel " + key + " = '" + n +
                  "' is not among the channels (the closure rule needs it)");
    }
    return static_cast<int>(it - names.begin());
  };
  kind = CorpusKind::kChannels;
  landmarks = Landmarks{};
  landmarks.upper_lip = index(lip_open, "lip_open");
  landmarks.lower_lip = index(lip_close, "lip_close");
  if (landmarks.upper_lip == landmarks.lower_lip)
    throw Error(where + ": lip_open and lip_close are the same channel");
  channels = std::move(names);
}

MeshSequence ChannelFramesAsPoints(const FeatureMatrix& weights) {
  MeshSequence seq;
  seq.num_vertices = static_cast<int>(weights.cols());
  seq.frames = FeatureMatrix::Zero(weights.rows(), 3 * weights.cols());
  for (Eigen::Index k = 0; k < weights.cols(); ++k) seq.frames.col(3 * k) = weights.col(k);
  return seq;
}

FeatureMatrix PointsAsChannelFrames(const FeatureMatrix& points) {
  FeatureMatrix w(points.rows(), points.cols() / 3);
  for (Eigen::Index k = 0; k < w.cols(); ++k) w.col(k) = points.col(3 * k);
  return w;
}

Tracks UpsampleSentence(const CorpusSentence& s, const Tracks& params, double to_fps, int out_frames) {
  if (s.frame_times.empty()) return UpsampleCubic(params, s.fps, to_fps, out_frames);
  return UpsampleCubicAt(params, s.frame_times, to_fps, out_frames);
}

std::string CorpusProblem::ToString() const {
  std::string s;
  if (!sentence.empty()) s += "sentence '" + sentence + "': ";
  if (!file.empty() && message.find(file) == std::string::npos) s += file + ": ";
  return s + message;
}

int CorpusReport::total_frames() const {
  int n = 0;
  for (const auto& s : sentences) n += s.frames;
  return n;
}

double CorpusReport::total_seconds() const {
  double n = 0;
  for (const auto& s : sentences) n += s.audio_seconds;
  return n;
}

std::vector<int> ParseIndexList(std::string_view text, const std::string& source) {
  std::vector<int> out;
  std::size_t i = 0;
  while (i < text.size()) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (std::isspace(c) || c == ',' || c == '[' || c == ']') {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j < text.size() && std::isdigit(static_cast<unsigned char>(text[j]))) ++j;
    if (j == i) throw Error("index list '" + source + "': unexpected '" + std::string(1, text[i]) + "'");
    out.push_back(std::stoi(std::string(text.substr(i, j - i))));
    i = j;
  }
  return out;
}

std::vector<std::string> ListFrameFiles(const std::string& path_or_glob) {
  std::vector<std::string> files;
  const bool glob = path_or_glob.find_first_of("*?[") != std::string::npos;
  fs::path dir = glob ? fs::path(path_or_glob).parent_path() : fs::path(path_or_glob);
  if (dir.empty()) dir = ".";
  const std::string pattern = glob ? fs::path(path_or_glob).filename().string() : "";
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw Error("mesh frames '" + path_or_glob + "': no such folder");
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (!e.is_regular_file()) continue;
    const std::string fname = e.path().filename().string();
    if (glob ? fnmatch(pattern.c_str(), fname.c_str(), 0) == 0 : IsMeshFile(e.path())) {
      files.push_back(e.path().string());
    }
  }
  std::sort(files.begin(), files.end(), NaturalLess);
  return files;
}

MeshSequence ReadChannelFrames(const std::string& path, const std::vector<std::string>& channels,
                               const std::string& sentence) {
  NpyArray a;
  try {
    a = ReadNpy(path);
  } catch (const Error& e) {
    throw Error("sentence '" + sentence + "': " + e.what());
  }
  const auto k = static_cast<std::int64_t>(channels.size());
  if (a.shape.size() != 2 || a.shape[1] != k) {
    std::string shape;
    for (auto d : a.shape) shape += (shape.empty() ? "" : ", ") + std::to_string(d);
    throw Error("sentence '" + sentence + "', frames '" + path + "': shape (" + shape + "), the corpus has " +
                std::to_string(k) + " channels: (frames, " + std::to_string(k) + ") expected");
  }
  if (a.shape[0] == 0) throw Error("sentence '" + sentence + "', frames '" + path + "': no frames");
  const FeatureMatrix w = Eigen::Map<const FeatureMatrix>(a.data.data(), a.shape[0], k);
  for (Eigen::Index f = 0; f < w.rows(); ++f) {
    for (Eigen::Index c = 0; c < k; ++c) {
      if (!std::isfinite(w(f, c))) {
        throw Error("sentence '" + sentence + "', frames '" + path + "': frame " + std::to_string(f) +
                    ", channel '" + channels[static_cast<std::size_t>(c)] + "': not a finite number");
      }
    }
  }
  return ChannelFramesAsPoints(w);
}

MeshSequence ReadMeshFrames(const std::string& path, int expected, const std::string& sentence) {
  MeshSequence seq;
  std::string ext = fs::path(path).extension().string();
  if (ext == ".npy") {
    try {
      seq = ReadSequenceNpy(path);
    } catch (const Error& e) {
      throw Error("sentence '" + sentence + "': " + e.what());
    }
    if (expected > 0 && seq.num_vertices != expected) {
      throw Error("sentence '" + sentence + "', frames '" + path + "': " + std::to_string(seq.num_vertices) +
                  " vertices per frame, the topology has " + std::to_string(expected) + " (not registered)");
    }
    for (int f = 0; f < seq.num_frames(); ++f)
      CheckFinite(seq.frames.row(f).data(), seq.num_vertices, sentence, path, f);
    if (seq.num_frames() == 0) throw Error("sentence '" + sentence + "', frames '" + path + "': no frames");
    return seq;
  }
  const auto files = ListFrameFiles(path);
  if (files.empty())
    throw Error("sentence '" + sentence + "', frames '" + path + "': no OBJ, PLY or .vl frames");
  for (std::size_t f = 0; f < files.size(); ++f) {
    Mesh m;
    try {
      m = ReadMesh(files[f]);
    } catch (const Error& e) {
      throw Error("sentence '" + sentence + "': " + e.what());
    }
    if (f == 0) {
      seq.num_vertices = m.num_vertices();
      if (expected > 0 && seq.num_vertices != expected) {
        throw Error("sentence '" + sentence + "', frame '" + files[f] +
                    "': " + std::to_string(seq.num_vertices) + " vertices, the topology has " +
                    std::to_string(expected) + " (not registered)");
      }
      seq.frames.resize(static_cast<Eigen::Index>(files.size()), 3 * seq.num_vertices);
    } else if (m.num_vertices() != seq.num_vertices) {
      throw Error("sentence '" + sentence + "', frame '" + files[f] +
                  "': " + std::to_string(m.num_vertices()) + " vertices, frame 0 has " +
                  std::to_string(seq.num_vertices) + " (not registered)");
    }
    CheckFinite(m.vertices.data(), m.num_vertices(), sentence, files[f], static_cast<int>(f));
    std::memcpy(seq.frames.row(static_cast<Eigen::Index>(f)).data(), m.vertices.data(),
                sizeof(float) * 3 * static_cast<std::size_t>(seq.num_vertices));
  }
  return seq;
}

Corpus Corpus::Open(const std::string& dir) {
  Corpus c;
  c.dir_ = dir;
  const std::string mpath = (fs::path(dir) / kManifestName).string();
  std::error_code ec;
  if (!fs::exists(mpath, ec))
    throw Error("corpus '" + dir + "': no " + kManifestName + " (not a speechmesh corpus)");
  c.manifest_ = CorpusManifest::Parse(ReadFileBytes(mpath, "corpus manifest"), mpath);
  if (c.manifest_.is_channels()) {
    // One point per channel, at rest: a topology without faces.
    c.topology_.vertices = Vertices::Zero(static_cast<Eigen::Index>(c.manifest_.channels.size()), 3);
    return c;
  }
  const std::string topo = c.PathOf(c.manifest_.topology);
  c.topology_ = ReadMesh(topo);
  c.manifest_.landmarks.Validate(c.topology_.num_vertices(), "corpus manifest '" + mpath + "'");
  return c;
}

std::string Corpus::PathOf(const std::string& relative) const { return (fs::path(dir_) / relative).string(); }

std::size_t Corpus::IndexOf(const std::string& name) const {
  for (std::size_t i = 0; i < manifest_.sentences.size(); ++i) {
    if (manifest_.sentences[i].name == name) return i;
  }
  throw Error("corpus '" + dir_ + "': no sentence named '" + name + "'");
}

std::vector<int> Corpus::MouthRegion() const {
  if (manifest_.mouth_region.empty() && manifest_.is_channels()) {
    std::vector<int> mouth;
    for (std::size_t i = 0; i < manifest_.channels.size(); ++i) {
      const std::string n = AsciiLower(manifest_.channels[i]);
      if (n.rfind("jaw", 0) == 0 || n.rfind("mouth", 0) == 0) mouth.push_back(static_cast<int>(i));
    }
    return mouth;
  }
  if (manifest_.mouth_region.empty()) return {};
  const std::string path = PathOf(manifest_.mouth_region);
  auto idx = ParseIndexList(ReadFileBytes(path, "mouth region"), path);
  for (int v : idx) {
    if (v < 0 || v >= num_vertices()) {
      throw Error("mouth region '" + path + "': vertex " + std::to_string(v) + " is out of range for " +
                  std::to_string(num_vertices()) + " vertices");
    }
  }
  return idx;
}

MeshSequence Corpus::LoadFrames(std::size_t i) const {
  const SentenceEntry& e = manifest_.sentences.at(i);
  if (e.frames.empty()) throw Error("sentence '" + e.name + "': no mesh frames recorded");
  if (manifest_.is_channels()) return ReadChannelFrames(PathOf(e.frames), manifest_.channels, e.name);
  return ReadMeshFrames(PathOf(e.frames), num_vertices(), e.name);
}

CorpusSentence Corpus::Load(std::size_t i, const PhonemeInventory& inventory, int audio_rate) const {
  const SentenceEntry& e = manifest_.sentences.at(i);
  CorpusSentence s;
  s.name = e.name;
  if (e.audio.empty()) throw Error("sentence '" + e.name + "': no audio recorded");
  if (e.labels.empty() && !manifest_.is_channels())
    throw Error("sentence '" + e.name + "': no labels recorded");
  s.labelled = !e.labels.empty();
  try {
    AudioReadOptions ao;
    ao.target_rate = audio_rate;
    s.audio = ReadAudioFile(PathOf(e.audio), ao);
    LabelReadOptions lo;
    lo.format = manifest_.label_format;
    lo.symbol_set = manifest_.symbol_set;
    if (s.labelled) s.labels = ReadLabelFile(PathOf(e.labels), inventory, lo);
  } catch (const Error& err) {
    throw Error("sentence '" + e.name + "': " + err.what());
  }
  s.mesh = LoadFrames(i);
  s.fps = e.fps > 0.0 ? e.fps : manifest_.mesh_fps;
  if (!e.times.empty()) s.frame_times = ReadFrameTimes(PathOf(e.times), s.mesh.num_frames(), e.name);
  CheckDurations(e.name, "the mesh frames '" + e.frames + "'", s.mesh.num_frames(), s.fps,
                 "the audio '" + e.audio + "'",
                 static_cast<double>(s.audio.samples.size()) / s.audio.sample_rate);
  return s;
}

CorpusReport Corpus::Check(const PhonemeInventory& inventory) const {
  CorpusReport r;
  r.name = manifest_.name;
  r.channels = manifest_.channels;
  r.vertices = num_vertices();
  r.faces = static_cast<int>(topology_.faces.size());
  r.mesh_fps = manifest_.mesh_fps;
  try {
    MouthRegion();
  } catch (const Error& e) {
    r.problems.push_back({"", manifest_.mouth_region, e.what()});
  }
  if (manifest_.sentences.empty()) r.problems.push_back({"", kManifestName, "the corpus has no sentences"});
  if (manifest_.is_channels()) CheckChannelNames(manifest_.channels, &r.problems);
  for (std::size_t i = 0; i < manifest_.sentences.size(); ++i) {
    const SentenceEntry& e = manifest_.sentences[i];
    SentenceSummary sum;
    sum.name = e.name;
    try {
      const CorpusSentence s = Load(i, inventory);
      if (manifest_.is_channels()) CheckChannelRanges(s, manifest_.channels, e.frames, &r.problems);
      sum.frames = s.mesh.num_frames();
      sum.audio_seconds = static_cast<double>(s.audio.samples.size()) / s.audio.sample_rate;
      sum.labels = static_cast<int>(s.labels.labels.size());
    } catch (const Error& err) {
      r.problems.push_back({e.name, "", err.what()});
    }
    r.sentences.push_back(sum);
  }
  return r;
}

CorpusWriter::CorpusWriter(const std::string& dir, CorpusManifest manifest, const Mesh& topology)
    : dir_(dir), manifest_(std::move(manifest)), num_vertices_(topology.num_vertices()) {
  if (manifest_.is_channels()) throw Error("corpus '" + dir + "': a channels corpus has no topology");
  manifest_.landmarks.Validate(num_vertices_, "corpus '" + dir + "'");
  Create();
  WriteObj((fs::path(dir) / manifest_.topology).string(), topology);
  WriteManifest();
}

CorpusWriter CorpusWriter::Channels(const std::string& dir, CorpusManifest manifest) {
  if (!manifest.is_channels() || manifest.channels.empty())
    throw Error("corpus '" + dir + "': a channels corpus needs its channel names");
  CorpusWriter w;
  w.dir_ = dir;
  w.manifest_ = std::move(manifest);
  w.manifest_.SetChannels(w.manifest_.channels, "corpus '" + dir + "'");
  w.num_vertices_ = static_cast<int>(w.manifest_.channels.size());
  w.Create();
  w.WriteManifest();
  return w;
}

void CorpusWriter::Create() {
  std::error_code ec;
  if (fs::exists(fs::path(dir_) / kManifestName, ec)) {
    throw Error("corpus '" + dir_ + "': already holds a corpus (" + kManifestName + ")");
  }
  fs::create_directories(dir_, ec);
  if (ec) throw Error("corpus '" + dir_ + "': cannot create: " + ec.message());
  manifest_.sentences.clear();
}

CorpusWriter CorpusWriter::Append(const std::string& dir) {
  const Corpus c = Corpus::Open(dir);
  CorpusWriter w;
  w.dir_ = dir;
  w.manifest_ = c.manifest();
  w.num_vertices_ = c.num_vertices();
  return w;
}

void CorpusWriter::WriteManifest() const {
  WriteFileAtomically((fs::path(dir_) / kManifestName).string(), manifest_.ToToml());
}

void CorpusWriter::SetMouthRegion(const std::vector<int>& indices) {
  std::string text;
  for (std::size_t i = 0; i < indices.size(); ++i) {
    if (indices[i] < 0 || indices[i] >= num_vertices_) {
      throw Error("mouth region: vertex " + std::to_string(indices[i]) + " is out of range for " +
                  std::to_string(num_vertices_) + " vertices");
    }
    text += (i ? ", " : "") + std::to_string(indices[i]);
  }
  manifest_.mouth_region = "mouth_region.txt";
  WriteFileAtomically((fs::path(dir_) / manifest_.mouth_region).string(), text + "\n");
  WriteManifest();
}

void CorpusWriter::SetInfo(const std::string& key, const std::string& value) {
  manifest_.info[key] = value;
  WriteManifest();
}

void CorpusWriter::AddSentence(const std::string& name, std::span<const float> audio, int audio_rate,
                               const LabelSequence& labels, const PhonemeInventory& inventory,
                               const MeshSequence& mesh, const std::string& tracks_csv,
                               const std::string& text, const std::string& voice,
                               const SentenceTiming& timing) {
  ValidateName(name);
  for (const auto& s : manifest_.sentences) {
    if (s.name == name) throw Error("corpus '" + dir_ + "': sentence '" + name + "' exists already");
  }
  if (mesh.num_vertices != num_vertices_) {
    throw Error("sentence '" + name + "': " + std::to_string(mesh.num_vertices) +
                " vertices per frame, the topology has " + std::to_string(num_vertices_) +
                " (not registered)");
  }
  if (mesh.num_frames() == 0) throw Error("sentence '" + name + "': no mesh frames");
  for (int f = 0; f < mesh.num_frames(); ++f)
    CheckFinite(mesh.frames.row(f).data(), mesh.num_vertices, name, "input", f);
  const std::vector<float> resampled = Resample(audio, audio_rate, manifest_.audio_rate);
  const double fps = timing.fps > 0.0 ? timing.fps : manifest_.mesh_fps;
  if (!timing.frame_times.empty() && timing.frame_times.size() != static_cast<std::size_t>(mesh.num_frames()))
    throw Error("sentence '" + name + "': " + std::to_string(timing.frame_times.size()) +
                " frame times for " + std::to_string(mesh.num_frames()) + " frames");
  CheckDurations(name, "the mesh frames", mesh.num_frames(), fps, "the audio",
                 static_cast<double>(resampled.size()) / manifest_.audio_rate);
  const fs::path rel = fs::path("sentences") / name;
  std::error_code ec;
  fs::create_directories(fs::path(dir_) / rel, ec);
  if (ec) throw Error("corpus '" + dir_ + "': cannot create '" + rel.string() + "': " + ec.message());
  SentenceEntry e;
  e.name = name;
  e.audio = (rel / "audio.wav").string();
  if (!timing.labelled && !manifest_.is_channels())
    throw Error("sentence '" + name + "': a mesh corpus's sentences need labels");
  if (timing.labelled) e.labels = (rel / "labels.lab").string();
  e.frames = (rel / "frames.npy").string();
  e.text = text;
  e.voice = voice;
  WriteWavFile((fs::path(dir_) / e.audio).string(), resampled, manifest_.audio_rate);
  if (timing.labelled)
    WriteFileAtomically((fs::path(dir_) / e.labels).string(), FormatPlainLabels(labels, inventory));
  if (manifest_.is_channels()) {
    const FeatureMatrix w = PointsAsChannelFrames(mesh.frames);
    const std::int64_t shape[] = {w.rows(), w.cols()};
    WriteNpy((fs::path(dir_) / e.frames).string(), shape, {w.data(), static_cast<std::size_t>(w.size())});
  } else {
    WriteSequenceNpy((fs::path(dir_) / e.frames).string(), mesh);
  }
  if (timing.fps > 0.0 && std::abs(timing.fps - manifest_.mesh_fps) > 1e-9) e.fps = timing.fps;
  if (!timing.frame_times.empty()) {
    e.times = (rel / "times.npy").string();
    const std::vector<float> t(timing.frame_times.begin(), timing.frame_times.end());
    const std::int64_t shape[] = {static_cast<std::int64_t>(t.size())};
    WriteNpy((fs::path(dir_) / e.times).string(), shape, t);
  }
  e.tracking = timing.tracking;
  if (!tracks_csv.empty()) {
    e.tracks = (rel / "tracks.csv").string();
    WriteFileAtomically((fs::path(dir_) / e.tracks).string(), tracks_csv);
  }
  manifest_.label_format = LabelFormat::kPlain;
  manifest_.sentences.push_back(std::move(e));
  WriteManifest();
}

}  // namespace speechmesh
