// The Khronos glTF validator (npm gltf-validator, pinned in clients/viewer/package.json, run by
// tests/web/validate_gltf.mjs under node) on the two .glb writers a user meets: `speechmesh synth` and
// `speechmesh sub --out FILE.glb` recording a private daemon. Both must have no error and no warning.
// Built only when CMake finds node; fails, saying so, when the validator package is not installed.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <thread>

#include "tests/support/avatar_fixture.h"
#include "tests/support/daemon_util.h"
#include "tests/support/trained_model.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;

struct CmdResult {
  int status = -1;
  std::string out;  // stdout and stderr together
};

CmdResult RunCommand(const std::string& cmd) {
  CmdResult r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (p == nullptr) return r;
  std::array<char, 4096> buf;
  while (std::fgets(buf.data(), buf.size(), p) != nullptr) r.out += buf.data();
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

TEST(Gltf, ValidatorAcceptsSynthAndSubOutput) {
  const fs::path validator = fs::path(SPEECHMESH_SOURCE_DIR) / "clients/viewer/node_modules/gltf-validator";
  ASSERT_TRUE(fs::exists(validator / "module.mjs"))
      << "the glTF validator is not installed: " << validator
      << " is missing; run scripts/install-deps.sh (it runs `npm ci` in clients/viewer)";
  const test::TrainedModel& t = test::SharedTrainedModel();
  const std::string bin = SPEECHMESH_BINARY;
  const std::string s = t.corpus + "/sentences/s008/";
  const std::string synth_glb = t.dir / "synth.glb";
  const CmdResult synth = RunCommand(bin + " synth --model " + t.model_path + " --audio " + s +
                                     "audio.wav --labels " + s + "labels.lab --out " + synth_glb);
  ASSERT_EQ(synth.status, 0) << synth.out;

  // `sub` records 60 frames of the held-out sentence replayed into a private daemon. The replay repeats
  // until sub has them: frames published before its subscription is live are lost by design.
  test::PrivateDaemon d(t.model_path);
  const std::string sub_glb = t.dir / "sub.glb";
  std::atomic<bool> done{false};
  CmdResult sub;
  std::thread recorder([&] {
    sub = RunCommand(bin + " sub --endpoint " + d.publish + " --count 60 --timeout " +
                     std::to_string(static_cast<int>(60 * test::TimeScale())) + " --out " + sub_glb +
                     " --model " + t.model_path);
    done = true;
  });
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(60.0 * test::TimeScale());
  for (int round = 0; !done && std::chrono::steady_clock::now() < deadline; ++round) {
    clients::ReplayOptions r;
    r.audio = s + "audio.wav";
    r.labels = s + "labels.lab";
    r.to = d.ingest;
    r.stream = "glb" + std::to_string(round);
    r.speed = 0.0;
    clients::Replay(r);
    for (int i = 0; i < 20 && !done; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  recorder.join();
  ASSERT_EQ(sub.status, 0) << sub.out << "\n" << d.Health();
  ASSERT_TRUE(fs::exists(sub_glb)) << sub.out;

  // `synth --avatar`: a user's avatar with ARKit, VRM and Meta targets, animated.
  const std::string face_glb = t.dir / "face.glb", talking_glb = t.dir / "talking.glb";
  test::WriteAvatarFixture(face_glb, {"jawOpen", "mouthClose", "A", "viseme_PP", "viseme_aa"},
                           {0.0, 0.0, 0.0, 0.0, 0.0});
  const CmdResult avatar =
      RunCommand(bin + " synth --model " + t.model_path + " --audio " + s + "audio.wav --labels " + s +
                 "labels.lab --avatar " + face_glb + " --out " + talking_glb);
  ASSERT_EQ(avatar.status, 0) << avatar.out;
  EXPECT_NE(avatar.out.find("face/viseme_PP, face/viseme_aa"), std::string::npos) << avatar.out;

  const CmdResult v =
      RunCommand(std::string(SPEECHMESH_NODE) + " " + SPEECHMESH_SOURCE_DIR +
                 "/tests/web/validate_gltf.mjs " + synth_glb + " " + sub_glb + " " + talking_glb);
  std::printf("%s", v.out.c_str());
  EXPECT_EQ(v.status, 0) << v.out;
  EXPECT_NE(v.out.find("synth.glb: validator"), std::string::npos) << v.out;
  EXPECT_NE(v.out.find("sub.glb: validator"), std::string::npos) << v.out;
  EXPECT_NE(v.out.find("talking.glb: validator"), std::string::npos) << v.out;
}

}  // namespace
}  // namespace speechmesh
