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

void ValidateName(const std::string& name) {
  if (name.empty() || name.find('/') != std::string::npos || name == "." || name == ".." ||
      name.find('\\') != std::string::npos) {
    throw Error("sentence name '" + name + "' must be non-empty and hold no path separators");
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

void Landmarks::Validate(int num_vertices, const std::string& where) const {
  const std::pair<const char*, int> required[] = {{"upper_lip", upper_lip},
                                                  {"lower_lip", lower_lip},
                                                  {"mouth_left", mouth_left},
                                                  {"mouth_right", mouth_right},
                                                  {"chin", chin}};
  for (const auto& [name, v] : required) {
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
  const toml::table* lt = t["landmarks"].as_table();
  if (lt == nullptr) throw Error(where + ": the [landmarks] table is missing");
  std::ostringstream ls;
  ls << *lt;
  m.landmarks = Landmarks::ParseToml(ls.str(), source);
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
      if (e.name.empty()) throw Error(where + ": a sentence has no name");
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
  o += "mesh_fps = " + Num(mesh_fps) + "\n";
  o += "audio_rate = " + std::to_string(audio_rate) + "\n";
  o += "topology = " + Quote(topology) + "\n";
  o += "units = " + Quote(units) + "\n";
  o += "label_format = " + Quote(std::string(LabelFormatName(label_format))) + "\n";
  o += "inventory = " + Quote(inventory) + "\n";
  if (!symbol_set.empty()) o += "symbol_set = " + Quote(symbol_set) + "\n";
  if (!mouth_region.empty()) o += "mouth_region = " + Quote(mouth_region) + "\n";
  if (!neutral_frame.empty()) o += "neutral_frame = " + Quote(neutral_frame) + "\n";
  o += "\n[landmarks]\n" + landmarks.ToToml();
  if (!info.empty()) {
    o += "\n[info]\n";
    for (const auto& [k, v] : info) o += k + " = " + Quote(v) + "\n";
  }
  for (const auto& s : sentences) {
    o += "\n[[sentence]]\nname = " + Quote(s.name) + "\naudio = " + Quote(s.audio) +
         "\nlabels = " + Quote(s.labels) + "\nframes = " + Quote(s.frames) + "\n";
    if (!s.tracks.empty()) o += "tracks = " + Quote(s.tracks) + "\n";
    if (!s.text.empty()) o += "text = " + Quote(s.text) + "\n";
    if (!s.voice.empty()) o += "voice = " + Quote(s.voice) + "\n";
  }
  return o;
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
  return ReadMeshFrames(PathOf(e.frames), num_vertices(), e.name);
}

CorpusSentence Corpus::Load(std::size_t i, const PhonemeInventory& inventory, int audio_rate) const {
  const SentenceEntry& e = manifest_.sentences.at(i);
  CorpusSentence s;
  s.name = e.name;
  if (e.audio.empty()) throw Error("sentence '" + e.name + "': no audio recorded");
  if (e.labels.empty()) throw Error("sentence '" + e.name + "': no labels recorded");
  try {
    AudioReadOptions ao;
    ao.target_rate = audio_rate;
    s.audio = ReadAudioFile(PathOf(e.audio), ao);
    LabelReadOptions lo;
    lo.format = manifest_.label_format;
    lo.symbol_set = manifest_.symbol_set;
    s.labels = ReadLabelFile(PathOf(e.labels), inventory, lo);
  } catch (const Error& err) {
    throw Error("sentence '" + e.name + "': " + err.what());
  }
  s.mesh = LoadFrames(i);
  CheckDurations(e.name, "the mesh frames '" + e.frames + "'", s.mesh.num_frames(), manifest_.mesh_fps,
                 "the audio '" + e.audio + "'",
                 static_cast<double>(s.audio.samples.size()) / s.audio.sample_rate);
  return s;
}

CorpusReport Corpus::Check(const PhonemeInventory& inventory) const {
  CorpusReport r;
  r.name = manifest_.name;
  r.vertices = num_vertices();
  r.faces = static_cast<int>(topology_.faces.size());
  r.mesh_fps = manifest_.mesh_fps;
  try {
    MouthRegion();
  } catch (const Error& e) {
    r.problems.push_back({"", manifest_.mouth_region, e.what()});
  }
  if (manifest_.sentences.empty()) r.problems.push_back({"", kManifestName, "the corpus has no sentences"});
  for (std::size_t i = 0; i < manifest_.sentences.size(); ++i) {
    const SentenceEntry& e = manifest_.sentences[i];
    SentenceSummary sum;
    sum.name = e.name;
    try {
      const CorpusSentence s = Load(i, inventory);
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
  std::error_code ec;
  if (fs::exists(fs::path(dir) / kManifestName, ec)) {
    throw Error("corpus '" + dir + "': already holds a corpus (" + kManifestName + ")");
  }
  fs::create_directories(dir, ec);
  if (ec) throw Error("corpus '" + dir + "': cannot create: " + ec.message());
  manifest_.landmarks.Validate(num_vertices_, "corpus '" + dir + "'");
  manifest_.sentences.clear();
  WriteObj((fs::path(dir) / manifest_.topology).string(), topology);
  WriteManifest();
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
                               const std::string& text, const std::string& voice) {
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
  CheckDurations(name, "the mesh frames", mesh.num_frames(), manifest_.mesh_fps, "the audio",
                 static_cast<double>(resampled.size()) / manifest_.audio_rate);
  const fs::path rel = fs::path("sentences") / name;
  std::error_code ec;
  fs::create_directories(fs::path(dir_) / rel, ec);
  if (ec) throw Error("corpus '" + dir_ + "': cannot create '" + rel.string() + "': " + ec.message());
  SentenceEntry e;
  e.name = name;
  e.audio = (rel / "audio.wav").string();
  e.labels = (rel / "labels.lab").string();
  e.frames = (rel / "frames.npy").string();
  e.text = text;
  e.voice = voice;
  WriteWavFile((fs::path(dir_) / e.audio).string(), resampled, manifest_.audio_rate);
  WriteFileAtomically((fs::path(dir_) / e.labels).string(), FormatPlainLabels(labels, inventory));
  WriteSequenceNpy((fs::path(dir_) / e.frames).string(), mesh);
  if (!tracks_csv.empty()) {
    e.tracks = (rel / "tracks.csv").string();
    WriteFileAtomically((fs::path(dir_) / e.tracks).string(), tracks_csv);
  }
  manifest_.label_format = LabelFormat::kPlain;
  manifest_.sentences.push_back(std::move(e));
  WriteManifest();
}

}  // namespace speechmesh
