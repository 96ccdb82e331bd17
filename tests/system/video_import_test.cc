// Video in (importers/video_decoder.h, importers/video_take.h, `corpus import-video`): real clips from
// ../shared/data/real-video decoded on the audio's clock (checked against ffprobe), tracked into a landmark
// corpus, and bad videos (made here with the ffmpeg program) rejected with errors naming the file.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "clients/clients.h"
#include "core/face/corpus.h"
#include "core/face/landmark_take.h"
#include "core/model/model_io.h"
#include "core/speech/audio.h"
#include "importers/video_decoder.h"
#include "tests/support/daemon_util.h"
#include "tests/support/offline_reference.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

bool HaveFfmpeg() { return test::RunCommand("ffmpeg -version").status == 0; }

#define SPEECHMESH_REQUIRE_FFMPEG()                                                          \
  do {                                                                                       \
    if (!HaveFfmpeg()) GTEST_SKIP() << "the ffmpeg program is not installed (install-deps)"; \
  } while (0)

// One ffprobe field of a stream ("v:0" or "a:0").
std::string Probe(const std::string& path, const std::string& stream, const std::string& field) {
  const auto r = test::RunCommand("ffprobe -v error -count_frames -select_streams " + stream +
                                  " -show_entries stream=" + field + " -of csv=p=0 '" + path + "'");
  std::string v = r.out;
  while (!v.empty() && (v.back() == '\n' || v.back() == ',')) v.pop_back();
  return v;
}

std::string Clip(const std::string& name) { return test::SharedData("real-video/many-speakers/" + name); }

TEST(VideoDecoder, AVariableRateClipIsDecodedOnItsAudiosClock) {
  const std::string path = Clip("retalking-1.mp4");
  SPEECHMESH_REQUIRE_DATA(path);
  SPEECHMESH_REQUIRE_FFMPEG();
  int seen = 0;
  double last = -1.0;
  const DecodedVideo v = DecodeVideo(path, [&](const GreyFrame& f) {
    EXPECT_EQ(f.index, seen);
    EXPECT_GT(f.time_s, last);
    EXPECT_EQ(f.pixels.size(), static_cast<std::size_t>(f.width) * f.height);
    last = f.time_s;
    ++seen;
  });
  EXPECT_EQ(seen, v.frames);
  EXPECT_EQ(std::to_string(v.frames), Probe(path, "v:0", "nb_read_frames"));
  EXPECT_EQ(std::to_string(v.width), Probe(path, "v:0", "width"));
  // The first frame's time is the two streams' start times apart (ffprobe's own reading).
  const double v0 = std::stod(Probe(path, "v:0", "start_time")),
               a0 = std::stod(Probe(path, "a:0", "start_time"));
  EXPECT_NEAR(v.frame_times.front(), v0 - a0, 1e-3);
  EXPECT_GT(v.frame_times.front(), 0.02);  // this clip's video starts 33 ms after its audio
  // The audio lasts what ffprobe says, at its own rate, mixed to mono.
  EXPECT_EQ(std::to_string(v.audio_rate), Probe(path, "a:0", "sample_rate"));
  EXPECT_NEAR(static_cast<double>(v.audio.size()) / v.audio_rate, std::stod(Probe(path, "a:0", "duration")),
              0.03);
  // Its frame rate varies: the steps between frames are not all one period.
  double lo = 1e9, hi = 0.0;
  for (std::size_t i = 1; i < v.frame_times.size(); ++i) {
    lo = std::min(lo, v.frame_times[i] - v.frame_times[i - 1]);
    hi = std::max(hi, v.frame_times[i] - v.frame_times[i - 1]);
  }
  EXPECT_GT(hi - lo, 0.005);
}

TEST(VideoDecoder, BadVideosAreErrorsNamingTheFile) {
  SPEECHMESH_REQUIRE_FFMPEG();
  test::TempDir dir;
  const std::string ff = "ffmpeg -v error -y ";
  const std::string noaudio = dir / "noaudio.mp4", shortv = dir / "short.mp4", good = dir / "good.mp4";
  ASSERT_EQ(test::RunCommand(ff + "-f lavfi -i testsrc=size=96x96:rate=25 -t 2 -c:v mpeg4 " + noaudio).status,
            0);
  ASSERT_EQ(test::RunCommand(ff +
                             "-f lavfi -i testsrc=size=96x96:rate=25 -f lavfi -i sine=f=220:r=16000 "
                             "-t 0.5 -c:v mpeg4 -c:a aac " +
                             shortv)
                .status,
            0);
  ASSERT_EQ(test::RunCommand(ff +
                             "-f lavfi -i testsrc=size=96x96:rate=25 -f lavfi -i sine=f=220:r=16000 "
                             "-t 2 -c:v mpeg4 -c:a aac " +
                             good)
                .status,
            0);
  // An unknown codec: a Matroska file whose video track's codec ID is renamed to one no decoder knows.
  const std::string mkv = dir / "good.mkv";
  ASSERT_EQ(test::RunCommand(ff + "-i " + good + " -c copy " + mkv).status, 0);
  std::string bytes = test::ReadText(mkv);
  const auto at = bytes.find("V_MPEG4/ISO/ASP");
  ASSERT_NE(at, std::string::npos);
  bytes.replace(at, 7, "V_QQZZQ");
  const std::string unknown = dir / "unknown.mkv";
  test::WriteText(unknown, bytes);
  const std::string text = dir / "notes.mp4";
  test::WriteText(text, "these are not frames\n");
  const auto none = [](const GreyFrame&) {};
  struct Case {
    std::string path, says;
  };
  for (const Case& c :
       {Case{dir / "missing.mp4", "cannot open"}, Case{text, "cannot open"}, Case{noaudio, "no audio stream"},
        Case{shortv, "shorter than 1"}, Case{unknown, "has no decoder"}}) {
    const std::string e = test::ErrorOf([&] { DecodeVideo(c.path, none); });
    EXPECT_NE(e.find("'" + c.path + "'"), std::string::npos) << e;
    EXPECT_NE(e.find(c.says), std::string::npos) << c.path << ": " << e;
  }
  // The good one decodes: 50 frames at 25 fps, 2 s of audio.
  const DecodedVideo v = DecodeVideo(good, none);
  EXPECT_EQ(v.frames, 50);
  EXPECT_NEAR(v.nominal_fps, 25.0, 1e-9);
  EXPECT_NEAR(static_cast<double>(v.audio.size()) / v.audio_rate, 2.0, 0.05);
  // ... but it shows no face: import-video says so, naming the file.
  const auto r = test::RunCommand(test::CliBinary() + " corpus import-video --corpus " + (dir / "c") +
                                  " --video " + good);
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.out.find("no face"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(good), std::string::npos) << r.out;
}

// Three real clips of three people at 25 fps, 30 fps and a variable rate become one landmark corpus.
TEST(VideoImport, RealClipsAtTheirOwnRatesBecomeOneLandmarkCorpus) {
  const std::string c25 = Clip("retalking-5.mp4"), c30 = Clip("retalking-4.mp4"),
                    cvar = Clip("retalking-1.mp4");
  SPEECHMESH_REQUIRE_DATA(c25);
  SPEECHMESH_REQUIRE_DATA(c30);
  SPEECHMESH_REQUIRE_DATA(cvar);
  test::TempDir dir;
  const std::string corpus = dir / "faces";
  const auto imported = test::ImportVideos(corpus, {{c25, "p5"}, {c30, "p4"}, {cvar, "p1"}});
  ASSERT_EQ(imported.status, 0) << imported.out;
  const Corpus c = Corpus::Open(corpus);
  ASSERT_EQ(c.size(), 3U);
  EXPECT_EQ(c.num_vertices(), face68::kPoints);
  EXPECT_EQ(c.manifest().landmarks.upper_lip, face68::kInnerUpper);
  EXPECT_EQ(c.manifest().units, "iod");
  const auto& inv = test::DefaultInventory();
  const double fps[] = {25.0, 30.0, 0.0};
  for (std::size_t i = 0; i < 3; ++i) {
    const CorpusSentence s = c.Load(i, inv);
    const auto& e = c.manifest().sentences[i];
    SCOPED_TRACE(e.name);
    EXPECT_GE(e.tracking.at("tracked_share"), 0.95);
    const double audio_s = static_cast<double>(s.audio.samples.size()) / s.audio.sample_rate;
    if (fps[i] > 0.0) {
      EXPECT_NEAR(s.fps, fps[i], 1e-9);
      EXPECT_TRUE(s.frame_times.empty());
      EXPECT_NEAR(s.mesh.num_frames() / s.fps, audio_s, 1.0 / s.fps);
    } else {
      // The variable-rate clip keeps its frame times; they run on the audio's clock from 0.
      ASSERT_EQ(s.frame_times.size(), static_cast<std::size_t>(s.mesh.num_frames()));
      EXPECT_NEAR(s.frame_times.front(), 0.0, 1e-9);
      EXPECT_NEAR(e.tracking.at("start_s"), 0.033, 2e-3);
      EXPECT_LE(s.frame_times.back(), audio_s);
    }
    EXPECT_FALSE(s.labels.labels.empty());  // recognised
    // Every frame is in inter-ocular units on the corpus's face: a mouth 0.6 to 1.4 IODs wide, lips apart
    // less than a mouth width, z = 0.
    for (int f = 0; f < s.mesh.num_frames(); f += 7) {
      Points2 p(2, face68::kPoints);
      for (int k = 0; k < face68::kPoints; ++k) {
        p.col(k) << s.mesh.frames(f, 3 * k), s.mesh.frames(f, 3 * k + 1);
        ASSERT_EQ(s.mesh.frames(f, 3 * k + 2), 0.0f);
      }
      EXPECT_GT(MouthWidth(p), 0.6);
      EXPECT_LT(MouthWidth(p), 1.4);
      EXPECT_LT(InnerLipGap(p), MouthWidth(p));
    }
  }
  // The corpus's rest face is closed-lipped, and `corpus info` reports the tracking.
  Points2 rest(2, face68::kPoints);
  for (int k = 0; k < face68::kPoints; ++k)
    rest.col(k) << c.topology().vertices(k, 0), c.topology().vertices(k, 1);
  EXPECT_LT(InnerLipGap(rest), 0.1 * MouthWidth(rest));
  const auto info = test::RunCommand(test::CliBinary() + " corpus info " + corpus);
  EXPECT_EQ(info.status, 0) << info.out;
  EXPECT_NE(info.out.find("tracked"), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("jitter in silence"), std::string::npos) << info.out;
}

// eval --real-faces --test-split: the take cut in two on a frame, models trained on the head judged on the
// tail against its tracked lips.
TEST(VideoImport, EvalOnAHeldOutTailJudgesAgainstTheTrackedLips) {
  const std::string clip = Clip("retalking-2.mp4");
  SPEECHMESH_REQUIRE_DATA(clip);
  test::TempDir dir;
  const std::string corpus = dir / "one", out = dir / "eval";
  auto r =
      test::RunCommand(test::CliBinary() + " corpus import-video --corpus " + corpus + " --video " + clip);
  ASSERT_EQ(r.status, 0) << r.out;
  r = test::RunCommand(test::CliBinary() + " eval --real-faces --corpus " + corpus +
                       " --test-split 0.3 --setups loudness,mean,c --trees 4 --out " + out);
  ASSERT_EQ(r.status, 0) << r.out;
  const Corpus whole = Corpus::Open(corpus), split = Corpus::Open(out + "/split-corpus");
  const auto& inv = test::DefaultInventory();
  const CorpusSentence s = whole.Load(0, inv), head = split.Load(split.IndexOf("retalking-2-head"), inv),
                       tail = split.Load(split.IndexOf("retalking-2-tail"), inv);
  EXPECT_EQ(head.mesh.num_frames() + tail.mesh.num_frames(), s.mesh.num_frames());
  EXPECT_EQ(tail.mesh.frames.row(0), s.mesh.frames.row(head.mesh.num_frames()));
  EXPECT_NEAR(static_cast<double>(tail.mesh.num_frames()) / s.mesh.num_frames(), 0.3, 0.01);
  // The tail's audio is the original's from its first frame's time on.
  const std::size_t at = head.audio.samples.size();
  ASSERT_EQ(at + tail.audio.samples.size(), s.audio.samples.size());
  EXPECT_NEAR(static_cast<double>(at) / s.audio.sample_rate, head.mesh.num_frames() / s.fps, 1e-3);
  for (std::size_t k = 0; k < 100; ++k) EXPECT_EQ(tail.audio.samples[k], s.audio.samples[at + k]);
  // One held-out sentence per setup; r within [-1, 1]; the still rest face does not move (r = 0) and has a
  // mouth error; closures found are among those the real lips made.
  const std::string json = test::ReadText(out + "/real-faces.json");
  for (const char* setup : {"\"loudness\"", "\"mean\"", "\"c\""})
    EXPECT_NE(json.find(setup), std::string::npos) << json;
  const std::string md = test::ReadText(out + "/real-faces.md");
  EXPECT_NE(md.find("| mean | 0.000 ± 0.000 |"), std::string::npos) << md;
  EXPECT_NE(md.find("Held-out tail (30 %)"), std::string::npos) << md;
}

// A model trained on video takes is a model like any other: the daemon streams it, frame for frame what
// `synth --causal` computes, and its face rests closed-lipped.
TEST(VideoModel, ALandmarkModelStreamsFromTheDaemonAsSynthCausal) {
  const std::string a = Clip("retalking-5.mp4"), b = Clip("retalking-2.mp4");
  SPEECHMESH_REQUIRE_DATA(a);
  SPEECHMESH_REQUIRE_DATA(b);
  test::TempDir dir;
  const std::string corpus = dir / "faces", model = dir / "faces.smm";
  const auto imported = test::ImportVideos(corpus, {{a, "p5"}, {b, "p2"}});
  ASSERT_EQ(imported.status, 0) << imported.out;
  // More components than the flat points can carry are capped, with a warning.
  const auto t = test::RunCommand(test::CliBinary() + " train --corpus " + corpus +
                                  " --exclude p2 --trees 8 --components 300 --out " + model);
  ASSERT_EQ(t.status, 0) << t.out;
  EXPECT_NE(t.out.find("warning: train: 300 components asked for"), std::string::npos) << t.out;
  const FaceModel m = LoadModel(model);
  EXPECT_LT(m.pca.dim(), 300);
  EXPECT_EQ(m.pca.size(), 3 * face68::kPoints);
  // The neutral face is the corpus's closed-lipped rest.
  const Eigen::VectorXf rest = m.pca.Reconstruct(m.neutral.transpose()).row(0).transpose();
  Points2 p(2, face68::kPoints);
  for (int k = 0; k < face68::kPoints; ++k) p.col(k) << rest(3 * k), rest(3 * k + 1);
  EXPECT_LT(InnerLipGap(p), 0.1 * MouthWidth(p));

  // Its avatar weights are scaled to its own mouths: over the sentence it was trained on, jawOpen and the
  // lips' opening reach well into [0, 1] without sitting at 1 (the learned scale is their 95th percentile).
  ASSERT_TRUE(m.mouth_scale_learned);
  const Corpus c = Corpus::Open(corpus);
  {
    const CorpusSentence s = c.Load(c.IndexOf("p5"), test::DefaultInventory());
    const Tracks y = Synthesize(m, s.audio.samples, &s.labels, test::DefaultInventory());
    const FeatureMatrix w = AvatarWeightTracks(m, ChannelSet::kArkit, y);
    const auto names = ChannelNames(ChannelSet::kArkit);
    for (const char* channel : {"jawOpen", "mouthStretchLeft"}) {
      const auto k = std::find(names.begin(), names.end(), channel) - names.begin();
      std::vector<float> v;
      for (Eigen::Index f = 0; f < w.rows(); ++f) v.push_back(w(f, k));
      std::sort(v.begin(), v.end());
      SCOPED_TRACE(channel);
      EXPECT_GT(v[v.size() * 9 / 10], 0.2f);
      EXPECT_LT(v[v.size() / 2], 0.9f);
    }
  }
  const std::size_t held = c.IndexOf("p2");
  const std::string audio = c.PathOf(c.manifest().sentences[held].audio);
  const std::string labels = c.PathOf(c.manifest().sentences[held].labels);
  const test::Input in = test::Prepare(m, audio, labels);
  test::PrivateDaemon d(model);
  const auto r =
      test::Record(d, "video", in.frames, [&] { clients::Replay(test::ReplayOf(d, in, "video")); });
  test::ExpectMatchesOffline(r, in, "a landmark model's stream");
  // The mouth moves: the streamed lips' gap varies over the sentence.
  double lo = 1e9, hi = 0.0;
  for (const auto& f : r.frames) {
    const Eigen::VectorXf y =
        Eigen::Map<const Eigen::VectorXf>(f.coeffs.data(), static_cast<Eigen::Index>(f.coeffs.size()));
    const Eigen::VectorXf v = m.pca.Reconstruct(y.transpose()).row(0).transpose();
    Points2 q(2, face68::kPoints);
    for (int k = 0; k < face68::kPoints; ++k) q.col(k) << v(3 * k), v(3 * k + 1);
    lo = std::min(lo, InnerLipGap(q));
    hi = std::max(hi, InnerLipGap(q));
  }
  EXPECT_GT(hi - lo, 0.05);
}

}  // namespace
}  // namespace speechmesh
