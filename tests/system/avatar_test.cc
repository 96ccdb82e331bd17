// Avatars people have: Live Link Face's CSV, the writer (exporters/livelink.h) against the app's layout as
// its public description gives it, the reader (importers/livelink.h) on takes written here in that layout,
// and synth --livelink on the demo model; a glTF avatar's named morph targets animated by synth --avatar
// (exporters/avatar.h).
#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>

#include "core/face/mouth_channels.h"
#include "exporters/livelink.h"
#include "importers/livelink.h"
#include "tests/support/avatar_fixture.h"
#include "tests/support/test_util.h"
#include "tests/support/trained_model.h"

namespace speechmesh {
namespace {

// The app's header, as written out in its public description (not built from the code's name table).
const char* const kHeader =
    "Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,EyeLookOutLeft,EyeLookUpLeft,"
    "EyeSquintLeft,EyeWideLeft,EyeBlinkRight,EyeLookDownRight,EyeLookInRight,EyeLookOutRight,EyeLookUpRight,"
    "EyeSquintRight,EyeWideRight,JawForward,JawRight,JawLeft,JawOpen,MouthClose,MouthFunnel,MouthPucker,"
    "MouthRight,MouthLeft,MouthSmileLeft,MouthSmileRight,MouthFrownLeft,MouthFrownRight,MouthDimpleLeft,"
    "MouthDimpleRight,MouthStretchLeft,MouthStretchRight,MouthRollLower,MouthRollUpper,MouthShrugLower,"
    "MouthShrugUpper,MouthPressLeft,MouthPressRight,MouthLowerDownLeft,MouthLowerDownRight,MouthUpperUpLeft,"
    "MouthUpperUpRight,BrowDownLeft,BrowDownRight,BrowInnerUp,BrowOuterUpLeft,BrowOuterUpRight,CheekPuff,"
    "CheekSquintLeft,CheekSquintRight,NoseSneerLeft,NoseSneerRight,TongueOut,HeadYaw,HeadPitch,HeadRoll,"
    "LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll";

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::string line;
  for (char c : text) {
    if (c == '\n') {
      out.push_back(line);
      line.clear();
    } else {
      line += c;
    }
  }
  return out;
}

// A take as the app writes it: `frames` rows at `fps` from the timecode h:m:s:ff, JawOpen = i / frames,
// HeadYaw = -i, the rest 0; `eol` "\r\n" or "\n".
std::string Take(int frames, int fps, int h, int m, int s, int ff, const std::string& eol = "\n") {
  std::string t = std::string(kHeader) + eol;
  for (int i = 0; i < frames; ++i) {
    const int total = ((h * 60 + m) * 60 + s) * fps + ff + i;
    char tc[64];
    std::snprintf(tc, sizeof tc, "%02d:%02d:%02d:%02d.000", total / fps / 3600, total / fps / 60 % 60,
                  total / fps % 60, total % fps);
    t += tc;
    t += ",61";
    for (int k = 0; k < 52; ++k) {
      t += ',';
      t += k == 17 ? std::to_string(static_cast<double>(i) / frames) : std::string("0");
    }
    t += ',';
    t += std::to_string(-i);
    t += ",0,0,0,0,0,0,0,0";
    t += eol;
  }
  return t;
}

// The mouth's weights recomputed here, frame by frame, from the tracks synth wrote (y.csv's lines).
std::vector<std::vector<float>> ReferenceWeights(const test::TrainedModel& t,
                                                 const std::vector<std::string>& y_lines, ChannelSet set) {
  std::vector<std::vector<float>> w;
  const std::span<const float> neutral(t.model.neutral.data(),
                                       static_cast<std::size_t>(t.model.neutral.size()));
  const MouthPoints rest = MouthPointsOf(t.model.pca, t.model.landmarks, neutral);
  for (std::size_t k = 1; k < y_lines.size(); ++k) {
    std::vector<float> y;
    std::stringstream row(y_lines[k]);
    std::string field;
    std::getline(row, field, ',');  // t
    while (std::getline(row, field, ',')) y.push_back(std::stof(field));
    std::vector<float> out(ChannelNames(set).size());
    MouthWeights(set, MouthPointsOf(t.model.pca, t.model.landmarks, y), rest, out);
    w.push_back(out);
  }
  return w;
}

TEST(LiveLink, ReadsATakeInTheAppsLayoutAndInfersItsFrameRate) {
  test::TempDir dir;
  // 130 frames at 60 fps across a minute boundary, CRLF line ends.
  test::WriteText(dir / "take.csv", Take(130, 60, 13, 5, 59, 50, "\r\n"));
  const LiveLinkTake t = ReadLiveLinkCsv(dir / "take.csv");
  EXPECT_EQ(t.fps, 60.0);
  ASSERT_EQ(t.names.size(), 52u);
  EXPECT_EQ(t.names[17], "jawOpen");
  EXPECT_EQ(t.rotations.size(), 9u);
  EXPECT_EQ(t.rotations[0], "HeadYaw");
  ASSERT_EQ(t.weights.rows(), 130);
  ASSERT_EQ(t.times.size(), 130u);
  for (int i = 0; i < 130; ++i) {
    EXPECT_NEAR(t.times[static_cast<std::size_t>(i)], i / 60.0, 1e-9) << i;
    EXPECT_NEAR(t.weights(i, 17), static_cast<double>(i) / 130, 1e-6);
    EXPECT_EQ(t.rotation_values(i, 0), static_cast<float>(-i));
  }
  // 30 fps (frame numbers up to 29 over more than a second) and the sub-frame part.
  test::WriteText(dir / "t30.csv", Take(45, 30, 0, 0, 0, 0));
  EXPECT_EQ(ReadLiveLinkCsv(dir / "t30.csv").fps, 30.0);
  auto zeros = [](const std::string& tc) {
    std::string r = tc + ",61";
    for (int k = 0; k < 61; ++k) r += ",0";
    return r + "\n";
  };
  test::WriteText(dir / "sub.csv",
                  std::string(kHeader) + "\n" + zeros("00:00:01:10.500") + zeros("00:00:01:11.500"));
  const LiveLinkTake sub = ReadLiveLinkCsv(dir / "sub.csv", 60.0);
  EXPECT_NEAR(sub.times[1], 1.0 / 60.0, 1e-9);
  EXPECT_NE(test::ErrorOf([&] {
              ReadLiveLinkCsv(dir / "sub.csv", 10.0);
            }).find("frame 10 in a second of 10 frames"),
            std::string::npos);
}

TEST(LiveLink, ABadTakeIsNamedByFileLineAndColumn) {
  test::TempDir dir;
  const std::string good = Take(3, 60, 0, 0, 0, 0);
  auto error_of = [&](const std::string& text) {
    test::WriteText(dir / "bad.csv", text);
    return test::ErrorOf([&] { ReadLiveLinkCsv(dir / "bad.csv"); });
  };
  EXPECT_NE(error_of("").find("empty"), std::string::npos);
  EXPECT_NE(error_of("frame,jawOpen\n0,1\n").find("line 1: not a Live Link Face CSV"), std::string::npos);
  std::string unknown = good;
  unknown.replace(unknown.find("JawOpen"), 7, "JawOpan");
  EXPECT_NE(error_of(unknown).find("column 20 'JawOpan'"), std::string::npos) << error_of(unknown);
  std::string bad_tc = good;
  bad_tc.replace(bad_tc.find("00:00:00:01"), 11, "00:00:xx:01");
  EXPECT_NE(error_of(bad_tc).find("line 3: timecode '00:00:xx:01.000'"), std::string::npos)
      << error_of(bad_tc);
  std::string nan = good;
  const std::size_t row2 = nan.find("00:00:00:01");
  nan.replace(nan.find(",0,", row2), 3, ",nan,");
  EXPECT_NE(error_of(nan).find("line 3: column 3 (EyeBlinkLeft): 'nan' is not a number"), std::string::npos)
      << error_of(nan);
  const std::vector<std::string> lines = Lines(good);
  EXPECT_NE(error_of(lines[0] + "\n" + lines[1] + ",0\n").find("line 2: 64 fields, the header has 63"),
            std::string::npos);
  EXPECT_NE(error_of(lines[0] + "\n" + lines[2] + "\n" + lines[1] + "\n")
                .find("line 3: the timecode does not advance"),
            std::string::npos);
  EXPECT_NE(test::ErrorOf([&] { ReadLiveLinkCsv(dir / "missing.csv"); }).find("missing.csv"),
            std::string::npos);
}

TEST(LiveLink, SynthWritesTheAppsLayoutAndItReadsBack) {
  const auto& t = test::SharedTrainedModel();
  test::TempDir dir;
  const std::string s = t.corpus + "/sentences/s008/";
  const std::string cmd = test::CliBinary() + " synth --model " + t.model_path + " --audio " + s +
                          "audio.wav --labels " + s + "labels.lab --out " + (dir / "y.csv") + " --livelink " +
                          (dir / "ll.csv") + " > " + (dir / "log.txt") + " 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << test::ReadText(dir / "log.txt");
  const std::vector<std::string> lines = Lines(test::ReadText(dir / "ll.csv"));
  ASSERT_GT(lines.size(), 2u);
  EXPECT_EQ(lines[0], kHeader);
  // The synthesized tracks, read back, and the ARKit weights recomputed here from them.
  const std::vector<std::string> y_lines = Lines(test::ReadText(dir / "y.csv"));
  const auto frames = static_cast<int>(y_lines.size()) - 1;
  const int out_rows = static_cast<int>(std::floor((frames - 1) / 50.0 * 60.0 + 1e-9)) + 1;
  ASSERT_EQ(static_cast<int>(lines.size()) - 1, out_rows);
  const auto names = ChannelNames(ChannelSet::kArkit);
  const std::vector<std::vector<float>> w = ReferenceWeights(t, y_lines, ChannelSet::kArkit);
  const LiveLinkTake back = ReadLiveLinkCsv(dir / "ll.csv");
  EXPECT_EQ(back.fps, 60.0);
  ASSERT_EQ(back.weights.rows(), out_rows);
  double worst = 0.0, jaw_max = 0.0;
  for (int i = 0; i < out_rows; ++i) {
    char tc[32];
    std::snprintf(tc, sizeof tc, "00:00:%02d:%02d.000,61,", i / 60, i % 60);
    EXPECT_EQ(lines[static_cast<std::size_t>(i) + 1].rfind(tc, 0), 0u)
        << lines[static_cast<std::size_t>(i) + 1];
    const double pos = i / 60.0 * 50.0;
    const int a = std::min(static_cast<int>(pos), frames - 1), b = std::min(a + 1, frames - 1);
    const double f = pos - a;
    for (std::size_t c = 0; c < names.size(); ++c) {
      const auto col = static_cast<Eigen::Index>(
          std::find(back.names.begin(), back.names.end(), std::string(names[c])) - back.names.begin());
      ASSERT_LT(col, 52);
      const double expect =
          (1 - f) * w[static_cast<std::size_t>(a)][c] + f * w[static_cast<std::size_t>(b)][c];
      worst = std::max(worst, std::abs(back.weights(i, col) - expect));
    }
    jaw_max = std::max(jaw_max, static_cast<double>(back.weights(i, 17)));
    EXPECT_EQ(back.weights(i, 0), 0.0f);  // eyeBlinkLeft: not driven
  }
  EXPECT_LE(worst, 1e-4);   // six decimals here, seven significant digits in y.csv
  EXPECT_GT(jaw_max, 0.3);  // the jaw moves
}

// A user's avatar: a triangle whose four morph targets are named (in extras.targetNames) JawOpen,
// mouthClose, browInnerUp and O. synth --avatar animates the first two with the ARKit weights, O with
// VRM's, and leaves browInnerUp at its default weight; the mesh, its targets and the file stay valid glTF.
TEST(Avatar, SynthAnimatesTheMorphTargetsNamedLikeTheMouthsChannels) {
  const auto& t = test::SharedTrainedModel();
  test::TempDir dir;
  test::WriteAvatarFixture(dir / "face.glb", {"JawOpen", "mouthClose", "browInnerUp", "O"},
                           {0.0, 0.0, 0.25, 0.0});
  tinygltf::TinyGLTF io;

  const std::string s = t.corpus + "/sentences/s008/";
  const std::string synth = test::CliBinary() + " synth --model " + t.model_path + " --audio " + s +
                            "audio.wav --labels " + s + "labels.lab --out ";
  ASSERT_EQ(std::system((synth + (dir / "y.csv") + " > /dev/null 2>&1").c_str()), 0);
  ASSERT_EQ(std::system((synth + (dir / "talking.glb") + " --avatar " + (dir / "face.glb") + " > " +
                         (dir / "log.txt") + " 2>&1")
                            .c_str()),
            0)
      << test::ReadText(dir / "log.txt");
  EXPECT_NE(test::ReadText(dir / "log.txt").find("face/JawOpen, face/mouthClose, face/O"), std::string::npos)
      << test::ReadText(dir / "log.txt");
  tinygltf::Model out;
  std::string err, warn;
  ASSERT_TRUE(io.LoadBinaryFromFile(&out, &err, &warn, dir / "talking.glb")) << err;
  ASSERT_EQ(out.meshes.size(), 1u);
  EXPECT_EQ(out.meshes[0].primitives[0].targets.size(), 4u);
  ASSERT_EQ(out.animations.size(), 1u);
  const tinygltf::Animation& a = out.animations[0];
  EXPECT_EQ(a.name, "speechmesh");
  ASSERT_EQ(a.channels.size(), 1u);
  EXPECT_EQ(a.channels[0].target_path, "weights");
  EXPECT_EQ(a.channels[0].target_node, 0);
  const tinygltf::Accessor& in_acc = out.accessors[static_cast<std::size_t>(a.samplers[0].input)];
  const tinygltf::Accessor& out_acc = out.accessors[static_cast<std::size_t>(a.samplers[0].output)];
  auto floats = [&](const tinygltf::Accessor& acc) {
    const tinygltf::BufferView& bv = out.bufferViews[static_cast<std::size_t>(acc.bufferView)];
    const float* p = reinterpret_cast<const float*>(
        out.buffers[static_cast<std::size_t>(bv.buffer)].data.data() + bv.byteOffset + acc.byteOffset);
    return std::vector<float>(p, p + bv.byteLength / 4);
  };
  const std::vector<float> times = floats(in_acc), weights = floats(out_acc);
  const std::vector<std::string> y_lines = Lines(test::ReadText(dir / "y.csv"));
  const auto arkit = ReferenceWeights(t, y_lines, ChannelSet::kArkit);
  const auto vrm = ReferenceWeights(t, y_lines, ChannelSet::kVrm);
  ASSERT_EQ(times.size(), arkit.size());
  ASSERT_EQ(weights.size(), 4 * arkit.size());
  double worst = 0.0, jaw_max = 0.0, o_max = 0.0;
  for (std::size_t k = 0; k < arkit.size(); ++k) {
    EXPECT_NEAR(times[k], 0.02 * static_cast<double>(k), 1e-6);
    for (const double d :
         {weights[4 * k] - arkit[k][0], weights[4 * k + 1] - arkit[k][1], weights[4 * k + 3] - vrm[k][4]})
      worst = std::max(worst, std::abs(d));
    EXPECT_EQ(weights[4 * k + 2], 0.25f);  // browInnerUp: its default, not driven
    jaw_max = std::max(jaw_max, static_cast<double>(weights[4 * k]));
    o_max = std::max(o_max, static_cast<double>(weights[4 * k + 3]));
  }
  EXPECT_LE(worst, 1e-4);  // y.csv's seven significant digits
  EXPECT_GT(jaw_max, 0.3);
  EXPECT_GT(o_max, 0.05);
  // An avatar with no target named like a channel is refused, naming the file.
  test::WriteAvatarFixture(dir / "plain.glb", {"hatTilt", "capeSway"}, {0.0, 0.0});
  const int st = std::system(
      (synth + (dir / "x.glb") + " --avatar " + (dir / "plain.glb") + " > " + (dir / "log2.txt") + " 2>&1")
          .c_str());
  EXPECT_NE(st, 0);
  EXPECT_NE(test::ReadText(dir / "log2.txt").find("plain.glb': none of its morph targets is named like"),
            std::string::npos)
      << test::ReadText(dir / "log2.txt");
}

}  // namespace
}  // namespace speechmesh
