#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>

#include "core/base/error.h"
#include "core/face/corpus.h"
#include "demo/corpus_synth.h"
#include "importers/biwi.h"
#include "importers/livelink.h"
#include "importers/take.h"
#include "platform/config_paths.h"
#include "tools/cli/commands.h"

namespace speechmesh::cli {
namespace {

struct InfoOptions {
  std::string dir;
};

void RunInfo(const InfoOptions& o) {
  const Corpus c = Corpus::Open(o.dir);
  const CorpusReport r = c.Check(LoadInventory());
  const auto& m = c.manifest();
  std::printf("corpus '%s' (%s)\n", m.name.c_str(), o.dir.c_str());
  std::printf("  sentences: %zu, frames: %d at %.4g fps, audio: %.2f s at %d Hz\n", r.sentences.size(),
              r.total_frames(), m.mesh_fps, r.total_seconds(), m.audio_rate);
  if (m.is_channels()) {
    std::printf("  channels: %zu (lips: %s - %s):", m.channels.size(), m.lip_open.c_str(),
                m.lip_close.c_str());
    for (const auto& n : m.channels) std::printf(" %s", n.c_str());
    std::printf("\n");
  } else {
    std::printf("  mesh: %d vertices, %d triangles (%s), units %s\n", r.vertices, r.faces, m.topology.c_str(),
                m.units.c_str());
    std::printf("  landmarks: upper_lip %d, lower_lip %d, mouth_left %d, mouth_right %d, chin %d",
                m.landmarks.upper_lip, m.landmarks.lower_lip, m.landmarks.mouth_left, m.landmarks.mouth_right,
                m.landmarks.chin);
    for (const auto& [k, v] : m.landmarks.extra) std::printf(", %s %d", k.c_str(), v);
    std::printf("\n");
    std::printf("  mouth region: %s\n", m.mouth_region.empty() ? "none" : m.mouth_region.c_str());
  }
  // Voices (speakers), in order of first appearance, with their sentence counts.
  std::vector<std::pair<std::string, int>> voices;
  for (const auto& e : m.sentences) {
    const std::string v = e.voice.empty() ? "(not recorded)" : e.voice;
    auto it = std::find_if(voices.begin(), voices.end(), [&](const auto& p) { return p.first == v; });
    if (it == voices.end()) {
      voices.emplace_back(v, 1);
    } else {
      ++it->second;
    }
  }
  std::printf("  voices: %zu:", voices.size());
  for (const auto& [v, n] : voices) std::printf(" %s (%d)", v.c_str(), n);
  std::printf("\n");
  for (std::size_t i = 0; i < r.sentences.size(); ++i) {
    const auto& s = r.sentences[i];
    const std::string voice = i < m.sentences.size() ? m.sentences[i].voice : "";
    std::printf("  %-24s %5d frames %7.2f s %4d labels  %s\n", s.name.c_str(), s.frames, s.audio_seconds,
                s.labels, voice.c_str());
  }
  if (r.problems.empty()) {
    std::printf("problems: none\n");
    return;
  }
  std::printf("problems: %zu\n", r.problems.size());
  for (const auto& p : r.problems) std::printf("  %s\n", p.ToString().c_str());
  throw Error("corpus '" + o.dir + "': " + std::to_string(r.problems.size()) + " problem(s) found");
}

struct ImportOptions {
  std::string corpus, name, frames, audio, labels, topology, landmarks, label_format = "auto", symbol_set;
  std::string voice;
  double fps = 25.0;
  int audio_rate = 16000;
  bool lenient = false;
};

void RunImport(const ImportOptions& o) {
  const PhonemeInventory inventory = LoadInventory();
  std::error_code ec;
  const bool exists = std::filesystem::exists(std::filesystem::path(o.corpus) / kManifestName, ec);
  std::string first_frame;
  if (!exists) {
    // A new corpus: its topology is the given mesh, or the first frame.
    const auto files = std::filesystem::path(o.frames).extension() == ".npy" ? std::vector<std::string>{}
                                                                             : ListFrameFiles(o.frames);
    if (o.topology.empty() && files.empty()) throw Error("corpus import: a new corpus needs --topology");
    if (o.landmarks.empty()) throw Error("corpus import: a new corpus needs --landmarks FILE (TOML)");
    const std::string topo = o.topology.empty() ? files.front() : o.topology;
    Mesh t = ReadMesh(topo);
    if (t.faces.empty() && !o.topology.empty())
      throw Error("corpus import: topology '" + topo + "' has no faces");
    CorpusManifest m;
    m.name = std::filesystem::path(o.corpus).filename().string();
    m.mesh_fps = o.fps;
    m.audio_rate = o.audio_rate;
    m.inventory = inventory.name();
    m.landmarks = Landmarks::ParseToml(ReadFileBytes(o.landmarks, "landmarks"), o.landmarks);
    m.info["source"] = "speechmesh corpus import";
    CorpusWriter w(o.corpus, m, t);
  }
  CorpusWriter w = CorpusWriter::Append(o.corpus);
  if (w.manifest().is_channels()) {
    throw Error("corpus import: '" + o.corpus +
                "' is a channels corpus (blendshape weights): its takes come in by import-livelink");
  }
  const int n = Corpus::Open(o.corpus).num_vertices();
  const std::string name = o.name.empty() ? std::filesystem::path(o.audio).stem().string() : o.name;
  const MeshSequence mesh = ReadMeshFrames(o.frames, n, name);
  const Take take = ReadTake({o.audio, o.labels, o.label_format, o.symbol_set, o.lenient}, inventory);
  const Audio& audio = take.audio;
  const LabelSequence& labels = take.labels;
  for (const auto& warn : labels.warnings) std::cerr << "warning: " << warn << "\n";
  w.AddSentence(name, audio.samples, audio.sample_rate, labels, inventory, mesh, "", "", o.voice);
  std::printf("corpus import: added '%s' to %s: %d frames of %d vertices, %.2f s of audio, %zu labels\n",
              name.c_str(), o.corpus.c_str(), mesh.num_frames(), mesh.num_vertices,
              static_cast<double>(audio.samples.size()) / audio.sample_rate, labels.labels.size());
}

}  // namespace

Runner AddCorpusCommand(CLI::App& app) {
  CLI::App* corpus =
      app.add_subcommand("corpus", "Build and inspect corpora (mesh sequences with audio and labels)");
  corpus->require_subcommand(1);

  auto info = std::make_shared<InfoOptions>();
  CLI::App* ci =
      corpus->add_subcommand("info", "Summarise a corpus and list every problem found (exit 1 if any)");
  ci->add_option("dir", info->dir, "Corpus directory")->required();

  auto imp = std::make_shared<ImportOptions>();
  CLI::App* cm = corpus->add_subcommand(
      "import", "Add a sentence from OBJ/PLY/.vl frames (or a .npy), audio and labels");
  cm->add_option("--corpus", imp->corpus, "Corpus directory (created if it does not exist)")->required();
  cm->add_option("--frames", imp->frames,
                 "Folder or glob of frames (e.g. 'cap/*.obj'), or a (frames, N, 3) .npy")
      ->required();
  cm->add_option("--audio", imp->audio, "The sentence's audio (WAV, FLAC, OGG)")->required();
  cm->add_option("--labels", imp->labels, "The sentence's phoneme labels (any supported format)")->required();
  cm->add_option("--name", imp->name, "Sentence name (default: the audio file's stem)");
  cm->add_option("--fps", imp->fps, "Mesh frame rate of a new corpus")->capture_default_str();
  cm->add_option("--audio-rate", imp->audio_rate, "Audio sample rate of a new corpus")->capture_default_str();
  cm->add_option("--topology", imp->topology,
                 "Mesh with the faces, for a new corpus (default: the first frame)");
  cm->add_option("--landmarks", imp->landmarks,
                 "TOML landmarks (upper_lip, lower_lip, mouth_left, mouth_right, chin)");
  cm->add_option("--label-format", imp->label_format, "auto, htk, plain, textgrid or json")
      ->capture_default_str();
  cm->add_option("--symbol-set", imp->symbol_set, "Symbol set of the labels (default: detected)");
  cm->add_flag("--lenient", imp->lenient, "Map unknown phoneme symbols to silence, with a warning");
  cm->add_option("--voice", imp->voice, "Who speaks it (a speaker's name), for `eval --test-voices`");

  auto biwi = std::make_shared<BiwiImportOptions>();
  auto emotional_flag = std::make_shared<bool>(false);
  auto neutral_flag = std::make_shared<bool>(false);
  CLI::App* cb =
      corpus->add_subcommand("import-biwi", "Convert one subject of the Biwi 3D Audiovisual Corpus");
  cb->add_option("--root", biwi->root, "Biwi root (faces/, rigid_scans/, audio/)")->required();
  cb->add_option("--subject", biwi->subject, "Subject, F1..F8 or M1..M6")->required();
  cb->add_option("--out", biwi->out, "Output corpus directory")->required();
  cb->add_flag("--neutral", *neutral_flag, "Neutral sequences 01..40 (the default)");
  cb->add_flag("--emotional", *emotional_flag, "Emotional sequences e01..e40");
  cb->add_option("--labels", biwi->labels_dir,
                 "Folder of <subject>_<seq>.<lab|TextGrid|txt|json> (default ROOT/phonemes)");
  cb->add_option("--landmarks", biwi->landmarks, "TOML landmarks (default: estimated from the mouth region)");
  cb->add_option("--mouth-region", biwi->mouth_region,
                 "Mouth-region vertex list, recorded for lip vertex error");
  cb->add_option("--sequences", biwi->sequences, "Only these sequences (e.g. 01 02 e05)");
  cb->add_option("--audio-rate", biwi->audio_rate, "Audio sample rate of the corpus")->capture_default_str();

  auto ll = std::make_shared<LiveLinkImportOptions>();
  CLI::App* cl = corpus->add_subcommand(
      "import-livelink",
      "Add a Live Link Face take (its CSV of ARKit blendshape weights, its audio, its phoneme labels) to a "
      "channels corpus, created at the take's frame rate if it does not exist");
  cl->add_option("--corpus", ll->corpus, "Corpus directory")->required();
  cl->add_option("--csv", ll->csv, "The take's CSV (Timecode,BlendShapeCount,EyeBlinkLeft,...)")->required();
  cl->add_option("--audio", ll->audio, "The take's audio (WAV, FLAC, OGG; e.g. extracted from its .mov)")
      ->required();
  cl->add_option("--labels", ll->labels, "The take's phoneme labels (any supported format)")->required();
  cl->add_option("--name", ll->name, "Sentence name (default: the CSV's stem)");
  cl->add_option("--fps", ll->fps, "The take's frame rate (default: inferred from its timecodes)");
  cl->add_flag("--rotations", ll->rotations,
               "Keep the head and eye rotations (HeadYaw, ..., RightEyeRoll) as channels (default: dropped)");
  cl->add_option("--label-format", ll->label_format, "auto, htk, plain, textgrid or json")
      ->capture_default_str();
  cl->add_option("--symbol-set", ll->symbol_set, "Symbol set of the labels (default: detected)");
  cl->add_option("--voice", ll->voice, "Who speaks it, for `eval --test-voices`");
  cl->add_flag("--lenient", ll->lenient, "Skip unknown phonemes in the labels with a warning");
  cl->add_option("--audio-rate", ll->audio_rate, "Audio sample rate of a new corpus")->capture_default_str();

  auto syn = std::make_shared<DemoCorpusOptions>();
  CLI::App* cs =
      corpus->add_subcommand("synth", "Generate the demo corpus: TTS speech, a face, a rig and a capture");
  cs->add_option("--out", syn->out, "Output corpus directory")->required();
  cs->add_option("--sentences", syn->sentences, "Number of sentences")->capture_default_str();
  cs->add_option("--seed", syn->seed, "Seed (the same seed gives the same bytes)")->capture_default_str();
  cs->add_option("--voice", syn->voice, "The one voice: espeak-ng's name, or engine:voice (flite:slt)")
      ->capture_default_str();
  cs->add_option(
      "--voices", syn->voices,
      "Speak every sentence with each voice of this comma-separated list (espeak:en-us, "
      "espeak:en-us+f3, espeak:en+m3 (British), flite:slt, flite:rms, flite:awb, flite:kal16, flite:kal); "
      "names then carry the voice (s001-flite-slt)");
  cs->add_option("--mesh", syn->mesh, "An OBJ face to animate instead of the procedural head");
  cs->add_option("--landmarks", syn->landmarks, "TOML landmarks of --mesh");
  cs->add_option("--text", syn->text_file, "Sentences, one per line (default: config/harvard-sentences.txt)");
  cs->add_option("--noise", syn->noise, "Per-vertex capture noise, share of the mouth width")
      ->capture_default_str();
  cs->add_option("--smoothing-ms", syn->smoothing_ms, "Capture's temporal smoothing (sigma, ms)")
      ->capture_default_str();
  cs->add_option("--channels", syn->channels,
                 "arkit: a channels corpus of the rig's ARKit blendshape weights (demo/arkit_rig.h) instead "
                 "of meshes; --noise is then weight noise")
      ->check(CLI::IsMember({"arkit"}));

  return [=] {
    if (ci->parsed()) RunInfo(*info);
    if (cm->parsed()) RunImport(*imp);
    if (cl->parsed()) {
      const LiveLinkImportResult r = ImportLiveLinkTake(*ll);
      for (const auto& w : r.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
      std::printf(
          "corpus import-livelink: added '%s' to %s: %d frames of %d channels at %.4g fps (%d dropped frames "
          "interpolated, %d held to the audio's end, %d past it cut)\n",
          r.name.c_str(), ll->corpus.c_str(), r.frames, r.channels, r.fps, r.filled, r.padded, r.trimmed);
    }
    if (cb->parsed()) {
      BiwiImportOptions o = *biwi;
      o.emotional = *emotional_flag;
      o.neutral = *neutral_flag || !*emotional_flag;
      const BiwiImportResult r =
          ImportBiwi(o, [](const std::string& line) { std::printf("%s\n", line.c_str()); });
      for (const auto& w : r.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
      for (const auto& e : r.errors) std::fprintf(stderr, "error: %s\n", e.c_str());
      std::printf("corpus import-biwi: %d sequence(s) imported into %s\n", r.imported, o.out.c_str());
      if (!r.errors.empty())
        throw Error("corpus import-biwi: " + std::to_string(r.errors.size()) + " sequence(s) failed");
    }
    if (cs->parsed()) {
      const DemoCorpusSummary s = SynthesizeDemoCorpus(*syn, [](const std::string& line) {
        std::printf("%s\n", line.c_str());
        std::fflush(stdout);
      });
      std::printf("corpus synth: wrote %d sentences in %d voice(s) (%.1f s, %d frames of %d %s) to %s\n",
                  s.sentences, s.voices, s.seconds, s.frames, s.vertices,
                  syn->channels.empty() ? "vertices" : "ARKit channels", syn->out.c_str());
    }
  };
}

}  // namespace speechmesh::cli
