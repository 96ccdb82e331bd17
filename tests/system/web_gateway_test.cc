// speechmesh web, the gateway between the daemon and browsers: its routes (pure), its HTTP answers to good
// and bad requests, and, against a private daemon, the WebSocket: the model (again after a reload), every
// frame of the subscribed stream in order and byte for byte as the daemon published it, nothing of other
// streams, bad page messages counted, all of a burst through a queue of two to a page that keeps up, and a
// stalled page that does not hold up another.
#include "clients/web_gateway.h"

#include <sys/socket.h>
#include <sys/time.h>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>

#include "core/model/model_io.h"
#include "core/speech/audio.h"
#include "protocol/messages.h"
#include "tests/support/daemon_util.h"
#include "tests/support/trained_model.h"
#include "tests/support/web_page.h"

namespace speechmesh {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
namespace fs = std::filesystem;
using test::PrivateDaemon;

// A viewer folder with the files the gateway checks for, so these tests do not depend on npm.
struct FakeViewer {
  test::TempDir dir;
  FakeViewer() {
    for (const char* f : {"node_modules/three/build", "node_modules/three/examples/jsm/controls",
                          "node_modules/@msgpack/msgpack/dist.esm", "files/sub"})
      fs::create_directories(dir.path() / f);
    test::WriteText(dir / "index.html", "<!doctype html><title>viewer</title>");
    test::WriteText(dir / "viewer.js", "export const x = 1;\n");
    test::WriteText(dir / "package.json", "{}");
    test::WriteText(dir / "node_modules/three/build/three.module.js", "export const REVISION = '187';\n");
    test::WriteText(dir / "node_modules/three/examples/jsm/controls/OrbitControls.js", "export class O {}\n");
    test::WriteText(dir / "node_modules/three/package.json", "{}");
    test::WriteText(dir / "node_modules/@msgpack/msgpack/dist.esm/index.mjs", "export const decode = 0;\n");
    test::WriteText(dir / "files/sub/take.glb", "glTF....");
    test::WriteText(dir / "secret.txt", "not served");
  }
  clients::WebGatewayOptions Options() const {
    clients::WebGatewayOptions o;
    o.listen = "127.0.0.1:0";
    o.viewer_dir = dir.path().string();
    o.files_dir = (dir.path() / "files").string();
    o.status_interval_s = 0.2;
    return o;
  }
};

struct Response {
  int status = 0;
  std::string body, content_type;
};

Response Get(int port, const std::string& target, const std::string& host = "",
             http::verb verb = http::verb::get) {
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect({net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
  clients::ReceiveTimeout(s.native_handle(), 10);
  http::request<http::empty_body> req{verb, target, 11};
  req.set(http::field::host, host.empty() ? "127.0.0.1:" + std::to_string(port) : host);
  http::write(s, req);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  return {static_cast<int>(res.result_int()), res.body(), std::string(res[http::field::content_type])};
}

// Raw bytes in, the status line's code out (0 when the server closed without answering).
int RawRequest(int port, const std::string& bytes) {
  net::io_context ioc;
  tcp::socket s(ioc);
  s.connect({net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
  clients::ReceiveTimeout(s.native_handle(), 10);
  boost::system::error_code ec;
  net::write(s, net::buffer(bytes), ec);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res, ec);
  return ec ? 0 : static_cast<int>(res.result_int());
}

TEST(WebRoutes, MapTheViewerItsModulesAndFilesAndNothingElse) {
  const fs::path v = "/srv/viewer", f = "/srv/files";
  using R = clients::WebRoute;
  auto route = [&](const char* target) { return clients::RouteWebTarget(target, v, f); };
  EXPECT_EQ(route("/").file, v / "index.html");
  EXPECT_EQ(route("/?stream=mic&x=1").file, v / "index.html");
  EXPECT_EQ(route("/viewer/viewer.js").file, v / "viewer.js");
  EXPECT_EQ(route("/viewer/viewer.js").content_type, "text/javascript; charset=utf-8");
  EXPECT_EQ(route("/viewer/viewer.css").content_type, "text/css; charset=utf-8");
  EXPECT_EQ(route("/vendor/three/build/three.module.js").file,
            v / "node_modules/three/build/three.module.js");
  EXPECT_EQ(route("/vendor/three/examples/jsm/controls/OrbitControls.js").root, v / "node_modules/three");
  EXPECT_EQ(route("/vendor/msgpack/index.mjs").file, v / "node_modules/@msgpack/msgpack/dist.esm/index.mjs");
  EXPECT_EQ(route("/files/sub/take.glb").file, f / "sub/take.glb");
  EXPECT_EQ(route("/files/sub/take.glb").content_type, "model/gltf-binary");
  EXPECT_EQ(route("/files/a.wav").content_type, "audio/wav");
  EXPECT_EQ(route("/ws").kind, R::kWebSocket);
  EXPECT_EQ(route("/ws?x").kind, R::kWebSocket);
  EXPECT_EQ(route("/stats").kind, R::kStats);
  // Not the page's: its package.json, node_modules through /viewer/, other packages, other kinds of file.
  for (const char* t : {"/viewer/package.json", "/viewer/node_modules/three/build/three.module.js",
                        "/vendor/three/package.json", "/vendor/three/src/Three.js", "/vendor/ws/index.js",
                        "/secret.txt", "/favicon.ico"}) {
    EXPECT_EQ(route(t).kind, R::kNotFound) << t;
  }
  // Traversal and anything outside the plain characters: refused before the disk is looked at.
  for (const char* t :
       {"/files/../viewer/package.json", "/files/sub/../../etc/passwd", "/files/%2e%2e/x", "/files/.hidden",
        "/files//x", "/files/a b", "/vendor/three/build/../../../x.js", "/files/", "relative", ""}) {
    EXPECT_EQ(route(t).kind, R::kBadRequest) << t;
  }
  EXPECT_EQ(route(("/files/" + std::string(2000, 'a')).c_str()).kind, R::kBadRequest);
  // Without a files folder there is no /files/.
  EXPECT_EQ(clients::RouteWebTarget("/files/sub/take.glb", v, "").kind, R::kNotFound);
}

TEST(WebGateway, ServesThePageAndRefusesWhatItShouldNot) {
  FakeViewer viewer;
  clients::WebGatewayOptions o = viewer.Options();
  o.control = "tcp://127.0.0.1:" + std::to_string(test::FreePort());  // no daemon: HTTP works regardless
  o.publish = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
  clients::WebGateway g(o);
  g.Start();
  const int port = g.port();
  ASSERT_GT(port, 0);
  EXPECT_EQ(g.url(), "http://127.0.0.1:" + std::to_string(port) + "/");

  Response r = Get(port, "/");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.body, "<!doctype html><title>viewer</title>");
  EXPECT_EQ(r.content_type, "text/html; charset=utf-8");
  EXPECT_EQ(Get(port, "/vendor/three/build/three.module.js").body, "export const REVISION = '187';\n");
  EXPECT_EQ(Get(port, "/files/sub/take.glb").body, "glTF....");
  EXPECT_EQ(Get(port, "/viewer/package.json").status, 404);
  EXPECT_EQ(Get(port, "/files/missing.glb").status, 404);
  EXPECT_EQ(Get(port, "/files/../secret.txt").status, 400);
  EXPECT_EQ(Get(port, "/", "", http::verb::post).status, 405);
  EXPECT_EQ(Get(port, "/ws").status, 426);
  // A Host that is not this server (DNS rebinding) is refused; localhost's names are this server.
  EXPECT_EQ(Get(port, "/", "attacker.example:" + std::to_string(port)).status, 403);
  EXPECT_EQ(Get(port, "/", "localhost:" + std::to_string(port)).status, 200);
  // A header over the bound, and a request with a body: 400, connection closed.
  EXPECT_EQ(RawRequest(port, "GET / HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
                                 "\r\nX-Big: " + std::string(9000, 'a') + "\r\n\r\n"),
            400);
  EXPECT_EQ(RawRequest(port, "GET / HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
                                 "\r\nContent-Length: 5\r\n\r\nhello"),
            400);
  EXPECT_EQ(RawRequest(port, "NOT HTTP AT ALL\r\n\r\n"), 400);

  // WebSocket: a foreign Origin is refused; this server's and none (not a browser) are taken.
  clients::WebPage foreign(port, "http://attacker.example");
  EXPECT_FALSE(foreign.open());
  EXPECT_NE(foreign.error().find("declined"), std::string::npos) << foreign.error();
  clients::WebPage page(port, clients::GatewayOrigin(g));
  ASSERT_TRUE(page.open());
  clients::WebPage tool(port);
  ASSERT_TRUE(tool.open());
  // Bad messages from a page: counted, the connection stays (a malformed one) or is closed (oversized).
  page.Send("\x81\xa4type");                       // a map cut short
  page.Send(protocol::EncodeSay("hello"));         // another protocol's message
  page.Send(protocol::EncodeViewerSubscribe({}));  // fine: nothing
  tool.Send(std::string(5000, 'x'));
  EXPECT_EQ(tool.Read(), "");                       // closed
  const std::string gw = page.ReadType("gateway");  // still served: the gateway's clock once a second
  ASSERT_FALSE(gw.empty());

  // The first status request to no daemon times out (2 s).
  for (int i = 0; i < 50 && g.stats().control_failures == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const nlohmann::json stats = nlohmann::json::parse(Get(port, "/stats").body);
  EXPECT_EQ(stats["bad_page_messages"], 3);
  EXPECT_EQ(stats["ws_refused"], 1);
  EXPECT_EQ(stats["ws_accepted"], 2);
  EXPECT_EQ(stats["ws_open"], 1);
  EXPECT_FALSE(stats["daemon_reachable"]);
  EXPECT_GE(stats["control_failures"], 1);
  g.Stop();
}

TEST(WebGateway, StartUpErrorsNameWhatIsWrong) {
  FakeViewer viewer;
  clients::WebGatewayOptions o = viewer.Options();
  auto error = [&](clients::WebGatewayOptions opt) {
    return test::ErrorOf([&] { clients::WebGateway g(opt); });
  };
  o.listen = "0.0.0.0:0";
  EXPECT_NE(error(o).find("'0.0.0.0:0' is not loopback"), std::string::npos) << error(o);
  o.listen = "127.0.0.1:http";
  EXPECT_NE(error(o).find("the port is not"), std::string::npos) << error(o);
  o.listen = "127.0.0.1:0";
  o.viewer_dir = (viewer.dir.path() / "files").string();
  EXPECT_NE(error(o).find("index.html' is missing"), std::string::npos) << error(o);
  o = viewer.Options();
  o.files_dir = viewer.dir / "nowhere";
  EXPECT_NE(error(o).find("is not a directory"), std::string::npos) << error(o);
  // A port in use.
  clients::WebGateway first(viewer.Options());
  o = viewer.Options();
  o.listen = "127.0.0.1:" + std::to_string(first.port());
  EXPECT_NE(error(o).find("cannot listen on"), std::string::npos) << error(o);
}

// The daemon's replies and frames pass through unchanged.
struct Live {
  FakeViewer viewer;
  PrivateDaemon daemon;
  std::unique_ptr<clients::WebGateway> gateway;
  explicit Live(const std::string& model, const std::function<void(clients::WebGatewayOptions&)>& tweak = {})
      : daemon(model) {
    clients::WebGatewayOptions o = viewer.Options();
    if (tweak) tweak(o);
    o.control = daemon.control;
    o.publish = daemon.publish;
    gateway = std::make_unique<clients::WebGateway>(o);
    gateway->Start();
  }
  // Frames reach the gateway's subscription: a short warm-up stream, until the gateway has seen one.
  void WaitForFrames() {
    clients::ReplayOptions r;
    r.audio = test::SharedTrainedModel().corpus + "/sentences/s008/audio.wav";
    r.to = daemon.ingest;
    r.stream = "warmup";
    r.speed = 0.0;
    for (int i = 0; i < 50 && gateway->stats().frames_in == 0; ++i) {
      if (i % 10 == 0) clients::Replay(r);
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_GT(gateway->stats().frames_in, 0);
  }
};

clients::ReplayOptions Sentence(const PrivateDaemon& d, const std::string& stream, const std::string& name,
                                double speed) {
  const std::string dir = test::SharedTrainedModel().corpus + "/sentences/" + name + "/";
  clients::ReplayOptions r;
  r.audio = dir + "audio.wav";
  r.labels = dir + "labels.lab";
  r.to = d.ingest;
  r.stream = stream;
  r.speed = speed;
  return r;
}

// The page's frames until `expected` have come, each the next from seq 0: "" or what went wrong. A deadline
// ends the wait, as the read timeout cannot: the gateway sends its stream list every status interval.
std::string ReadEveryFrame(clients::WebPage& page, std::int64_t expected) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  std::int64_t next = 0;
  while (next < expected) {
    if (std::chrono::steady_clock::now() > deadline)
      return "30 s passed after " + std::to_string(next) + " frames";
    const std::string m = page.Read();
    if (m.empty()) return "the page read nothing after " + std::to_string(next) + " frames";
    if (protocol::DecodeReplyHeader(protocol::Bytes(m)).type != "frame") continue;
    const auto f = protocol::DecodeFrame(protocol::Bytes(m));
    if (f.seq != next) return "frame " + std::to_string(f.seq) + " came after " + std::to_string(next - 1);
    ++next;
  }
  return "";
}

TEST(WebGateway, APageGetsTheModelAndEveryFrameOfItsStreamAsTheDaemonPublishedIt) {
  const auto& t = test::SharedTrainedModel();
  test::TempDir dir;
  const std::string live = dir / "live.smm";
  fs::copy_file(t.model_path, live);
  Live l(live);
  clients::WebPage page(l.gateway->port(), clients::GatewayOrigin(*l.gateway));
  ASSERT_TRUE(page.open());
  const std::string model = page.ReadType("model");
  ASSERT_FALSE(model.empty());
  const protocol::ModelInfo info = protocol::DecodeModelReply(protocol::Bytes(model));
  EXPECT_EQ(info.sha256, ModelChecksum(live));
  EXPECT_EQ(model, clients::Request(l.daemon.control, protocol::EncodeModelRequest()));  // verbatim
  page.Subscribe({"one"});
  l.WaitForFrames();

  // Two streams at once; the page asked for one. A direct subscriber records what the daemon published.
  std::thread other([&] { clients::Replay(Sentence(l.daemon, "two", "s007", 0.0)); });
  const auto direct =
      test::Record(l.daemon, "one", 0, [&] { clients::Replay(Sentence(l.daemon, "one", "s008", 0.0)); });
  other.join();
  ASSERT_GT(direct.frames.size(), 50u);
  std::vector<protocol::FrameMsg> got;
  while (got.size() < direct.frames.size()) {
    const std::string m = page.Read();
    ASSERT_FALSE(m.empty()) << "after " << got.size() << " frames";
    if (protocol::DecodeReplyHeader(protocol::Bytes(m)).type != "frame") continue;
    got.push_back(protocol::DecodeFrame(protocol::Bytes(m)));
    ASSERT_EQ(got.back().stream, "one");
  }
  for (std::size_t i = 0; i < got.size(); ++i) {
    ASSERT_EQ(got[i].seq, static_cast<std::int64_t>(i));
    EXPECT_EQ(got[i].t_publish_ns, direct.frames[i].t_publish_ns);
    EXPECT_EQ(got[i].coeffs, direct.frames[i].coeffs);
    EXPECT_EQ(got[i].degraded, direct.frames[i].degraded);
  }
  // The stream list names both; the gateway's send latency was measured on every frame it sent.
  const std::string streams = page.ReadType("streams");
  ASSERT_FALSE(streams.empty());
  std::vector<std::string> names;
  for (const auto& s : protocol::DecodeViewerStreams(protocol::Bytes(streams))) names.push_back(s.stream);
  EXPECT_NE(std::find(names.begin(), names.end(), "one"), names.end());
  EXPECT_NE(std::find(names.begin(), names.end(), "two"), names.end());
  clients::WebGatewayStats s = l.gateway->stats();
  EXPECT_EQ(s.frames_sent, static_cast<std::int64_t>(got.size()));
  EXPECT_EQ(s.latency_samples, s.frames_sent);
  EXPECT_GT(s.send_latency_p50_us, 0.0);
  EXPECT_LE(s.send_latency_p50_us, s.send_latency_p99_us);
  EXPECT_EQ(s.frames_dropped, 0);
  EXPECT_EQ(s.model_fetches, 1);

  // A reload to another model file: the page gets the new model, by its sha256, once.
  FaceModel m = LoadModel(live);
  m.summary.seconds += 1.0;
  SaveModel(live, m);
  l.daemon.Signal(SIGHUP);
  const std::string second = page.ReadType("model");
  ASSERT_FALSE(second.empty());
  EXPECT_EQ(protocol::DecodeModelReply(protocol::Bytes(second)).sha256, ModelChecksum(live));
  EXPECT_NE(ModelChecksum(live), info.sha256);
  EXPECT_EQ(l.gateway->stats().model_fetches, 2);
}

// The daemon publishes a burst when it catches up (a replay as fast as it can go does nothing else): a page
// that reads must get all of it even with a queue of two, because the gateway lets each write finish
// between the frames it fans out rather than queueing the whole burst before the first write completes.
TEST(WebGateway, APageThatReadsGetsEveryFrameOfABurstThroughAQueueOfTwo) {
  const auto& t = test::SharedTrainedModel();
  Live l(t.model_path, [](clients::WebGatewayOptions& o) { o.client_queue = 2; });
  clients::WebPage page(l.gateway->port(), clients::GatewayOrigin(*l.gateway));
  ASSERT_TRUE(page.open());
  page.Subscribe({"burst"});
  ASSERT_FALSE(page.ReadType("model").empty());
  l.WaitForFrames();
  const std::int64_t before = l.gateway->stats().frames_in;
  const clients::ReplayOptions r = Sentence(l.daemon, "burst", "s008", 0.0);
  const std::int64_t expected = 1 + static_cast<std::int64_t>(ReadAudioFile(r.audio).samples.size()) / 320;
  std::thread feed([&] { clients::Replay(r); });
  const std::string failure = ReadEveryFrame(page, expected);
  feed.join();
  const clients::WebGatewayStats s = l.gateway->stats();
  ASSERT_TRUE(failure.empty()) << failure << " (gateway: " << s.frames_in - before << " frames in, "
                               << s.frames_dropped << " dropped at the page)";
  EXPECT_EQ(s.frames_dropped, 0);
  EXPECT_EQ(s.ws_closed_stalled, 0);
}

TEST(WebGateway, AStalledPageLosesFramesAndIsClosedWithoutHoldingUpAnother) {
  const auto& t = test::SharedTrainedModel();
  Live l(t.model_path, [](clients::WebGatewayOptions& o) {
    o.client_queue = 64;
    o.socket_send_buffer = test::kStalledPageSendBuffer;
    o.stall_close_s = 1.0;
  });
  // The stalled page: a tiny receive buffer, subscribed to everything, and it never reads.
  clients::WebPage stalled(l.gateway->port(), "", 2048);
  ASSERT_TRUE(stalled.open());
  stalled.Subscribe({"*"});
  clients::WebPage page(l.gateway->port(), clients::GatewayOrigin(*l.gateway));
  ASSERT_TRUE(page.open());
  page.Subscribe({"live"});
  const std::string model = page.ReadType("model");
  // The premise: the stalled page's first message, the model, does not fit in its socket's buffers (the
  // kernel doubles SO_SNDBUF), so its write never completes and the frames behind it queue.
  ASSERT_GT(model.size(), 2u * test::kStalledPageSendBuffer + 2048u);
  l.WaitForFrames();
  // Real-time pace, as a talker: the healthy page keeps up and must get every frame.
  const clients::ReplayOptions r = Sentence(l.daemon, "live", "s008", 1.0);
  std::thread feed([&] { clients::Replay(r); });
  const std::int64_t expected = 1 + static_cast<std::int64_t>(ReadAudioFile(r.audio).samples.size()) / 320;
  const std::string failure = ReadEveryFrame(page, expected);  // (the feeder is joined before any assertion)
  const clients::WebGatewayStats at_failure = l.gateway->stats();
  feed.join();
  ASSERT_TRUE(failure.empty()) << failure << " (gateway: " << at_failure.frames_in << " frames in, "
                               << at_failure.frames_sent << " sent, " << at_failure.frames_dropped
                               << " dropped at a page, " << at_failure.frames_dropped_server
                               << " at the server, " << at_failure.ws_closed_stalled << " stalled closed)";
  const clients::WebGatewayStats s = l.gateway->stats();
  EXPECT_GT(s.frames_dropped + s.ws_closed_stalled, 0);
  EXPECT_EQ(s.ws_closed_stalled, 1);  // a full queue for over a second
  EXPECT_EQ(s.ws_open, 1);
  EXPECT_EQ(s.frames_dropped_server, 0);
}

}  // namespace
}  // namespace speechmesh
