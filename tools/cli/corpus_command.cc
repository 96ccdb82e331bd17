#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>

#include "core/base/error.h"
#include "core/face/corpus.h"
#include "demo/corpus_synth.h"
#include "importers/biwi.h"
#include "importers/channel_take.h"
#include "importers/face_tracker.h"
#include "importers/livelink.h"
#include "importers/take.h"
#include "importers/video_take.h"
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
  for (const auto& e : m.sentences) {
    if (e.fps > 0.0 || !e.times.empty())
      std::printf("  sentence '%s' is at %.4g fps%s\n", e.name.c_str(), e.fps > 0.0 ? e.fps : m.mesh_fps,
                  e.times.empty() ? "" : " (variable: frame times stored)");
  }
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
  const bool landmark = m.info.count("layout") && m.info.at("layout") == kLandmarkLayout;
  const PhonemeInventory inventory = LoadInventory();
  for (std::size_t i = 0; i < r.sentences.size(); ++i) {
    const auto& s = r.sentences[i];
    const std::string voice = i < m.sentences.size() ? m.sentences[i].voice : "";
    std::printf("  %-24s %5d frames %7.2f s %4d labels  %s\n", s.name.c_str(), s.frames, s.audio_seconds,
                s.labels, voice.c_str());
    if (!landmark || i >= m.sentences.size()) continue;
    const auto& e = m.sentences[i];
    const auto get = [&](const char* k) {
      const auto it = e.tracking.find(k);
      return it == e.tracking.end() ? std::nan("") : it->second;
    };
    // The jitter in silence and the speech level, measured on what is stored.
    double jitter = std::nan(""), level = std::nan("");
    try {
      const CorpusSentence cs = c.Load(i, inventory);
      std::vector<bool> silent(static_cast<std::size_t>(cs.mesh.num_frames()));
      for (int f = 0; f < cs.mesh.num_frames(); ++f) {
        const double t = cs.frame_times.empty() ? f / cs.fps : cs.frame_times[static_cast<std::size_t>(f)];
        silent[static_cast<std::size_t>(f)] =
            cs.labels.PhoneAt(SecondsToMicros(t), inventory.silence()) == inventory.silence();
      }
      jitter = SilenceJitter(cs.mesh.frames, silent);
      double energy = 0.0;
      long n = 0;
      for (const auto& l : cs.labels.labels) {
        if (l.phone == inventory.silence()) continue;
        const auto a = static_cast<std::size_t>(MicrosToSeconds(l.start) * cs.audio.sample_rate);
        const auto b = std::min(cs.audio.samples.size(),
                                static_cast<std::size_t>(MicrosToSeconds(l.end) * cs.audio.sample_rate));
        for (std::size_t k = a; k < b; ++k)
          energy += static_cast<double>(cs.audio.samples[k]) * cs.audio.samples[k];
        n += static_cast<long>(b > a ? b - a : 0);
      }
      if (n > 0) level = 10.0 * std::log10(std::max(energy / static_cast<double>(n), 1e-20));
    } catch (const Error&) {
      // listed among the problems
    }
    std::printf(
        "      tracked %.1f %% of its frames (%.0f interpolated; %.1f %% of the video's), jitter in silence "
        "%.4f IOD, head motion removed: rotation p95 %.2f deg, translation p95 %.3f IOD, scale p95 "
        "x%.3f; speech level %.1f dBFS; face %.0f px between the eyes\n",
        100.0 * get("tracked_share"), get("interpolated_frames"), 100.0 * get("take_tracked_share"), jitter,
        get("head_rotation_deg_p95"), get("head_translation_iod_p95"), get("head_scale_ratio_p95"), level,
        get("iod_pixels"));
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
  std::string voice, channels, lip_open = "jawOpen", lip_close = "mouthClose";
  double fps = 25.0;
  bool fps_given = false;
  int audio_rate = 16000;
  bool lenient = false;
};

void RunImport(const ImportOptions& o) {
  const PhonemeInventory inventory = LoadInventory();
  if (!o.channels.empty()) {
    ChannelImportOptions c;
    c.corpus = o.corpus;
    c.frames = o.frames;
    c.names = o.channels;
    c.audio = o.audio;
    c.labels = o.labels;
    c.label_format = o.label_format;
    c.symbol_set = o.symbol_set;
    c.lenient = o.lenient;
    c.name = o.name;
    c.voice = o.voice;
    if (o.fps_given) c.fps = o.fps;
    c.lip_open = o.lip_open;
    c.lip_close = o.lip_close;
    c.audio_rate = o.audio_rate;
    const ChannelImportResult r = ImportChannelTake(c, inventory);
    std::printf("corpus import: added '%s' to %s: %d frames of %d channels at %.4g fps, %s\n", r.name.c_str(),
                o.corpus.c_str(), r.frames, r.channels, c.fps,
                r.labelled ? "with labels" : "without labels (only c models train on it)");
    return;
  }
  if (o.labels.empty()) throw Error("corpus import: --labels is required (but for a --channels take)");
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

struct VideoCliOptions {
  VideoImportOptions import;
  std::vector<std::string> recognizer_settings;
};

void RunImportVideo(const VideoCliOptions& cli) {
  const PhonemeInventory inventory = LoadInventory();
  const VideoImportOptions& o = cli.import;
  const std::string source = "video '" + o.video + "'";
  const VideoImportResult r = ImportVideoTake(
      o, inventory,
      [&](std::span<const float> audio_16k) {
        return RecognizeRecording(cli.recognizer_settings, audio_16k, inventory, source);
      },
      [](int frames) { std::fprintf(stderr, "corpus import-video: %d frames tracked\n", frames); });
  for (const auto& w : r.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  const LandmarkTake& t = r.take;
  std::printf(
      "corpus import-video: %s (%s, %s audio): %.2f s at %.4g fps%s; a face in %d of %d frames "
      "(%.1f %%), %d interpolated, %d dropped; head motion removed: rotation p95 %.2f deg, "
      "translation p95 %.3f IOD, scale p95 x%.3f; inter-ocular distance %.1f px\n",
      o.video.c_str(), r.video_codec.c_str(), r.audio_codec.c_str(), r.seconds, r.fps,
      r.variable_rate ? " (variable rate: frame times stored)" : "", t.tracked, t.frames,
      100.0 * t.tracked / std::max(1, t.frames), t.interpolated, t.dropped, t.head.rotation_deg_p95,
      t.head.translation_iod_p95, t.head.scale_ratio_p95, t.iod_pixels);
  for (std::size_t i = 0; i < r.sentences.size(); ++i)
    std::printf("corpus import-video: added '%s' to %s: %d frames of %d landmarks\n", r.sentences[i].c_str(),
                o.corpus.c_str(), r.sentence_frames[i], face68::kPoints);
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
  cm->add_option("--labels", imp->labels,
                 "The sentence's phoneme labels (any supported format); optional with --channels");
  cm->add_option("--name", imp->name, "Sentence name (default: the audio file's stem)");
  cm->add_option("--fps", imp->fps, "Frame rate of a new corpus (25; with --channels, the take's, 30)")
      ->each([imp](const std::string&) { imp->fps_given = true; });
  cm->add_option("--channels", imp->channels,
                 "Blendshape weights instead of meshes: --frames is a (frames, K) .npy and this names its K "
                 "channels (a text file, one a line, or a NumPy string array); a channels corpus");
  cm->add_option("--lip-open", imp->lip_open,
                 "With --channels: the channel that opens the lips (jawOpen; FACEGOOD: mouth_stretch_c)")
      ->capture_default_str();
  cm->add_option("--lip-close", imp->lip_close,
                 "With --channels: the channel that closes them against the jaw (mouthClose; FACEGOOD: "
                 "mouth_chew_c)")
      ->capture_default_str();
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
  cl->add_option("--labels", ll->labels,
                 "The take's phoneme labels (any supported format; without them only c models train on it)");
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

  auto vid = std::make_shared<VideoCliOptions>();
  CLI::App* cv = corpus->add_subcommand(
      "import-video",
      "Add a take from a video of a person speaking: its face's 68 landmarks tracked in every frame (dlib), "
      "head motion removed, with its audio; creates a landmark corpus if none exists");
  cv->add_option("--corpus", vid->import.corpus, "Corpus directory (created if it does not exist)")
      ->required();
  cv->add_option("--video", vid->import.video, "The video (any container and codec FFmpeg decodes)")
      ->required();
  cv->add_option("--labels", vid->import.labels,
                 "The take's phoneme labels (default: recognised from its audio by the phone recogniser)");
  cv->add_option("--name", vid->import.name,
                 "Sentence name (default: the video's stem; a take split at a long gap adds -2, -3, ...)");
  cv->add_option("--voice", vid->import.voice, "Who speaks it (default: the name), for `eval --test-voices`");
  cv->add_option("--label-format", vid->import.label_format, "auto, htk, plain, textgrid or json")
      ->capture_default_str();
  cv->add_option("--symbol-set", vid->import.symbol_set, "Symbol set of the labels (default: detected)");
  cv->add_flag("--lenient", vid->import.lenient, "Map unknown phoneme symbols to silence, with a warning");
  cv->add_option("--max-gap-ms", vid->import.take.max_gap_s,
                 "A longer run of frames without a face splits the take (seconds are given in ms)")
      ->transform([](std::string v) { return std::to_string(std::stod(v) / 1000.0); })
      ->default_str("500");
  cv->add_option("--shape-model", vid->import.shape_model,
                 "dlib 68-point shape predictor (default: " + std::string(kDlibShapeModel) + ")");
  cv->add_option("--audio-rate", vid->import.audio_rate, "Audio sample rate of a new corpus")
      ->capture_default_str();
  cv->add_option("--recognizer-set", vid->recognizer_settings,
                 "Recogniser setting for the labels, e.g. --recognizer-set recognizer.beam=1e-20");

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
    if (cv->parsed()) RunImportVideo(*vid);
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
