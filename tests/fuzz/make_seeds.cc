// Writes the seed corpora of the fuzz targets (tests/fuzz/corpus/<target>/): small valid inputs made
// with speechmesh's own writers, so that fuzzing starts from every format's real structure. Run it again
// when a format changes:  build/tests/fuzz_make_seeds tests/fuzz/corpus
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/base/text.h"
#include "core/face/mesh.h"
#include "core/model/face_model.h"
#include "core/model/model_io.h"
#include "core/speech/audio.h"
#include "core/speech/feature_config.h"
#include "daemon/config.h"
#include "protocol/messages.h"

namespace fs = std::filesystem;
using namespace speechmesh;

namespace {

void Put(const fs::path& dir, const std::string& name, const std::string& bytes) {
  fs::create_directories(dir);
  std::ofstream(dir / name, std::ios::binary) << bytes;
}

// A model small enough to fuzz: a 4-vertex face, D = 2, ridge regression on the default features.
FaceModel TinyModel() {
  const auto inv =
      PhonemeInventory::Load(SPEECHMESH_CONFIG_DIR "/phonemes.toml", SPEECHMESH_CONFIG_DIR "/phone-maps");
  FaceModel m;
  m.feature_set = "x";
  m.inventory.assign(inv.names().begin(), inv.names().end());
  m.inventory_name = inv.name();
  Eigen::VectorXf mean(12);
  mean << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, -1, 0;
  Eigen::MatrixXf basis = Eigen::MatrixXf::Zero(12, 2);
  basis(7, 0) = 1.0f;
  basis(10, 1) = 1.0f;
  m.pca = PcaModel(mean, basis, Eigen::Vector2d(1.0, 0.5), 2.0);
  const int dim = FeatureDim(m.features, inv.size());
  FeatureMatrix x = FeatureMatrix::Random(8, dim), y = FeatureMatrix::Random(8, 2);
  m.regressor = std::make_unique<RidgeRegression>(RidgeRegression::Train(x, y));
  m.lowpass = LowPassBank({4.0, 6.0}, 50.0);
  m.landmarks.upper_lip = 2;
  m.landmarks.lower_lip = 3;
  m.landmarks.mouth_left = 0;
  m.landmarks.mouth_right = 1;
  m.landmarks.chin = 3;
  m.faces = {{0, 1, 2}, {0, 2, 3}};
  m.neutral = Eigen::Vector2f(0.0f, 0.0f);
  m.closed_lip = 0.1;
  m.rest_lip = 2.0;
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_make_seeds OUT_DIR\n");
    return 2;
  }
  const fs::path out = argv[1];
  // protocol
  const fs::path p = out / "protocol";
  Put(p, "audio", protocol::EncodeAudio("s1", 16000, 0, std::vector<std::int16_t>{0, 100, -100, 32767}));
  Put(p, "audio-48k", protocol::EncodeAudio("mic.2", 48000, 7, std::vector<std::int16_t>(12, 5)));
  Put(p, "phonemes",
      protocol::EncodePhonemes({"s1", {{"sil", 0.0, 0.1}, {"p", 0.1, 0.18}, {"aa", 0.18, 0.3}}, 0.3}));
  Put(p, "end", protocol::EncodeEnd("s1"));
  Put(p, "say", protocol::EncodeSay("Bob paid me.", "en-us"));
  Put(p, "model-request", protocol::EncodeModelRequest());
  Put(p, "status-request", protocol::EncodeStatusRequest());
  Put(p, "error", protocol::EncodeError("nope"));
  protocol::FrameEncoder fe;
  const std::vector<float> c = {0.5f, -0.25f};
  const auto f = fe.Encode("s1", 3, 0.06, 1, 2, false, c);
  Put(p, "frame", std::string(f.data(), f.size()));
  const auto fc = fe.Encode("s1", 4, 0.08, 1, 2, false, c, 0.5f);
  Put(p, "frame-closure", std::string(fc.data(), fc.size()));
  protocol::StreamStatus st;
  st.stream = "s1";
  st.source = "network";
  Put(p, "stream-status", protocol::EncodeStreamStatus(st));
  protocol::DaemonStatus ds;
  ds.streams.push_back(st);
  Put(p, "daemon-status", protocol::EncodeDaemonStatus(ds));
  protocol::ModelInfo mi;
  mi.dim = 1;
  mi.vertices = 1;
  mi.mean = {0, 0, 0};
  mi.basis = {1, 0, 0};
  mi.faces = {{0, 0, 0}};
  mi.landmarks = {{"upper_lip", 0}};
  Put(p, "model-reply", protocol::EncodeModelReply(mi));
  // web: a page's WebSocket messages and the HTTP requests a browser sends the gateway
  const fs::path w = out / "web";
  protocol::ViewerSubscribe vs;
  vs.streams = {"default"};
  Put(w, "subscribe", protocol::EncodeViewerSubscribe(vs));
  vs.streams = {"mic-1", "s.2", "tts_a"};
  Put(w, "subscribe-three", protocol::EncodeViewerSubscribe(vs));
  Put(w, "subscribed", protocol::EncodeViewerSubscribe(vs, "subscribed"));
  vs.all = true;
  vs.streams.clear();
  Put(w, "subscribe-all", protocol::EncodeViewerSubscribe(vs));
  Put(w, "get.http", "GET /viewer/viewer.js?stream=default HTTP/1.1\r\nHost: 127.0.0.1:8090\r\n\r\n");
  Put(w, "get-index.http",
      "GET / HTTP/1.1\r\nHost: localhost:8090\r\nAccept: text/html\r\nConnection: keep-alive\r\n\r\n");
  Put(w, "get-vendor.http",
      "GET /vendor/three/examples/jsm/controls/OrbitControls.js HTTP/1.1\r\nHost: [::1]:8090\r\n\r\n");
  Put(w, "get-files.http",
      "GET /files/demo/s008.glb?x=1#y HTTP/1.1\r\nHost: 127.0.0.1:8090\r\nContent-Length: 0\r\n\r\n");
  Put(w, "head-stats.http", "HEAD /stats HTTP/1.0\r\nHost: 127.0.0.1:8090\r\n\r\n");
  Put(w, "traversal.http",
      "GET /files/../viewer/%2e%2e/./etc/passwd HTTP/1.1\r\nHost: 127.0.0.1:8090\r\n\r\n");
  Put(w, "upgrade.http",
      "GET /ws HTTP/1.1\r\nHost: 127.0.0.1:8090\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
      "Origin: http://127.0.0.1:8090\r\n\r\n");
  Put(w, "post-chunked.http",
      "POST /ws HTTP/1.1\r\nHost: 127.0.0.1:8090\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n");
  // model
  Put(out / "model", "tiny.smm", SerializeModel(TinyModel()));
  // config
  const daemon::DaemonConfig daemon_defaults;  // a named object: GCC 12 misreads the temporary
  Put(out / "config", "speechmeshd.toml", daemon::DaemonConfigSchema().ToToml(daemon_defaults));
  Put(out / "config", "features.toml", FeatureConfigToToml(FeatureConfig{}));
  Put(out / "config", "small.toml", "[source]\ntype = \"tts\"\n[stream]\nmax_label_wait_ms = 100.0\n");
  Put(out / "config", "set", "mfcc.hop_ms=10");
  // labels
  const fs::path l = out / "labels";
  Put(l, "htk.lab", "0 1000000 sil\n1000000 1800000 p\n1800000 3000000 aa\n3000000 5000000 m\n");
  Put(l, "plain.txt", "0.00 0.10 sil\n0.10 0.18 b\n0.18 0.30 iy\n");
  Put(l, "long.TextGrid",
      "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\nxmin = 0\nxmax = 0.3\ntiers? "
      "<exists>\nsize = 1\n"
      "item []:\n    item [1]:\n        class = \"IntervalTier\"\n        name = \"phones\"\n        xmin = "
      "0\n"
      "        xmax = 0.3\n        intervals: size = 2\n        intervals [1]:\n            xmin = 0\n"
      "            xmax = 0.1\n            text = \"sil\"\n        intervals [2]:\n            xmin = 0.1\n"
      "            xmax = 0.3\n            text = \"m\"\n");
  Put(l, "short.TextGrid",
      "File type = \"ooTextFile\"\nObject class = "
      "\"TextGrid\"\n\n0\n0.3\n<exists>\n1\n\"IntervalTier\"\n\"phones\"\n"
      "0\n0.3\n2\n0\n0.1\n\"sil\"\n0.1\n0.3\n\"p\"\n");
  Put(l, "align.json",
      "{\"words\": [{\"word\": \"map\", \"start\": 0.1, \"end\": 0.4, \"phones\": [{\"phone\": \"m_B\", "
      "\"duration\": 0.1}, {\"phone\": \"ae_I\", \"duration\": 0.1}, {\"phone\": \"p_E\", \"duration\": "
      "0.1}]}]}");
  // mesh
  Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  mesh.faces = {{0, 1, 2}, {0, 2, 3}};
  Put(out / "mesh", "tetra.obj", FormatObj(mesh));
  const fs::path tmp = fs::temp_directory_path() / "speechmesh-seeds";
  fs::create_directories(tmp);
  WritePly(tmp / "b.ply", mesh, true);
  WritePly(tmp / "a.ply", mesh, false);
  Put(out / "mesh", "binary.ply", ReadFileBytes(tmp / "b.ply", "ply"));
  Put(out / "mesh", "ascii.ply", ReadFileBytes(tmp / "a.ply", "ply"));
  const std::int64_t shape[] = {4, 3};
  std::vector<float> v(mesh.vertices.data(), mesh.vertices.data() + 12);
  Put(out / "mesh", "frame.npy", FormatNpy(shape, v));
  std::string vl;
  const std::uint32_t n = 4;
  vl.append(reinterpret_cast<const char*>(&n), 4);
  vl.append(reinterpret_cast<const char*>(v.data()), v.size() * 4);
  Put(out / "mesh", "frame.vl", vl);
  // audio
  std::vector<float> tone(800);
  for (std::size_t i = 0; i < tone.size(); ++i)
    tone[i] = 0.3f * static_cast<float>(std::sin(0.2 * static_cast<double>(i)));
  WriteWavFile(tmp / "t.wav", tone, 16000);
  Put(out / "audio", "tone16k.wav", ReadFileBytes(tmp / "t.wav", "wav"));
  WriteWavFile(tmp / "t8.wav", std::vector<float>(tone.begin(), tone.begin() + 400), 8000);
  Put(out / "audio", "tone8k.wav", ReadFileBytes(tmp / "t8.wav", "wav"));
  fs::remove_all(tmp);
  std::printf("seeds written under %s\n", out.c_str());
  return 0;
}
