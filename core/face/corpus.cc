#include "core/face/corpus.h"

#include <fnmatch.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "core/base/error.h"
#include "core/face/corpus_checks.h"
#include "core/face/mouth_channels.h"

namespace speechmesh {
namespace fs = std::filesystem;

namespace corpus_checks {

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
}  // namespace corpus_checks

namespace {

using corpus_checks::CheckDurations;
using corpus_checks::CheckFinite;

bool IsMeshFile(const fs::path& p) {
  const std::string ext = AsciiLower(p.extension().string());
  return ext == ".obj" || ext == ".ply" || ext == ".vl";
}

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

}  // namespace speechmesh
