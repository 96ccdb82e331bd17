#include "demo/corpus_synth.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "core/base/error.h"
#include "core/base/random.h"
#include "core/face/corpus.h"
#include "demo/arkit_rig.h"
#include "demo/articulation.h"
#include "demo/face_rig.h"
#include "platform/config_paths.h"
#include "voices/tts.h"

namespace speechmesh {
namespace {

std::vector<std::string> ReadSentences(const std::string& path) {
  std::vector<std::string> out;
  std::istringstream in(ReadFileBytes(path, "sentence list"));
  std::string line;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (line.empty() || line.front() == '#') continue;
    out.push_back(line);
  }
  if (out.empty()) throw Error("sentence list '" + path + "': no sentences");
  return out;
}

std::string TracksCsv(const std::vector<Articulation>& track, const std::vector<double>& lip, double fps) {
  std::string out = "t";
  for (const char* n : Articulation::Names()) out += std::string(",") + n;
  out += ",lip_distance\n";
  char buf[64];
  for (std::size_t k = 0; k < track.size(); ++k) {
    std::snprintf(buf, sizeof(buf), "%.3f", static_cast<double>(k) / fps);
    out += buf;
    for (double v : track[k].ToArray()) {
      std::snprintf(buf, sizeof(buf), ",%.5f", v);
      out += buf;
    }
    std::snprintf(buf, sizeof(buf), ",%.5f\n", lip[k]);
    out += buf;
  }
  return out;
}

constexpr double kTrackFps = 200.0;  // the "true" motion, finer than any capture

}  // namespace

std::vector<double> RigMouthOpening(const LabelSequence& labels, std::span<const float> audio, int rate,
                                    const PhonemeInventory& inventory, double fps, int frames) {
  ProceduralFace pf = MakeProceduralFace();
  const FaceRig rig(pf.mesh, pf.landmarks);
  const ArticulationModel model(inventory, MotionConfig{});
  const double duration = std::max(static_cast<double>(audio.size()) / rate, frames / fps);
  const int fine = static_cast<int>(std::floor(duration * kTrackFps)) + 1;
  const auto track = model.Track(labels, audio, rate, kTrackFps, fine);
  std::vector<double> out(static_cast<std::size_t>(std::max(frames, 0)));
  for (int k = 0; k < frames; ++k)
    out[static_cast<std::size_t>(k)] = rig.LipDistance(rig.Pose(SampleTrack(track, kTrackFps, k / fps)));
  return out;
}

DemoCorpusSummary SynthesizeDemoCorpus(const DemoCorpusOptions& o,
                                       const std::function<void(const std::string&)>& progress) {
  if (o.sentences < 1) throw Error("corpus synth: --sentences must be at least 1");
  if (o.mesh.empty() != o.landmarks.empty()) throw Error("corpus synth: --mesh and --landmarks go together");
  if (!o.channels.empty() && o.channels != "arkit")
    throw Error("corpus synth: --channels '" + o.channels + "': the demo rig emits arkit");
  const bool arkit = o.channels == "arkit";
  const PhonemeInventory inventory = LoadInventory();
  const auto texts = ReadSentences(
      o.text_file.empty() ? (std::filesystem::path(ConfigDir()) / "harvard-sentences.txt").string()
                          : o.text_file);
  Mesh face;
  Landmarks landmarks;
  if (o.mesh.empty()) {
    ProceduralFace pf = MakeProceduralFace();
    face = std::move(pf.mesh);
    landmarks = std::move(pf.landmarks);
  } else {
    face = ReadMesh(o.mesh);
    landmarks = Landmarks::ParseToml(ReadFileBytes(o.landmarks, "landmarks"), o.landmarks);
  }
  const FaceRig rig(face, landmarks);
  const double W = rig.mouth_width();

  CorpusManifest m;
  m.name = "speechmesh-demo";
  m.mesh_fps = o.mesh_fps;
  m.audio_rate = o.audio_rate;
  m.units = "cm";
  m.inventory = inventory.name();
  m.landmarks = landmarks;
  m.info["generator"] = "speechmesh corpus synth";
  m.info["seed"] = std::to_string(o.seed);
  const std::vector<VoiceSpec> voices =
      o.voices.empty() ? std::vector<VoiceSpec>{VoiceSpec::Parse(o.voice)} : ParseVoiceList(o.voices);
  std::string voice_list;
  for (const auto& v : voices) voice_list += (voice_list.empty() ? "" : ",") + v.ToString();
  m.info["voice"] = voice_list;
  m.info["face"] = o.mesh.empty() ? "procedural" : o.mesh;
  if (arkit) {
    m.units = "weight";
    m.info["channels"] = "arkit (demo/arkit_rig.h)";
    m.SetChannels(DemoArkitChannels(), "corpus synth");
  }
  CorpusWriter writer = arkit ? CorpusWriter::Channels(o.out, m) : CorpusWriter(o.out, m, face);
  if (!arkit) writer.SetMouthRegion(rig.MouthRegion());
  const auto jaw_open = std::find(DemoArkitChannels().begin(), DemoArkitChannels().end(), "jawOpen");
  const auto mouth_close = std::find(DemoArkitChannels().begin(), DemoArkitChannels().end(), "mouthClose");
  const auto open_at = static_cast<std::size_t>(jaw_open - DemoArkitChannels().begin());
  const auto close_at = static_cast<std::size_t>(mouth_close - DemoArkitChannels().begin());
  std::vector<float> weights(DemoArkitChannels().size());

  std::vector<TtsVoiceEngine> engines;
  for (const auto& v : voices) engines.emplace_back(v);
  DemoCorpusSummary sum;
  sum.vertices = arkit ? static_cast<int>(weights.size()) : face.num_vertices();
  sum.voices = static_cast<int>(voices.size());
  const double track_fps = kTrackFps;
  const int total = o.sentences * static_cast<int>(voices.size());
  for (int item = 0; item < total; ++item) {
    const int i = item / static_cast<int>(voices.size());
    const std::size_t vi = static_cast<std::size_t>(item) % voices.size();
    // The first voice draws what a one-voice corpus draws; the others their own.
    Rng rng(o.seed * 1000003ULL + static_cast<std::uint64_t>(i) + 100000ULL * vi);
    const std::string& text = texts[static_cast<std::size_t>(i) % texts.size()];
    TtsVoice voice;
    voice.rate_wpm = static_cast<int>(rng.Uniform(140.0, 205.0));
    voice.pitch = static_cast<int>(rng.Uniform(30.0, 70.0));
    voice.range = static_cast<int>(rng.Uniform(35.0, 75.0));
    voice.volume = static_cast<int>(rng.Uniform(60.0, 140.0));
    TtsResult r = engines[vi].Synthesize(text, voice);
    // Pad with silence: espeak-ng's audio starts and ends with the speech.
    const long lead = std::lround(o.lead_silence_s * r.sample_rate);
    const long trail = std::lround(o.trail_silence_s * r.sample_rate);
    r.samples.insert(r.samples.begin(), static_cast<std::size_t>(lead), 0.0f);
    r.samples.insert(r.samples.end(), static_cast<std::size_t>(trail), 0.0f);
    for (auto& e : r.phonemes) e.sample += lead;
    char number[16];
    std::snprintf(number, sizeof(number), "s%03d", i + 1);
    const std::string name = o.voices.empty() ? std::string(number) : number + ("-" + voices[vi].Tag());
    const LabelSequence labels = LabelsFromTts(r, inventory, {}, name);

    const double duration = static_cast<double>(r.samples.size()) / r.sample_rate;
    MotionConfig mc;
    mc.seed = rng.Next();
    const ArticulationModel model(inventory, mc);
    const int fine_frames = static_cast<int>(std::floor(duration * track_fps)) + 1;
    const auto truth = model.Track(labels, r.samples, r.sample_rate, track_fps, fine_frames);

    // The stored true tracks at the 50 fps visual rate, with the true lip distance.
    const int visual_frames = static_cast<int>(std::floor(duration * 50.0)) + 1;
    std::vector<Articulation> truth50(static_cast<std::size_t>(visual_frames));
    std::vector<double> lip50(static_cast<std::size_t>(visual_frames));
    for (int k = 0; k < visual_frames; ++k) {
      truth50[static_cast<std::size_t>(k)] = SampleTrack(truth, track_fps, k / 50.0);
      const Articulation& a = truth50[static_cast<std::size_t>(k)];
      if (arkit) {
        // The true lip opening on the weights' scale: jawOpen - mouthClose.
        DemoArkitWeights(a, weights);
        lip50[static_cast<std::size_t>(k)] = weights[open_at] - weights[close_at];
      } else {
        lip50[static_cast<std::size_t>(k)] = rig.LipDistance(rig.Pose(a));
      }
    }

    // The capture: temporal smoothing, 25 fps sampling with timing jitter, per-vertex noise, face jitter.
    const auto captured = SmoothTrack(truth, track_fps, o.smoothing_ms / 1000.0);
    const int frames = static_cast<int>(std::lround(duration * o.mesh_fps));
    MeshSequence seq;
    seq.num_vertices = arkit ? static_cast<int>(weights.size()) : face.num_vertices();
    seq.frames.resize(frames, 3 * seq.num_vertices);
    if (arkit) seq.frames.setZero();
    for (int f = 0; f < frames; ++f) {
      const double t = f / o.mesh_fps + rng.Uniform(-0.003, 0.003);
      if (arkit) {
        // The capture app's weights: the rig's, with per-channel noise, in [0, 1].
        DemoArkitWeights(SampleTrack(captured, track_fps, t), weights);
        for (std::size_t c = 0; c < weights.size(); ++c) {
          const double v = weights[c] + o.noise * rng.Normal();
          seq.frames(f, static_cast<Eigen::Index>(3 * c)) = static_cast<float>(std::clamp(v, 0.0, 1.0));
        }
        continue;
      }
      Vertices v = rig.Pose(SampleTrack(captured, track_fps, t));
      const Eigen::RowVector3f shake(static_cast<float>(o.jitter * W * rng.Normal()),
                                     static_cast<float>(o.jitter * W * rng.Normal()),
                                     static_cast<float>(o.jitter * W * rng.Normal()));
      for (Eigen::Index j = 0; j < v.rows(); ++j) {
        for (int c = 0; c < 3; ++c) v(j, c) += static_cast<float>(o.noise * W * rng.Normal()) + shake(c);
      }
      std::memcpy(seq.frames.row(f).data(), v.data(), sizeof(float) * static_cast<std::size_t>(v.size()));
    }
    writer.AddSentence(name, r.samples, r.sample_rate, labels, inventory, seq,
                       TracksCsv(truth50, lip50, 50.0), text, voices[vi].ToString());
    ++sum.sentences;
    sum.frames += frames;
    sum.seconds += duration;
    char line[256];
    std::snprintf(line, sizeof(line),
                  "corpus synth: sentence %d/%d %s: %.2f s, %zu labels, %d frames: \"%s\"", item + 1, total,
                  name.c_str(), duration, labels.labels.size(), frames, text.c_str());
    if (progress) progress(line);
  }
  return sum;
}

}  // namespace speechmesh
