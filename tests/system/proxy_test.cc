// speechmesh proxy (proxy/proxy.h): the consistent-hash ring, the merged status, and three real daemons
// behind one proxy on loopback, one of them killed mid-run.
#include "proxy/proxy.h"

#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <set>
#include <thread>

#include "core/base/error.h"
#include "daemon/daemon.h"
#include "tests/support/daemon_util.h"
#include "tests/support/offline_reference.h"

namespace speechmesh {
namespace {

using daemon::HashRing;

std::vector<std::string> Keys(int n) {
  std::vector<std::string> k;
  for (int i = 0; i < n; ++i) k.push_back("stream-" + std::to_string(i));
  return k;
}

// A proxy on free loopback ports. A free port can be taken by another test's process (CTest runs two at
// once) before the proxy binds it; the proxy then throws "Address already in use", and is built again on
// other ports, up to five times.
std::unique_ptr<daemon::Proxy> ProxyOnFreePorts(daemon::ProxyOptions* o) {
  for (int attempt = 0;; ++attempt) {
    o->publish = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
    o->ingest = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
    o->control = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
    try {
      return std::make_unique<daemon::Proxy>(*o);
    } catch (const Error& e) {
      if (attempt == 4 || std::string(e.what()).find("Address already in use") == std::string::npos) throw;
    }
  }
}

// What ProxyOnFreePorts relies on: a proxy whose endpoint is taken says so, naming the endpoint.
TEST(Proxy, AnEndpointInUseIsNamedAtConstruction) {
  zmq::context_t ctx(1);
  zmq::socket_t holder(ctx, zmq::socket_type::pub);
  const std::string taken = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
  holder.bind(taken);
  daemon::ProxyOptions o;
  o.daemons.push_back({"tcp://127.0.0.1:1", "tcp://127.0.0.1:2", "tcp://127.0.0.1:3", ""});
  o.publish = taken;
  o.ingest = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
  o.control = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
  try {
    daemon::Proxy proxy(o);
    ADD_FAILURE() << "a taken endpoint was bound";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), "proxy: cannot bind '" + taken + "': Address already in use");
  }
}

TEST(HashRing, SpreadsKeysEvenlyAndAnAddedNodeTakesOnlyItsShare) {
  const std::vector<std::string> three = {"tcp://10.0.0.1:5571", "tcp://10.0.0.2:5571",
                                          "tcp://10.0.0.3:5571"};
  std::vector<std::string> four = three;
  four.push_back("tcp://10.0.0.4:5571");
  const HashRing r3(three), r4(four);
  const std::vector<bool> up3(3, true), up4(4, true);
  const auto keys = Keys(20000);
  std::vector<int> count(3, 0);
  int moved = 0, moved_elsewhere = 0;
  for (const std::string& k : keys) {
    const int a = r3.Owner(k, up3), b = r4.Owner(k, up4);
    ASSERT_GE(a, 0);
    ++count[static_cast<std::size_t>(a)];
    if (a != b) {
      ++moved;
      if (b != 3) ++moved_elsewhere;  // a key that moved went to the new node, nowhere else
    }
  }
  // Each node about a third (160 points each: within 15 % of it).
  for (int c : count) EXPECT_NEAR(c, 20000 / 3, 20000 / 3 * 0.15) << c;
  // A fourth node takes about a quarter of the keys, and only keys it now owns move.
  EXPECT_NEAR(moved, 20000 / 4, 20000 / 4 * 0.2);
  EXPECT_EQ(moved_elsewhere, 0);
}

TEST(HashRing, ANodeDownHandsOnlyItsOwnKeysToTheOthers) {
  const std::vector<std::string> nodes = {"a:1", "b:2", "c:3"};
  const HashRing ring(nodes);
  const std::vector<bool> all(3, true);
  const std::vector<bool> b_down = {true, false, true};
  int of_b = 0;
  for (const std::string& k : Keys(5000)) {
    const int before = ring.Owner(k, all), after = ring.Owner(k, b_down);
    ASSERT_NE(after, 1);
    if (before == 1) {
      ++of_b;
    } else {
      EXPECT_EQ(after, before) << k;  // nobody else's key moves
    }
  }
  EXPECT_GT(of_b, 1000);
  EXPECT_EQ(ring.Owner("x", {false, false, false}), -1);
  EXPECT_EQ(HashRing({}).Owner("x", {}), -1);
}

TEST(Proxy, ParsesABackendAndNamesWhatIsWrong) {
  const auto b = daemon::ParseBackend("tcp://h:1,tcp://h:2,ipc:///tmp/c");
  EXPECT_EQ(b.publish, "tcp://h:1");
  EXPECT_EQ(b.ingest, "tcp://h:2");
  EXPECT_EQ(b.control, "ipc:///tmp/c");
  for (const char* bad :
       {"tcp://h:1,tcp://h:2", "tcp://h:1,tcp://h:2,tcp://h:3,tcp://h:4", "tcp://h:1,h:2,tcp://h:3"}) {
    const std::string e = test::ErrorOf([&] { daemon::ParseBackend(bad); });
    EXPECT_NE(e.find(bad), std::string::npos) << e;
  }
  const std::string key(40, 'k');
  EXPECT_EQ(daemon::ParseBackend("tcp://h:1,tcp://h:2,tcp://h:3," + key).server_key, key);
  EXPECT_NE(test::ErrorOf([&] {
              daemon::ParseBackend("tcp://h:1,tcp://h:2,tcp://h:3,short");
            }).find("40 characters"),
            std::string::npos);
  daemon::ProxyOptions o;
  EXPECT_NE(test::ErrorOf([&] { daemon::Proxy p(o); }).find("no daemon"), std::string::npos);
  o.daemons.push_back(b);
  o.daemons.push_back(daemon::ParseBackend("tcp://h:1,tcp://h:2,tcp://h:3," + key));
  EXPECT_NE(test::ErrorOf([&] { daemon::Proxy p(o); }).find("some daemons have a CURVE key and some not"),
            std::string::npos);
  o.daemons.pop_back();
  o.publish = "tcp://0.0.0.0:0";
  EXPECT_NE(test::ErrorOf([&] { daemon::Proxy p(o); }).find("'tcp://0.0.0.0:0' is not a loopback address"),
            std::string::npos);
}

TEST(Proxy, MergesTheDaemonsStatusAndCountsTheSilentOnes) {
  protocol::DaemonStatus a, b, own;
  a.model_sha256 = b.model_sha256 = "abc";
  a.protocol_errors = 2;
  b.protocol_errors = 3;
  a.capacity = 100;
  b.capacity = 50;
  a.frame_cost_us = 9.0;
  b.frame_cost_us = 12.0;
  a.streams_refused = 1;
  a.spare_streams = 3;
  b.spare_streams = 5;
  a.inference_load = {0.5};
  b.inference_load = {0.25, 0.125};
  a.streams.resize(2);
  b.streams.resize(1);
  own.version = "proxy";
  own.protocol_errors = 1;
  own.streams_refused = 4;
  const auto m = daemon::MergeStatus({a, std::nullopt, b}, own);
  EXPECT_EQ(m.daemons, 3);
  EXPECT_EQ(m.daemons_up, 2);
  EXPECT_EQ(m.version, "proxy");
  EXPECT_EQ(m.model_sha256, "abc");
  EXPECT_EQ(m.protocol_errors, 6);
  EXPECT_EQ(m.spare_streams, 8);
  EXPECT_EQ(m.streams_refused, 5);
  EXPECT_EQ(m.capacity, 150);
  EXPECT_EQ(m.frame_cost_us, 12.0);
  EXPECT_EQ(m.inference_load, (std::vector<double>{0.5, 0.25, 0.125}));
  EXPECT_EQ(m.streams.size(), 3u);
  b.model_sha256 = "def";
  EXPECT_EQ(daemon::MergeStatus({a, b}, own).model_sha256, "mixed");
  // Through the wire and back: a daemon's reply has no daemons keys, the proxy's has both.
  const auto back = protocol::DecodeDaemonStatus(protocol::Bytes(protocol::EncodeDaemonStatus(m)));
  EXPECT_EQ(back.daemons, 3);
  EXPECT_EQ(back.daemons_up, 2);
  EXPECT_EQ(protocol::DecodeDaemonStatus(protocol::Bytes(protocol::EncodeDaemonStatus(a))).daemons, 0);
}

// Three daemons behind one proxy; nine streams replayed in real time through its ingest and recorded from
// its PUB. Mid-run the daemon serving the most streams is killed (SIGKILL). The other daemons' streams are
// complete, in order and equal to synth --causal; the killed daemon's streams move on their next message
// and go on to their last frame, their seq and media time running on, no frame twice.
TEST(Proxy, ThreeDaemonsOneKilledMidRunItsStreamsResumeOnTheOthers) {
  const auto& t = test::SharedTrainedModel();
  const test::Input& in = test::HeldOutSentence();
  std::vector<std::unique_ptr<test::PrivateDaemon>> daemons;
  daemon::ProxyOptions o;
  for (int i = 0; i < 3; ++i) {
    daemons.push_back(std::make_unique<test::PrivateDaemon>(t.model_path));
    o.daemons.push_back({daemons.back()->publish, daemons.back()->ingest, daemons.back()->control, ""});
  }
  const auto proxy_ptr = ProxyOnFreePorts(&o);
  daemon::Proxy& proxy = *proxy_ptr;
  proxy.Start();
  for (int i = 0; i < 200; ++i) {
    const auto up = proxy.stats().up;
    if (std::count(up.begin(), up.end(), true) == 3) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(proxy.stats().up, std::vector<bool>(3, true));

  constexpr int kStreams = 9;
  // The victim is the daemon that will serve the most streams: with all three up, a new stream goes to
  // its owner on the proxy's ring of the daemons' ingest endpoints. Known before the run, so the kill
  // lands at a fixed time into it (asking the daemons' status first took over a second under ASan in CI,
  // and the move came too late in the sentence to compare 30 frames after it).
  std::vector<std::string> ingests;
  for (const auto& b : o.daemons) ingests.push_back(b.ingest);
  const daemon::HashRing ring(ingests);
  std::vector<std::set<std::string>> held(3);
  for (int s = 0; s < kStreams; ++s) {
    const std::string id = "p" + std::to_string(s);
    held[static_cast<std::size_t>(ring.Owner(id, std::vector<bool>(3, true)))].insert(id);
  }
  const int victim =
      static_cast<int>(std::max_element(held.begin(), held.end(),
                                        [](const auto& x, const auto& y) { return x.size() < y.size(); }) -
                       held.begin());
  const std::set<std::string>& victim_streams = held[static_cast<std::size_t>(victim)];
  ASSERT_GE(victim_streams.size(), 1u);
  ASSERT_LT(victim_streams.size(), static_cast<std::size_t>(kStreams)) << "every stream on one daemon";
  clients::SubscribeOptions so;
  so.endpoint = o.publish;
  so.timeout_s = 120;
  so.idle_timeout_s = 3;
  so.quiet = true;
  std::vector<std::thread> feeders;
  std::thread killer;
  so.on_subscribed = [&] {
    for (int s = 0; s < kStreams; ++s) {
      feeders.emplace_back([&, s] {
        auto r = test::ReplayOf(o.ingest, in, "p" + std::to_string(s));
        // Slower than real time (2.5 s of wall time a media second), so that the kill lands early in the
        // sentence and the move leaves a second and more of it to compare: a SIGKILLed daemon's sockets
        // close only once the kernel has torn its memory down, and under ASan in CI the proxy saw the
        // disconnect 1.6 s after the kill (at real time the moves came at 2.2 s of the 3.4 s sentence,
        // leaving 6 to 9 frames after the settling second).
        r.speed = 0.4;
        clients::Replay(r);
      });
    }
    killer = std::thread([&] {
      // 0.4 s of media: the first frames are out, most of the sentence is to come.
      std::this_thread::sleep_for(std::chrono::milliseconds(1000));
      daemons[static_cast<std::size_t>(victim)]->Signal(SIGKILL);
    });
  };
  const clients::SubscribeResult r = clients::Subscribe(so);
  for (auto& f : feeders) f.join();
  killer.join();

  std::map<std::string, clients::SubscribeResult> per;
  for (const auto& f : r.frames) per[f.stream].frames.push_back(f);
  ASSERT_EQ(per.size(), static_cast<std::size_t>(kStreams));
  for (auto& [id, one] : per) {
    if (!victim_streams.count(id)) {
      test::ExpectMatchesOffline(one, in, "stream " + id + " (its daemon lived)");
      continue;
    }
    // Moved: frames before the kill from the victim, then from the next daemon from where the stream
    // resumed to its last frame; seq strictly rising, each frame at its seq's media time.
    const auto& f = one.frames;
    ASSERT_FALSE(f.empty()) << id;
    std::int64_t jumps = 0;
    for (std::size_t i = 0; i < f.size(); ++i) {
      EXPECT_NEAR(f[i].t_media, 0.02 * static_cast<double>(f[i].seq), 1e-9) << id;
      if (i > 0) {
        ASSERT_GT(f[i].seq, f[i - 1].seq) << id << ": a frame twice or out of order";
        if (f[i].seq != f[i - 1].seq + 1) ++jumps;
      }
    }
    // A victim that had published none of the stream's frames when it died (under TSan it can be that far
    // behind) leaves the stream's one gap at its start: its first frame is the new daemon's.
    const bool gap_first = f.front().seq > 0;
    EXPECT_LE(jumps + (gap_first ? 1 : 0), 1) << id << ": one gap at most, where it moved";
    EXPECT_EQ(f.back().seq, in.frames - 1) << id << ": the moved stream did not reach its end";
    // After the move the frames are whole again: the last second is complete.
    EXPECT_GE(static_cast<std::int64_t>(f.size()), in.frames / 3) << id;
    // And, once the new daemon has the stream's own audio and labels again, they are the offline path's
    // frames: compared from 1 s after the first resumed frame. (The killed daemon took with it the labels
    // sent ahead of the audio: an event that starts up to 500 ms after the move, and lasts, never reaches
    // the new daemon, and each frame's labels reach 140 ms around it.)
    std::int64_t resumed = f.front().seq;  // the first frame from the new daemon
    for (std::size_t i = 1; i < f.size(); ++i)
      if (f[i].seq != f[i - 1].seq + 1) resumed = f[i].seq;
    double diff = 0.0, ref = 0.0;
    int compared = 0;
    for (const auto& fr : f) {
      if (fr.seq < resumed + 50) continue;
      ++compared;
      for (int d = 0; d < in.offline.cols(); ++d) {
        const double o = in.offline(static_cast<Eigen::Index>(fr.seq), d);
        diff += (fr.coeffs[static_cast<std::size_t>(d)] - o) * (fr.coeffs[static_cast<std::size_t>(d)] - o);
        ref += o * o;
      }
    }
    // (Without the proxy's t0 the new daemon would start the stream at seq 0 again, which the order check
    // above refuses.)
    std::printf(
        "stream %s: moved at seq %lld, frames from 1 s later within %.3f %% (relative RMS) of offline\n",
        id.c_str(), static_cast<long long>(resumed), 100.0 * std::sqrt(diff / ref));
    EXPECT_GE(compared, 30) << id;
    EXPECT_LT(std::sqrt(diff / ref), 0.02) << id << " resumed at seq " << resumed;
  }
  const daemon::ProxyStats ps = proxy.stats();
  EXPECT_EQ(ps.moves, static_cast<std::int64_t>(victim_streams.size()));
  EXPECT_EQ(ps.up[static_cast<std::size_t>(victim)], false);
  EXPECT_EQ(ps.protocol_errors, 0);
  // The proxy's status: two daemons of three answer, and they hold every stream.
  const auto st = protocol::DecodeDaemonStatus(
      protocol::Bytes(clients::Request(o.control, protocol::EncodeStatusRequest())));
  EXPECT_EQ(st.daemons, 3);
  EXPECT_EQ(st.daemons_up, 2);
  std::set<std::string> listed;
  for (const auto& s : st.streams) listed.insert(s.stream);
  EXPECT_EQ(listed.size(), static_cast<std::size_t>(kStreams));
  EXPECT_EQ(st.model_sha256, daemons[static_cast<std::size_t>((victim + 1) % 3)]->Status().model_sha256);
  proxy.Stop();
}

// The `speechmesh proxy` command in front of two daemons that require CURVE (one key pair, the proxy
// their client; its own endpoints plain on loopback): a stream replayed through it arrives whole and equal
// to synth --causal, its status merges both daemons, and SIGTERM stops it with status 0.
// A stream the proxy itself refuses (its max_streams live) hears why on the proxy's PUB endpoint, as a
// daemon's refusal comes: the replay stops with the proxy's reason, and the refusal is counted.
TEST(Proxy, AStreamBeyondItsMaxStreamsIsToldWhyOnItsPublishEndpoint) {
  const auto& t = test::SharedTrainedModel();
  const test::Input& in = test::HeldOutSentence();
  test::PrivateDaemon d(t.model_path);
  daemon::ProxyOptions o;
  o.daemons.push_back({d.publish, d.ingest, d.control, ""});
  o.max_streams = 1;
  const auto proxy_ptr = ProxyOnFreePorts(&o);
  daemon::Proxy& proxy = *proxy_ptr;
  proxy.Start();
  // One live stream (a chunk, no end) fills the proxy.
  zmq::context_t ctx(1);
  zmq::socket_t push(ctx, zmq::socket_type::push);
  push.set(zmq::sockopt::linger, 200);
  push.connect(o.ingest);
  const std::vector<std::int16_t> pcm(320, 0);
  const std::string chunk = protocol::EncodeAudio("held", 16000, 0, pcm, 0.0);
  push.send(zmq::buffer(chunk), zmq::send_flags::none);
  for (int i = 0; i < 300 && proxy.stats().streams < 1; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(proxy.stats().streams, 1);
  auto second = test::ReplayOf(o.ingest, in, "second");
  second.notices = o.publish;
  std::string refusal;
  try {
    clients::Replay(second);
  } catch (const Error& e) {
    refusal = e.what();
  }
  EXPECT_EQ(refusal,
            "replay: the daemon refused stream 'second': the proxy has 1 live streams (its --max-streams)");
  EXPECT_GE(proxy.stats().refused, 1);
  EXPECT_EQ(proxy.stats().streams, 1);
  // Once the held stream ends there is room: the same id is served.
  const std::string end = protocol::EncodeEnd("held");
  push.send(zmq::buffer(end), zmq::send_flags::none);
  for (int i = 0; i < 300 && proxy.stats().streams > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  second.notices.clear();
  EXPECT_NO_THROW(clients::Replay(second));
  proxy.Stop();
}

TEST(Proxy, TheCommandServesTwoCurveDaemons) {
  const auto& t = test::SharedTrainedModel();
  const test::Input& in = test::HeldOutSentence();
  const auto [pub, sec] = daemon::CurveKeypair();
  std::vector<std::unique_ptr<test::PrivateDaemon>> daemons;
  std::vector<std::string> args = {test::CliBinary(), "proxy", "--server-key", pub};
  for (int i = 0; i < 2; ++i) {
    daemons.push_back(std::make_unique<test::PrivateDaemon>(
        t.model_path, "[security]\ncurve_secret_key = \"" + sec + "\"\n", /*wait=*/false));
    args.push_back("--daemon");
    args.push_back(daemons.back()->publish + "," + daemons.back()->ingest + "," + daemons.back()->control);
  }
  const std::string publish = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
  const std::string ingest = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
  const std::string control = "tcp://127.0.0.1:" + std::to_string(test::FreePort());
  args.insert(args.end(), {"--publish", publish, "--ingest", ingest, "--control", control});
  test::TempDir dir;
  const pid_t proxy = clients::SpawnProcess(args, dir / "proxy.log");
  protocol::DaemonStatus st;
  for (int i = 0; i < 100 && st.daemons_up < 2; ++i) {
    try {
      st = protocol::DecodeDaemonStatus(
          protocol::Bytes(clients::Request(control, protocol::EncodeStatusRequest(), 0.5)));
    } catch (const std::exception&) {
    }
    if (st.daemons_up < 2) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_EQ(st.daemons_up, 2) << test::ReadText(dir / "proxy.log");
  EXPECT_EQ(st.daemons, 2);
  EXPECT_EQ(st.version.rfind("proxy ", 0), 0u) << st.version;
  clients::SubscribeOptions so;
  so.endpoint = publish;
  so.stream = "curve";
  so.count = in.frames;
  so.timeout_s = 60;
  so.quiet = true;
  std::thread feeder;
  so.on_subscribed = [&] {
    feeder = std::thread([&] { clients::Replay(test::ReplayOf(ingest, in, "curve")); });
  };
  const auto r = clients::Subscribe(so);
  if (feeder.joinable()) feeder.join();
  test::ExpectMatchesOffline(r, in, "through the proxy to a CURVE daemon");
  // The model request goes to a daemon; say does not.
  EXPECT_EQ(
      protocol::DecodeModelReply(protocol::Bytes(clients::Request(control, protocol::EncodeModelRequest())))
          .dim,
      t.model.pca.dim());
  EXPECT_NE(protocol::DecodeReplyHeader(protocol::Bytes(clients::Request(control, protocol::EncodeSay("hi"))))
                .error.find("send say to a daemon"),
            std::string::npos);
  ::kill(proxy, SIGTERM);
  int status = 0;
  ::waitpid(proxy, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << test::ReadText(dir / "proxy.log");
  EXPECT_NE(test::ReadText(dir / "proxy.log").find("forwarded"), std::string::npos);
}

}  // namespace
}  // namespace speechmesh
