#include "importers/video_take.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/base/error.h"
#include "core/face/corpus.h"
#include "core/speech/audio.h"
#include "importers/face_tracker.h"
#include "importers/take.h"
#include "importers/video_decoder.h"

namespace speechmesh {
namespace fs = std::filesystem;

LabelSequence CutLabels(const LabelSequence& labels, Micros from, Micros to) {
  LabelSequence out;
  out.source = labels.source;
  out.format = labels.format;
  out.symbol_set = labels.symbol_set;
  for (const PhoneLabel& l : labels.labels) {
    const Micros a = std::max(l.start, from), b = std::min(l.end, to);
    if (b <= a) continue;
    PhoneLabel c = l;
    c.start = a - from;
    c.end = b - from;
    out.labels.push_back(c);
  }
  return out;
}

namespace {

Mesh ShapeAsMesh(const Points2& p) {
  Mesh m;
  m.vertices = Vertices::Zero(p.cols(), 3);
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    m.vertices(i, 0) = static_cast<float>(p(0, i));
    m.vertices(i, 1) = static_cast<float>(p(1, i));
  }
  return m;
}

Points2 MeshAsShape(const Mesh& m) {
  Points2 p(2, m.num_vertices());
  for (int i = 0; i < m.num_vertices(); ++i) p.col(i) << m.vertices(i, 0), m.vertices(i, 1);
  return p;
}

CorpusManifest NewManifest(const VideoImportOptions& o, double fps) {
  CorpusManifest m;
  m.name = fs::path(o.corpus).filename().string();
  if (m.name.empty()) m.name = "landmarks";
  m.mesh_fps = fps;
  m.audio_rate = o.audio_rate;
  m.units = "iod";
  m.neutral_frame = "rest.obj";
  m.landmarks.upper_lip = face68::kInnerUpper;
  m.landmarks.lower_lip = face68::kInnerLower;
  m.landmarks.mouth_left = face68::kMouthLeft;
  m.landmarks.mouth_right = face68::kMouthRight;
  m.landmarks.chin = face68::kChin;
  m.landmarks.extra = {{"inner_left", face68::kInnerLeft},
                       {"inner_right", face68::kInnerRight},
                       {"nose_tip", 30},
                       {"right_eye_outer", 36},
                       {"left_eye_outer", 45},
                       {"outer_upper_lip", 51},
                       {"outer_lower_lip", 57}};
  m.info["source"] = "speechmesh corpus import-video";
  m.info["layout"] = kLandmarkLayout;
  return m;
}

}  // namespace

VideoImportResult ImportVideoTake(const VideoImportOptions& o, const PhonemeInventory& inventory,
                                  const RecognizeAudio& recognize, const VideoProgress& progress) {
  VideoImportResult res;
  // A corpus that exists must be a landmark corpus; checked before the long decode.
  std::error_code ec;
  const bool exists = fs::exists(fs::path(o.corpus) / kManifestName, ec);
  if (exists) {
    const Corpus c = Corpus::Open(o.corpus);
    const auto it = c.manifest().info.find("layout");
    if (c.manifest().is_channels() || it == c.manifest().info.end() || it->second != kLandmarkLayout) {
      throw Error("corpus import-video: '" + o.corpus +
                  "' is not a landmark corpus (made by import-video): its takes are not tracked faces");
    }
  }
  LabelSequence given;
  if (!o.labels.empty()) {
    given = ReadTakeLabels({"", o.labels, o.label_format, o.symbol_set, o.lenient}, inventory);
    res.warnings = given.warnings;
  } else if (!recognize) {
    throw Error("corpus import-video: '" + o.video + "': no --labels and no phone recogniser");
  }
  FaceTrackerOptions to;
  if (!o.shape_model.empty()) to.model = o.shape_model;
  FaceTracker tracker(to);
  std::vector<TrackedFrame> tracked;
  const DecodedVideo v = DecodeVideo(o.video, [&](const GreyFrame& f) {
    TrackedFrame t;
    t.time_s = f.time_s;
    if (auto p = tracker.Track(f)) {
      t.found = true;
      t.points = std::move(*p);
    }
    tracked.push_back(std::move(t));
    if (progress && (f.index + 1) % 250 == 0) progress(f.index + 1);
  });
  res.video_codec = v.video_codec;
  res.audio_codec = v.audio_codec;
  res.seconds = v.duration_s;
  // Frames past the audio's end have no speech: dropped, as are frames before its start.
  const double audio_end = static_cast<double>(v.audio.size()) / v.audio_rate;
  const double period = v.nominal_fps > 0.0 ? 1.0 / v.nominal_fps : 0.04;
  std::vector<TrackedFrame> usable;
  for (auto& t : tracked) {
    if (t.time_s >= -1e-6 && t.time_s + period <= audio_end + 1e-6) usable.push_back(std::move(t));
  }
  const std::string name = o.name.empty() ? fs::path(o.video).stem().string() : o.name;
  res.take = NormalizeLandmarkTake(usable, o.take, "video '" + o.video + "'");
  res.fps = v.nominal_fps > 0.0 ? v.nominal_fps : 1.0 / period;

  if (!exists) {
    CorpusWriter w(o.corpus, NewManifest(o, res.fps), ShapeAsMesh(res.take.rest));
    WriteObj((fs::path(o.corpus) / "rest.obj").string(), ShapeAsMesh(res.take.rest));
    std::vector<int> mouth(face68::MouthPoints().begin(), face68::MouthPoints().end());
    w.SetMouthRegion(mouth);
  }
  CorpusWriter w = CorpusWriter::Append(o.corpus);
  const Corpus corpus = Corpus::Open(o.corpus);
  const Points2 target = MeshAsShape(corpus.topology());
  for (std::size_t k = 0; k < res.take.segments.size(); ++k) {
    LandmarkSegment& seg = res.take.segments[k];
    const std::string sname = k == 0 ? name : name + "-" + std::to_string(k + 1);
    const double t0 = seg.times.front();
    const auto n = static_cast<int>(seg.times.size());
    // Uniform when every frame is within 2 ms of t0 + i / fps; else the times are stored.
    double fps = res.fps;
    bool uniform = true;
    for (int i = 0; i < n; ++i)
      uniform = uniform && std::abs(seg.times[static_cast<std::size_t>(i)] - t0 - i / fps) <= 0.002;
    SentenceTiming timing;
    if (!uniform) {
      res.variable_rate = true;
      fps = n > 1 ? (n - 1) / (seg.times.back() - t0) : res.fps;
      for (double t : seg.times) timing.frame_times.push_back(t - t0);
    }
    timing.fps = fps;
    const double t1 = std::min(audio_end, t0 + n / fps);
    const auto a0 = static_cast<std::size_t>(std::llround(t0 * v.audio_rate));
    const auto a1 = std::min(v.audio.size(), static_cast<std::size_t>(std::llround(t1 * v.audio_rate)));
    const std::span<const float> audio(v.audio.data() + a0, a1 - a0);
    LabelSequence labels;
    if (!o.labels.empty()) {
      labels = CutLabels(given, SecondsToMicros(t0), SecondsToMicros(t1));
    } else {
      const std::vector<float> a16 = Resample(audio, v.audio_rate, 16000);
      labels = recognize(a16);
    }
    const Eigen::MatrixXd frames = Retarget(seg.frames, res.take.rest, target);
    MeshSequence mesh;
    mesh.num_vertices = face68::kPoints;
    mesh.frames = FeatureMatrix::Zero(n, 3 * face68::kPoints);
    for (int i = 0; i < n; ++i) {
      for (int p = 0; p < face68::kPoints; ++p) {
        mesh.frames(i, 3 * p) = static_cast<float>(frames(i, 2 * p));
        mesh.frames(i, 3 * p + 1) = static_cast<float>(frames(i, 2 * p + 1));
      }
    }
    int seg_tracked = 0;
    for (bool b : seg.tracked) seg_tracked += b ? 1 : 0;
    timing.tracking = {
        {"tracked_share", static_cast<double>(seg_tracked) / n},
        {"interpolated_frames", static_cast<double>(n - seg_tracked)},
        {"take_tracked_share", static_cast<double>(res.take.tracked) / std::max(1, res.take.frames)},
        {"head_rotation_deg_p95", res.take.head.rotation_deg_p95},
        {"head_translation_iod_p95", res.take.head.translation_iod_p95},
        {"head_scale_ratio_p95", res.take.head.scale_ratio_p95},
        {"iod_pixels", res.take.iod_pixels},
        {"start_s", t0}};
    w.AddSentence(sname, audio, v.audio_rate, labels, inventory, mesh, "", "",
                  o.voice.empty() ? name : o.voice, timing);
    res.sentences.push_back(sname);
    res.sentence_frames.push_back(n);
    seg = LandmarkSegment{};
  }
  return res;
}

}  // namespace speechmesh
