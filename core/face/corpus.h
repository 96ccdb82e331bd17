// speechmesh's corpus format (docs/corpus-format.md): a directory with a TOML manifest (corpus.toml) and one
// folder per sentence holding its audio, its phoneme labels and its mesh frames (one .npy array, or a folder
// of OBJ / PLY / .vl frames), plus optional true articulator tracks.
//
// A corpus is of one of two kinds. A mesh corpus holds registered meshes. A channels corpus holds named
// blendshape weights per frame (ARKit's jawOpen, mouthClose, ...; a Live Link Face take), stored as a
// (frames, channels) .npy. Inside speechmesh a channels frame is held as a mesh of one point per channel,
// the channel's weight its x (y = z = 0): the PCA face model, the low-pass and the evaluation then treat
// both kinds alike, and the "lips" whose distance the closure rule drives to closed are the lip_open and
// lip_close channels (|jawOpen - mouthClose|, how far ARKit's lips are apart).
//
// Reading allocates and blocks on file I/O; every error names the sentence and the file. CorpusWriter writes
// each file atomically and rewrites the manifest atomically after each sentence, so an interrupted build
// leaves a valid corpus of the sentences completed. Not thread-safe.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/face/mesh.h"
#include "core/face/visual.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

// Vertex indices of the face's landmarks. The five named ones are required; `extra` may hold more
// (nose_tip, forehead, left_eye, right_eye, ...).
struct Landmarks {
  int upper_lip = -1;    // upper lip centre (inner contour where there is one)
  int lower_lip = -1;    // lower lip centre
  int mouth_left = -1;   // mouth corner at smaller x
  int mouth_right = -1;  // mouth corner at larger x
  int chin = -1;
  std::map<std::string, int> extra;

  // Parses "[landmarks]"-style TOML (a table, or the whole document); `source` names it in errors.
  static Landmarks ParseToml(std::string_view text, const std::string& source);
  std::string ToToml() const;  // key = value lines
  // Throws speechmesh::Error naming the landmark when one is missing or outside [0, num_vertices).
  // `lips_only`: only upper_lip and lower_lip are required (a channels corpus's two lip channels).
  void Validate(int num_vertices, const std::string& where, bool lips_only = false) const;
  std::optional<int> Find(const std::string& name) const;
};

struct SentenceEntry {
  std::string name;
  std::string audio;   // paths relative to the corpus directory
  std::string labels;  // empty: none (a channels corpus's sentence may have none: then only c models train)
  std::string frames;  // a .npy file or a folder of frames
  std::string tracks;  // optional CSV of true articulator tracks
  std::string text;    // optional transcript
  std::string voice;   // optional: who speaks it (a speaker, or a TTS voice such as "flite:slt")
  double fps = 0.0;    // its own frame rate; 0: the manifest's mesh_fps
  std::string times;   // optional (frames,) .npy of frame times in seconds, for a variable-rate take
  std::map<std::string, double> tracking;  // optional: how a video take was tracked ([sentence.tracking])
};

enum class CorpusKind { kMesh, kChannels };

struct CorpusManifest {
  std::string name = "corpus";
  CorpusKind kind = CorpusKind::kMesh;
  // A channels corpus: the weight names, in the frames' column order, and the two whose difference is how
  // far the lips are apart (its landmarks' upper_lip and lower_lip are their indices).
  std::vector<std::string> channels;
  std::string lip_open = "jawOpen";
  std::string lip_close = "mouthClose";
  double mesh_fps = 25.0;
  int audio_rate = 16000;
  std::string topology = "topology.obj";  // faces and the reference (neutral) vertices
  std::string units = "cm";
  LabelFormat label_format = LabelFormat::kPlain;
  std::string inventory = "arpabet39";  // name of the inventory the labels map into
  std::string symbol_set;               // empty: detected per file
  std::string mouth_region;             // optional file of 0-based vertex indices (lip vertex error)
  std::string neutral_frame;            // optional: a mesh file of the neutral face
  Landmarks landmarks;
  std::map<std::string, std::string> info;  // free-form provenance (generator, seed, source)
  std::vector<SentenceEntry> sentences;

  static CorpusManifest Parse(std::string_view text, const std::string& source);
  std::string ToToml() const;
  bool is_channels() const { return kind == CorpusKind::kChannels; }
  // For a channels manifest: sets `channels` and the landmarks from lip_open / lip_close. Throws Error
  // naming `where` when a name is empty or repeated, or a lip channel is not among them.
  void SetChannels(std::vector<std::string> names, const std::string& where);
};

// A channels frame as the points speechmesh holds (channel k is point k's x) and back.
MeshSequence ChannelFramesAsPoints(const FeatureMatrix& weights);  // frames x K -> frames x 3K
FeatureMatrix PointsAsChannelFrames(const FeatureMatrix& points);  // frames x 3K -> frames x K

inline constexpr const char* kManifestName = "corpus.toml";

struct CorpusProblem {
  std::string sentence;  // empty for corpus-wide problems
  std::string file;
  std::string message;
  std::string ToString() const;
};

struct SentenceSummary {
  std::string name;
  int frames = 0;
  double audio_seconds = 0.0;
  int labels = 0;
};

struct CorpusReport {
  std::string name;
  std::vector<std::string> channels;  // a channels corpus's
  int vertices = 0;
  int faces = 0;
  double mesh_fps = 0.0;
  std::vector<SentenceSummary> sentences;
  std::vector<CorpusProblem> problems;
  int total_frames() const;
  double total_seconds() const;
};

// A sentence loaded for training or evaluation.
struct CorpusSentence {
  std::string name;
  Audio audio;
  LabelSequence labels;
  MeshSequence mesh;
  double fps = 25.0;                // the frames' rate: the sentence's own, or the corpus's
  std::vector<double> frame_times;  // seconds from the audio's start; empty: frame k is at k / fps
  bool labelled = true;             // false: a channels corpus's sentence without labels (`labels` empty)
};

// A sentence's parameter tracks (one row per mesh frame) at to_fps: UpsampleCubic from its fps, or
// UpsampleCubicAt through its frame times.
Tracks UpsampleSentence(const CorpusSentence& s, const Tracks& params, double to_fps, int out_frames);

// Timing of a sentence written by CorpusWriter beyond the corpus's own frame rate.
struct SentenceTiming {
  double fps = 0.0;                 // 0: the manifest's mesh_fps
  std::vector<double> frame_times;  // empty: uniform at fps
  std::map<std::string, double> tracking;
  bool labelled = true;  // false (a channels corpus only): no labels file; `labels` is ignored
};

class Corpus {
 public:
  // Reads the manifest and the topology. Throws speechmesh::Error naming the file.
  static Corpus Open(const std::string& dir);

  const std::string& dir() const { return dir_; }
  const CorpusManifest& manifest() const { return manifest_; }
  const Mesh& topology() const { return topology_; }
  int num_vertices() const { return topology_.num_vertices(); }
  std::size_t size() const { return manifest_.sentences.size(); }
  // Index of the sentence called `name`; throws if absent.
  std::size_t IndexOf(const std::string& name) const;
  std::string PathOf(const std::string& relative) const;

  // Loads a sentence; throws speechmesh::Error naming the sentence and the file at the first problem.
  CorpusSentence Load(std::size_t i, const PhonemeInventory& inventory, int audio_rate = 0) const;
  MeshSequence LoadFrames(std::size_t i) const;
  // Empty when none is recorded; a channels corpus without one: its jaw* and mouth* channels.
  std::vector<int> MouthRegion() const;

  // Checks every sentence and collects every problem instead of stopping at the first.
  CorpusReport Check(const PhonemeInventory& inventory) const;

 private:
  std::string dir_;
  CorpusManifest manifest_;
  Mesh topology_;
};

// Builds a corpus directory. The manifest is rewritten after every sentence.
class CorpusWriter {
 public:
  // Creates `dir` (which must not hold a corpus yet unless `append`), writes the topology.
  CorpusWriter(const std::string& dir, CorpusManifest manifest, const Mesh& topology);
  // A channels corpus (manifest.channels set by SetChannels): no topology.
  static CorpusWriter Channels(const std::string& dir, CorpusManifest manifest);
  // Opens an existing corpus to add sentences.
  static CorpusWriter Append(const std::string& dir);

  // Writes sentences/<name>/{audio.wav, labels.lab, frames.npy[, tracks.csv]} and records it. A channels
  // corpus's `mesh` is its weights as points (ChannelFramesAsPoints); its frames.npy is (frames, K).
  void AddSentence(const std::string& name, std::span<const float> audio, int audio_rate,
                   const LabelSequence& labels, const PhonemeInventory& inventory, const MeshSequence& mesh,
                   const std::string& tracks_csv = "", const std::string& text = "",
                   const std::string& voice = "", const SentenceTiming& timing = {});
  void SetMouthRegion(const std::vector<int>& indices);
  void SetInfo(const std::string& key, const std::string& value);
  const CorpusManifest& manifest() const { return manifest_; }

 private:
  CorpusWriter() = default;
  void Create();
  void WriteManifest() const;
  std::string dir_;
  CorpusManifest manifest_;
  int num_vertices_ = 0;
};

// Reads a mesh sequence from a .npy file or a folder (or glob pattern "dir/*.obj") of OBJ/PLY/.vl frames,
// sorted in natural order (frame2 before frame10). Every frame must have `expected_vertices` (if > 0).
// A channels corpus's frames: a (frames, channels.size()) .npy, every value finite, as points.
MeshSequence ReadChannelFrames(const std::string& path, const std::vector<std::string>& channels,
                               const std::string& sentence);
MeshSequence ReadMeshFrames(const std::string& path_or_glob, int expected_vertices,
                            const std::string& sentence);
// The files a folder or glob names, in natural order.
std::vector<std::string> ListFrameFiles(const std::string& path_or_glob);
// Reads "a, b, c" or whitespace-separated 0-based vertex indices.
std::vector<int> ParseIndexList(std::string_view text, const std::string& source);
// Natural order: digit runs compare as numbers.
bool NaturalLess(const std::string& a, const std::string& b);

}  // namespace speechmesh
