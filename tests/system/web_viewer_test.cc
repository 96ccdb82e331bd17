// The viewer in a real browser (tests/web/viewer_test.mjs: headless chromium through puppeteer-core): a
// private daemon replays a held-out sentence at real-time pace, `speechmesh web` serves it, and the page
// must receive every frame of the stream in order, show the mouth open and closed differently, and keep
// up while a stalled second WebSocket client (a tiny receive buffer, never read) is on the same gateway.
// Then it plays the sentence's .glb offline. The screenshots are kept in the build tree's test-artifacts/.
// The gateway's own latency (frame published -> written to the page's socket) is printed and recorded.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <thread>

#include "clients/web_gateway.h"
#include "core/face/visual.h"
#include "core/model/face_model.h"
#include "core/model/model_io.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "exporters/gltf.h"
#include "tests/support/daemon_util.h"
#include "tests/support/test_util.h"
#include "tests/support/trained_model.h"
#include "tests/support/web_page.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;

std::vector<float> Row(const Tracks& y, Eigen::Index i) {
  std::vector<float> v(static_cast<std::size_t>(y.cols()));
  for (Eigen::Index d = 0; d < y.cols(); ++d) v[static_cast<std::size_t>(d)] = static_cast<float>(y(i, d));
  return v;
}

struct ViewerRun {
  int status = -1;
  std::string output, result;  // everything node printed; its last JSON line
};

// Runs tests/web/viewer_test.mjs on `config` (a JSON file), calling `feed` on a thread of its own once the
// page says it is ready.
ViewerRun RunViewerPage(const std::string& config, const std::function<void()>& feed) {
  const std::string cmd = std::string(SPEECHMESH_NODE) + " " + SPEECHMESH_SOURCE_DIR +
                          "/tests/web/viewer_test.mjs " + config + " 2>&1";
  ViewerRun run;
  FILE* node = ::popen(cmd.c_str(), "r");
  if (node == nullptr) return run;
  std::thread feeder;
  char line[1 << 16];
  while (std::fgets(line, sizeof line, node) != nullptr) {
    run.output += line;
    const std::string l(line);
    if (l == "ready\n" && !feeder.joinable()) feeder = std::thread(feed);
    if (!l.empty() && l[0] == '{') run.result = l;
  }
  run.status = ::pclose(node);
  if (feeder.joinable()) feeder.join();
  return run;
}

// The page at `url` on `stream`, while the sentence in `dir` (audio.wav, labels.lab) is replayed into the
// daemon at real-time pace once the page is ready; `open` and `closed` are the frames the page renders for
// its mouth screenshots, `glb` (optional) a /files/ URL it then plays offline.
ViewerRun RunViewerOnStream(const std::string& url, const test::PrivateDaemon& daemon, const std::string& dir,
                            const std::string& stream, std::int64_t expected, const std::vector<float>& open,
                            const std::vector<float>& closed, const fs::path& artifacts,
                            const std::string& glb = "") {
  test::TempDir tmp;
  nlohmann::json config{{"url", url},
                        {"stream", stream},
                        {"expectFrames", expected},
                        {"open", open},
                        {"closed", closed},
                        {"artifacts", artifacts.string()},
                        {"chromium", "/usr/bin/chromium"}};
  if (!glb.empty()) config["glb"] = glb;
  test::WriteText(tmp / "config.json", config.dump());
  return RunViewerPage(tmp / "config.json", [&] {
    clients::ReplayOptions r;
    r.audio = dir + "audio.wav";
    r.labels = dir + "labels.lab";
    r.to = daemon.ingest;
    r.stream = stream;
    r.speed = 1.0;
    clients::Replay(r);
  });
}

TEST(WebViewer, ABrowserShowsEveryFrameOfALiveStreamBesideAStalledPage) {
  const auto& t = test::SharedTrainedModel();
  const std::string dir = t.corpus + "/sentences/s008/";
  const std::vector<float> audio = ReadAudioFile(dir + "audio.wav").samples;
  const LabelSequence labels = ReadLabelFile(dir + "labels.lab", test::DefaultInventory());
  SynthOptions so;
  so.causal = true;
  const Tracks offline = Synthesize(t.model, audio, &labels, test::DefaultInventory(), so);
  const std::int64_t expected = 1 + static_cast<std::int64_t>(audio.size()) / 320;
  ASSERT_EQ(offline.rows(), expected);
  // The most open and the most closed frame of the sentence.
  Eigen::Index open = 0, closed = 0;
  double most = -1e9, least = 1e9;
  for (Eigen::Index i = 0; i < offline.rows(); ++i) {
    const std::vector<float> y = Row(offline, i);
    const double d = LipDistance(t.model.pca, y, t.model.lips());
    if (d > most) most = d, open = i;
    if (d < least) least = d, closed = i;
  }
  ASSERT_GT(most - least, 0.3 * (t.model.rest_lip - t.model.closed_lip));

  test::PrivateDaemon daemon(t.model_path);
  clients::WebGatewayOptions o;
  o.listen = "127.0.0.1:0";
  o.control = daemon.control;
  o.publish = daemon.publish;
  o.status_interval_s = 0.2;
  o.client_queue = 64;
  o.socket_send_buffer = test::kStalledPageSendBuffer;
  o.stall_close_s = 1.0;
  test::TempDir files;  // the sentence as synth writes it, for the offline mode
  WriteGlb(files / "s008.glb", t.model, offline, t.model.visual_fps);
  o.files_dir = files.path().string();
  clients::WebGateway gateway(o);  // the real viewer: clients/viewer with its npm packages
  gateway.Start();
  clients::WebPage stalled(gateway.port(), "", 2048);
  ASSERT_TRUE(stalled.open());
  stalled.Subscribe({"*"});

  const fs::path artifacts = fs::path(SPEECHMESH_ARTIFACT_DIR) / "web_viewer";
  fs::create_directories(artifacts);
  const ViewerRun run = RunViewerOnStream(gateway.url(), daemon, dir, "viewer", expected, Row(offline, open),
                                          Row(offline, closed), artifacts, "/files/s008.glb");
  ASSERT_EQ(run.status, 0) << run.output;
  ASSERT_FALSE(run.result.empty()) << run.output;
  const std::string& result = run.result;
  const nlohmann::json r = nlohmann::json::parse(result);
  std::printf("viewer: %s\n", result.substr(0, 600).c_str());

  // Every frame, in order, as the daemon published them.
  EXPECT_EQ(r["stream"], "viewer");
  EXPECT_EQ(r["frames"], expected);
  EXPECT_EQ(r["lastSeq"], expected - 1);
  EXPECT_EQ(r["gaps"], 0);
  EXPECT_EQ(r["restarts"], 0);
  EXPECT_EQ(r["degraded"], 0);
  EXPECT_EQ(r["gatewayDropped"], 0);
  EXPECT_EQ(r["modelSha256"], ModelChecksum(t.model_path));
  EXPECT_EQ(r["units"], "cm");                   // a mesh model's lip distance
  EXPECT_GT(r["bilabialFrames"].get<int>(), 0);  // the labelled p/b/m are marked on the plot
  EXPECT_GT(r["rendered"].get<int>(), 0);
  EXPECT_TRUE(r["latencyMs"].is_number());
  EXPECT_TRUE(r["errors"].empty()) << r["errors"].dump();
  // The page computes the same mouth as the model: the open frame is open, the closed one closed.
  EXPECT_NEAR(r["openingOpen"].get<double>(), most, 1e-3);
  EXPECT_NEAR(r["openingClosed"].get<double>(), least, 1e-3);
  // The mouth region looks different open and closed.
  const double share = r["mouthDiffer"].get<double>() / r["mouthPixels"].get<double>();
  EXPECT_GT(share, 0.01) << r["mouthDiffer"] << " of " << r["mouthPixels"];
  // Offline, the .glb plays: its length is the sentence's, its morph targets the model's components.
  ASSERT_TRUE(r["offline"].is_object()) << result;
  EXPECT_EQ(r["offline"]["mode"], "offline");
  EXPECT_NEAR(r["offline"]["duration"].get<double>(), static_cast<double>(expected - 1) / 50.0, 0.021);
  EXPECT_EQ(r["offline"]["morphTargets"], t.model.pca.dim());
  // The lips come from the glb's extras, and the mouth opening is measured offline too.
  EXPECT_EQ(r["offline"]["lips"]["upper"], t.model.landmarks.upper_lip);
  EXPECT_EQ(r["offline"]["lips"]["lower"], t.model.landmarks.lower_lip);
  EXPECT_TRUE(r["offline"]["mouthOpening"].is_number());
  for (const char* png : {"viewer.png", "mouth-open.png", "mouth-closed.png", "offline.png"})
    EXPECT_GT(fs::file_size(artifacts / png), 1000u) << png;

  // The stalled page lost frames and was closed; it held up neither the browser nor the daemon.
  const clients::WebGatewayStats s = gateway.stats();
  EXPECT_GT(s.frames_dropped, 0);
  EXPECT_EQ(s.ws_closed_stalled, 1);
  EXPECT_EQ(s.frames_dropped_server, 0);
  for (const auto& st : daemon.Status().streams) {
    if (st.stream == "viewer") {
      EXPECT_EQ(st.dropped, 0);
    }
  }
  std::printf(
      "gateway: frame published -> sent to the page p50 %.0f us, p99 %.0f us, max %.0f us (%lld sends)\n",
      s.send_latency_p50_us, s.send_latency_p99_us, s.send_latency_max_us,
      static_cast<long long>(s.latency_samples));
  ::testing::Test::RecordProperty("gateway_send_p50_us", static_cast<int>(s.send_latency_p50_us));
  ::testing::Test::RecordProperty("gateway_send_p99_us", static_cast<int>(s.send_latency_p99_us));
  gateway.Stop();
}

// A model that is not a triangle mesh, streamed from a private daemon into the browser: every frame comes,
// the page measures the model's own lip distance, and its mouth region looks different open and closed.
// `dir` is the sentence's folder (audio.wav, labels.lab); the screenshots go to test-artifacts/`artifacts`.
void ExpectTheViewerDraws(const std::string& model_path, const std::string& dir,
                          const std::string& artifacts_name, const std::string& units) {
  const FaceModel model = LoadModel(model_path);
  const std::vector<float> audio = ReadAudioFile(dir + "audio.wav").samples;
  const LabelSequence labels = ReadLabelFile(dir + "labels.lab", test::DefaultInventory());
  SynthOptions so;
  so.causal = true;
  const Tracks offline = Synthesize(model, audio, &labels, test::DefaultInventory(), so);
  const std::int64_t expected = 1 + static_cast<std::int64_t>(audio.size()) / 320;
  Eigen::Index open = 0, closed = 0;
  double most = -1e9, least = 1e9;
  for (Eigen::Index i = 0; i < offline.rows(); ++i) {
    const double d = LipDistance(model.pca, Row(offline, i), model.lips());
    if (d > most) most = d, open = i;
    if (d < least) least = d, closed = i;
  }
  test::PrivateDaemon daemon(model_path);
  clients::WebGatewayOptions o;
  o.listen = "127.0.0.1:0";
  o.control = daemon.control;
  o.publish = daemon.publish;
  o.status_interval_s = 0.2;
  clients::WebGateway gateway(o);
  gateway.Start();
  const fs::path artifacts = fs::path(SPEECHMESH_ARTIFACT_DIR) / artifacts_name;
  fs::create_directories(artifacts);
  const ViewerRun run = RunViewerOnStream(gateway.url(), daemon, dir, "other", expected, Row(offline, open),
                                          Row(offline, closed), artifacts);
  ASSERT_EQ(run.status, 0) << run.output;
  ASSERT_FALSE(run.result.empty()) << run.output;
  const nlohmann::json r = nlohmann::json::parse(run.result);
  std::printf("viewer (%s): %s\n", artifacts_name.c_str(), run.result.substr(0, 400).c_str());
  EXPECT_EQ(r["frames"], expected);
  EXPECT_EQ(r["gaps"], 0);
  EXPECT_TRUE(r["errors"].empty()) << r["errors"].dump();
  EXPECT_EQ(r["modelSha256"], ModelChecksum(model_path));
  EXPECT_EQ(r["units"], units);  // what the overlay and the plot label the lip distance with
  EXPECT_NEAR(r["openingOpen"].get<double>(), most, 1e-3);
  EXPECT_NEAR(r["openingClosed"].get<double>(), least, 1e-3);
  const double share = r["mouthDiffer"].get<double>() / r["mouthPixels"].get<double>();
  EXPECT_GT(share, 0.005) << r["mouthDiffer"] << " of " << r["mouthPixels"];
  for (const char* png : {"viewer.png", "mouth-open.png", "mouth-closed.png"})
    EXPECT_GT(fs::file_size(artifacts / png), 1000u) << png;
  gateway.Stop();
}

// A landmark model (trained on two real clips' tracked faces) is drawn as the tracked face's contour and
// lips: it has no triangles.
TEST(WebViewer, ALandmarkModelIsDrawnAsTheTrackedFacesContourAndLips) {
  const std::string a = test::SharedData("real-video/many-speakers/retalking-5.mp4"),
                    b = test::SharedData("real-video/many-speakers/retalking-2.mp4");
  SPEECHMESH_REQUIRE_DATA(a);
  SPEECHMESH_REQUIRE_DATA(b);
  test::TempDir tmp;
  const std::string corpus = tmp / "faces", model_path = tmp / "faces.smm";
  const auto imported = test::ImportVideos(corpus, {{a, "p5"}, {b, "p2"}});
  ASSERT_EQ(imported.status, 0) << imported.out;
  const auto t = test::RunCommand(test::CliBinary() + " train --corpus " + corpus +
                                  " --exclude p2 --trees 8 --out " + model_path);
  ASSERT_EQ(t.status, 0) << t.out;
  ASSERT_TRUE(LoadModel(model_path).faces.empty());
  ExpectTheViewerDraws(model_path, corpus + "/sentences/p2/", "web_viewer_landmarks", "IOD");
}

// A blendshape model (trained on the demo rig's ARKit weights) is drawn as a schematic face whose mouth
// its jawOpen, mouthClose, funnel, pucker and stretch move.
TEST(WebViewer, ABlendshapeModelMovesASchematicFacesMouth) {
  test::TempDir tmp;
  const std::string corpus = tmp / "arkit", model_path = tmp / "arkit.smm";
  auto r =
      test::RunCommand(test::CliBinary() + " corpus synth --channels arkit --sentences 4 --out " + corpus);
  ASSERT_EQ(r.status, 0) << r.out;
  r = test::RunCommand(test::CliBinary() + " train --corpus " + corpus + " --exclude s004 --trees 8 --out " +
                       model_path);
  ASSERT_EQ(r.status, 0) << r.out;
  ASSERT_TRUE(LoadModel(model_path).is_channels());
  ExpectTheViewerDraws(model_path, corpus + "/sentences/s004/", "web_viewer_blendshapes", "weight");
}

}  // namespace
}  // namespace speechmesh
