// Faults, each against a private daemon on loopback (or the real speechmesh tool): floods of bad
// messages and raw garbage on every port, misbehaving phoneme streams, corrupt models on SIGHUP, a
// killed or starved training run, and CURVE.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>

#include <filesystem>
#include <random>
#include <zmq.hpp>

#include "core/model/model_io.h"
#include "core/speech/labels.h"
#include "daemon/daemon.h"
#include "tests/support/daemon_util.h"
#include "tests/support/trained_model.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;
using test::PrivateDaemon;

std::string Dir() { return test::SharedTrainedModel().corpus + "/sentences/s008/"; }

std::int64_t FramesOf(const std::string& wav) {
  return 1 + static_cast<std::int64_t>(ReadAudioFile(wav).samples.size()) / 320;
}

int Port(const std::string& endpoint) { return std::stoi(endpoint.substr(endpoint.rfind(':') + 1)); }

// Raw bytes to a TCP port, as a peer that does not speak ZeroMQ would send them.
void SendRaw(int port, const std::string& bytes) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
    (void)::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
  }
  ::close(fd);
}

TEST(Fault, TenThousandBadMessagesAndRawGarbageWhileAStreamRunsAtFiftyFps) {
  PrivateDaemon d(test::SharedTrainedModel().model_path);
  const std::string wav = Dir() + "audio.wav", lab = Dir() + "labels.lab";
  const std::int64_t expected = FramesOf(wav);
  std::int64_t sent_ingest = 0, sent_control = 0;
  const auto r = test::Record(d, "live", expected, [&] {
    std::thread good([&] {
      clients::ReplayOptions o;
      o.audio = wav;
      o.labels = lab;
      o.to = d.ingest;
      o.stream = "live";
      o.speed = 1.0;  // real-time pace, while the flood goes on
      clients::Replay(o);
    });
    std::mt19937 rng(11);
    const std::string valid = protocol::EncodeAudio("x", 16000, 0, std::vector<std::int16_t>(160, 1));
    zmq::context_t ctx(1);
    zmq::socket_t push(ctx, zmq::socket_type::push);
    push.set(zmq::sockopt::linger, 5000);
    push.connect(d.ingest);
    for (int i = 0; i < 10000; ++i) {
      std::string m;
      switch (i % 5) {
        case 0:  // truncated
          m = valid.substr(0, rng() % valid.size());
          break;
        case 1:  // wrong version
          m = valid;
          m[m.find('\x01')] = '\x02';
          break;
        case 2:  // garbage
          m.resize(1 + rng() % 64);
          for (auto& ch : m) ch = static_cast<char>(rng());
          m[0] = static_cast<char>(0xc1);  // never valid msgpack
          break;
        case 3:  // oversized chunk
          m = protocol::EncodeAudio("x", 16000, 0, std::vector<std::int16_t>(48001));
          break;
        default:  // a bad stream id
          m = protocol::EncodeEnd("no/slashes");
      }
      push.send(zmq::buffer(m), zmq::send_flags::none);
      ++sent_ingest;
    }
    // Control: garbage requests, each answered with an error.
    for (int i = 0; i < 200; ++i) {
      std::string reply;
      try {
        reply = clients::Request(d.control, i % 2 ? std::string("\xc1\xc1") : protocol::EncodeEnd("x"));
      } catch (const std::exception& e) {
        ADD_FAILURE() << "control request " << i << ": " << e.what() << "\n" << test::ReadText(d.log);
        break;
      }
      EXPECT_EQ(protocol::DecodeReplyHeader(protocol::Bytes(reply)).type, "error");
      ++sent_control;
    }
    // Every bad message is counted, exactly.
    for (int i = 0; i < 100 && d.Status().protocol_errors < sent_ingest + sent_control; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    EXPECT_EQ(d.Status().protocol_errors, sent_ingest + sent_control);
    // Raw bytes that are not ZeroMQ to every bound port. libzmq drops such a peer at the handshake, or
    // (taking it for a ZeroMQ 1.0 peer) reads frames out of it that the decoders then reject: either
    // way the counters can only grow, and everything else goes on.
    for (const std::string* e : {&d.publish, &d.ingest, &d.control}) {
      for (int i = 0; i < 20; ++i) SendRaw(Port(*e), std::string(512, static_cast<char>(rng())));
    }
    good.join();
  });
  ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), expected);
  EXPECT_EQ(r.gaps, 0);
  for (std::size_t i = 0; i < r.frames.size(); ++i) ASSERT_EQ(r.frames[i].seq, static_cast<std::int64_t>(i));
  // At 50 fps: the media span of the frames equals the wall time they took (the replay is paced), give
  // or take the look-ahead.
  const double wall = static_cast<double>(r.frames.back().t_publish_ns - r.frames.front().t_publish_ns) / 1e9;
  EXPECT_NEAR(wall, r.frames.back().t_media - r.frames.front().t_media, 0.5);
  const auto st = d.Status();
  EXPECT_GE(st.protocol_errors, sent_ingest + sent_control);
  for (const auto& s : st.streams) {
    if (s.stream == "live") {
      EXPECT_EQ(s.protocol_errors, 0);
    }
  }
}

TEST(Fault, MisbehavingPhonemeStreamsFollowThePolicy) {
  PrivateDaemon d(test::SharedTrainedModel().model_path);
  const std::string wav = Dir() + "audio.wav";
  const std::vector<float> audio = ReadAudioFile(wav).samples;
  const LabelSequence labels = ReadLabelFile(Dir() + "labels.lab", test::DefaultInventory());
  const std::int64_t expected = 1 + static_cast<std::int64_t>(audio.size()) / 320;
  const auto r = test::Record(d, "bad-labels", expected, [&] {
    zmq::context_t ctx(1);
    zmq::socket_t push(ctx, zmq::socket_type::push);
    push.set(zmq::sockopt::linger, 5000);
    push.connect(d.ingest);
    auto event = [&](std::size_t i) {
      const auto& l = labels.labels[i];
      return protocol::PhonemeEventMsg{test::DefaultInventory().Name(l.phone), l.start / 1e6, l.end / 1e6};
    };
    std::int64_t seq = 0;
    const std::size_t half = labels.labels.size() / 2;
    for (std::size_t at = 0; at < audio.size(); at += 320) {
      const auto chunk = at / 320;
      if (chunk == 0) {
        // The first half in order, then the same events again (duplicates), an overlapping one, and
        // one out of order; the second half never arrives.
        protocol::PhonemesMsg pm{"bad-labels", {}, -1};
        for (std::size_t i = 0; i < half; ++i) pm.events.push_back(event(i));
        push.send(zmq::buffer(protocol::EncodePhonemes(pm)), zmq::send_flags::none);
        pm.events = {event(half - 1),
                     {"aa", labels.labels[half - 1].start / 1e6, labels.labels[half].end / 1e6},
                     event(0)};
        push.send(zmq::buffer(protocol::EncodePhonemes(pm)), zmq::send_flags::none);
      }
      std::vector<std::int16_t> pcm;
      for (std::size_t k = at; k < std::min(audio.size(), at + 320); ++k)
        pcm.push_back(static_cast<std::int16_t>(std::lrint(audio[k] * 32768.0)));
      push.send(zmq::buffer(protocol::EncodeAudio("bad-labels", 16000, seq++, pcm)), zmq::send_flags::none);
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    push.send(zmq::buffer(protocol::EncodeEnd("bad-labels")), zmq::send_flags::none);
  });
  ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), expected);
  EXPECT_EQ(r.gaps, 0);
  std::int64_t degraded = 0;
  for (const auto& f : r.frames) {
    degraded += f.degraded;
    for (float c : f.coeffs) ASSERT_TRUE(std::isfinite(c));
  }
  // The frames past the labels that came are degraded, the face moved on (it did not freeze).
  EXPECT_GT(degraded, 0);
  EXPECT_LT(degraded, expected);
  double moved = 0;
  for (std::size_t i = 1; i < r.frames.size(); ++i)
    for (std::size_t k = 0; k < r.frames[i].coeffs.size(); ++k)
      moved += std::abs(r.frames[i].coeffs[k] - r.frames[i - 1].coeffs[k]);
  EXPECT_GT(moved, 1.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto st = d.Status();
  ASSERT_EQ(st.streams.size(), 1u);
  EXPECT_EQ(st.streams[0].labels_rejected, 3);  // the duplicate, the overlapping one, the one out of order
  EXPECT_EQ(st.streams[0].degraded, degraded);
}

TEST(Fault, SighupWithABitFlippedModelKeepsTheOldOne) {
  const auto& t = test::SharedTrainedModel();
  test::TempDir dir;
  const std::string live = dir / "live.smm";
  std::string bytes = test::ReadText(t.model_path);
  test::WriteText(live, bytes);
  PrivateDaemon d(live);
  bytes[bytes.size() / 2] ^= 0x10;
  test::WriteText(live, bytes);
  d.Signal(SIGHUP);
  for (int i = 0; i < 50 && d.Status().reload_failures == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const auto st = d.Status();
  EXPECT_EQ(st.reload_failures, 1);
  EXPECT_EQ(st.model_sha256, ModelChecksum(t.model_path));
  // And it still serves.
  clients::ReplayOptions o;
  o.audio = Dir() + "audio.wav";
  o.labels = Dir() + "labels.lab";
  o.to = d.ingest;
  o.stream = "after";
  o.speed = 0;
  const auto r = test::Record(d, "after", FramesOf(o.audio), [&] { clients::Replay(o); });
  EXPECT_EQ(static_cast<std::int64_t>(r.frames.size()), FramesOf(o.audio));
}

int Shell(const std::string& cmd) {
  const int st = std::system(cmd.c_str());
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

TEST(Fault, AKilledOrStarvedTrainingRunNeverLeavesAPartialModel) {
  const auto& t = test::SharedTrainedModel();
  test::TempDir dir;
  const std::string out = dir / "model.smm";
  const std::string old = test::ReadText(t.model_path);
  test::WriteText(out, old);
  const std::string train = test::CliBinary() + " train --corpus " + t.corpus + " --trees 20 --out " + out;
  // A file-size limit smaller than the model (what a full disk does to the write): a clear error, and
  // the old model stays as it was.
  const int code = Shell("ulimit -f 64; " + train + " > " + (dir / "log.txt") + " 2>&1");
  EXPECT_EQ(code, 1) << test::ReadText(dir / "log.txt");
  EXPECT_NE(test::ReadText(dir / "log.txt").find(out), std::string::npos) << test::ReadText(dir / "log.txt");
  EXPECT_EQ(test::ReadText(out), old);
  // SIGKILL at several moments of the run: whatever is under the name is a whole, loadable model.
  for (const char* when : {"0.5", "1.5", "2.5", "4"}) {
    Shell("(" + train + " > /dev/null 2>&1 & p=$!; sleep " + when + "; kill -9 $p; wait $p) 2> /dev/null");
    EXPECT_NO_THROW(LoadModel(out)) << "killed after " << when << " s";
  }
}

TEST(Fault, WithCurveAClientWithoutTheServerKeyGetsNothing) {
  const auto& t = test::SharedTrainedModel();
  const auto [pub, sec] = daemon::CurveKeypair();
  PrivateDaemon d(t.model_path, "[security]\ncurve_secret_key = \"" + sec + "\"\n", /*wait=*/false);
  // Ready when a CURVE client gets an answer.
  bool ready = false;
  for (int i = 0; i < 50 && !ready; ++i) {
    try {
      clients::Request(d.control, protocol::EncodeStatusRequest(), 0.2, {pub});
      ready = true;
    } catch (const std::exception&) {
    }
  }
  ASSERT_TRUE(ready) << test::ReadText(d.log);
  // Without the key: control does not answer, ingest creates no stream, a subscriber sees no frame.
  EXPECT_THROW(clients::Request(d.control, protocol::EncodeStatusRequest(), 0.5), std::exception);
  clients::ReplayOptions o;
  o.audio = Dir() + "audio.wav";
  o.labels = Dir() + "labels.lab";
  o.to = d.ingest;
  o.stream = "plain";
  o.speed = 0;
  o.linger_ms = 0;  // nothing will ever be delivered
  o.send_timeout_ms = 1000;
  std::thread plain([&] {
    try {
      clients::Replay(o);
    } catch (const std::exception&) {
    }
  });
  clients::SubscribeOptions so;
  so.endpoint = d.publish;
  so.timeout_s = 2.0;
  so.quiet = true;
  const auto none = clients::Subscribe(so);
  plain.join();
  EXPECT_EQ(none.frames.size(), 0u);
  EXPECT_TRUE(protocol::DecodeDaemonStatus(
                  protocol::Bytes(clients::Request(d.control, protocol::EncodeStatusRequest(), 2.0, {pub})))
                  .streams.empty());
  // With the key: frames flow.
  o.stream = "secure";
  o.security.server_key = pub;
  o.linger_ms = 30000;
  so.stream = "secure";
  so.count = FramesOf(o.audio);
  so.timeout_s = 30;
  so.security.server_key = pub;
  std::thread feed;
  so.on_subscribed = [&] { feed = std::thread([&] { clients::Replay(o); }); };
  const auto r = clients::Subscribe(so);
  feed.join();
  EXPECT_EQ(static_cast<std::int64_t>(r.frames.size()), FramesOf(o.audio));
}

}  // namespace
}  // namespace speechmesh
