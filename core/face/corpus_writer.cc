// Writing corpora: a new one, or sentences appended to one that exists.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/face/corpus.h"
#include "core/face/corpus_checks.h"

namespace speechmesh {
namespace fs = std::filesystem;
namespace {

using corpus_checks::CheckDurations;
using corpus_checks::CheckFinite;

void ValidateName(const std::string& name) {
  if (name.empty() || name.find('/') != std::string::npos || name == "." || name == ".." ||
      name.find('\\') != std::string::npos) {
    throw Error("sentence name '" + name + "' must be non-empty and hold no path separators");
  }
}

}  // namespace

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
