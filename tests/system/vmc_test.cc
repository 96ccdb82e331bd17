// Avatar channels (core/face/mouth_channels.h) by hand, and the VMC bridge (clients/vmc.h) end to end: a
// private daemon, a sentence replayed in real time, and a liblo OSC server on loopback as the avatar app.
#include "clients/vmc.h"

#include <gtest/gtest.h>
#include <lo/lo.h>

#include <atomic>
#include <cstring>
#include <mutex>
#include <numeric>
#include <optional>
#include <stdexcept>
#include <thread>

#include "core/face/mouth_channels.h"
#include "daemon/config.h"
#include "tests/support/daemon_util.h"
#include "tests/support/offline_reference.h"

namespace speechmesh {
namespace {

// A neutral mouth 5 units wide (w0 = 5), lips 0.1 apart, chin 3 below the upper lip.
MouthPoints Neutral() {
  return {{0, 0, 0}, {0, -0.1f, 0}, {-2.5f, -0.05f, 0}, {2.5f, -0.05f, 0}, {0, -3, 0}};
}

std::vector<float> Weights(ChannelSet set, const MouthPoints& face) {
  std::vector<float> w(ChannelNames(set).size());
  MouthWeights(set, face, Neutral(), w);
  return w;
}

TEST(MouthChannels, TheDefaultSetIsTheModelsOwnKind) {
  EXPECT_EQ(DefaultAvatarChannels({}), ChannelSet::kVrm);  // a mesh or landmark model: visemes
  const std::vector<std::string> arkit = {"jawOpen", "mouthClose", "mouthFunnel"};
  EXPECT_EQ(DefaultAvatarChannels(arkit), ChannelSet::kArkit);  // a blendshape model: its own weights
  daemon::DaemonConfig c;
  EXPECT_EQ(c.vmc_channels, "auto");
  daemon::DaemonConfigSchema().ApplySetting("vmc.channels=auto", &c);
}

TEST(MouthChannels, HandComputedWeightsOfOpenRoundedAndClosedMouths) {
  EXPECT_EQ(ChannelNames(ChannelSet::kVrm).size(), 5u);
  EXPECT_EQ(ChannelNames(ChannelSet::kArkit)[0], "jawOpen");
  EXPECT_NE(test::ErrorOf([] { ParseChannelSet("visemes"); }).find("'visemes'"), std::string::npos);
  for (const auto set : {ChannelSet::kVrm, ChannelSet::kArkit}) {
    for (float w : Weights(set, Neutral())) EXPECT_EQ(w, 0.0f);  // silence shows nothing
  }
  // Lips 0.375 further apart (0.075 w0: o = 0.5) and the chin 0.425 lower (0.085 w0: j = 0.5).
  MouthPoints open = Neutral();
  open.lower_lip.y() -= 0.375f;
  open.chin.y() -= 0.425f;
  const auto a = Weights(ChannelSet::kArkit, open);  // jawOpen, mouthClose, funnel, pucker, stretch L/R, ...
  EXPECT_NEAR(a[0], 0.5, 1e-5);
  for (std::size_t i = 1; i < a.size(); ++i) EXPECT_NEAR(a[i], 0.0, 1e-5) << i;
  const auto v = Weights(ChannelSet::kVrm, open);  // A I U E O
  EXPECT_NEAR(v[0], 0.5, 1e-5);
  for (std::size_t i = 1; i < v.size(); ++i) EXPECT_NEAR(v[i], 0.0, 1e-5) << i;
  // The same opening, the corners 0.25 in (spread -0.05 w0: r = 0.5): rounded, O and U.
  MouthPoints round = open;
  round.mouth_left.x() += 0.125f;
  round.mouth_right.x() -= 0.125f;
  const auto vr = Weights(ChannelSet::kVrm, round);
  EXPECT_NEAR(vr[0], 0.25, 1e-5);  // A = o (1 - r)
  EXPECT_NEAR(vr[2], 0.25, 1e-5);  // U = (1 - o) r
  EXPECT_NEAR(vr[4], 0.25, 1e-5);  // O = o r
  const auto ar = Weights(ChannelSet::kArkit, round);
  EXPECT_NEAR(ar[2], 0.25, 1e-5);  // mouthFunnel = r o
  EXPECT_NEAR(ar[3], 0.25, 1e-5);  // mouthPucker = r (1 - o)
  // Lips together with the jaw dropped (a p, b or m): mouthClose = j - o = 0.5.
  MouthPoints closed = Neutral();
  closed.chin.y() -= 0.425f;
  closed.lower_lip.y() += 0.1f;  // the lips touch
  const auto ac = Weights(ChannelSet::kArkit, closed);
  EXPECT_NEAR(ac[0], 0.5, 1e-5);
  EXPECT_NEAR(ac[1], 0.5, 1e-5);
  // The corners 0.125 higher against the upper lip (lift 0.025 w0: m = 0.5): mouthSmile, and nothing else.
  MouthPoints lifted = Neutral();
  lifted.mouth_left.y() += 0.125f;
  lifted.mouth_right.y() += 0.125f;
  const auto as = Weights(ChannelSet::kArkit, lifted);
  ASSERT_EQ(as.size(), 10u);
  EXPECT_EQ(ChannelNames(ChannelSet::kArkit)[8], "mouthSmileLeft");
  EXPECT_NEAR(as[8], 0.5, 1e-5);
  EXPECT_NEAR(as[9], 0.5, 1e-5);
  for (std::size_t i = 0; i < 8; ++i) EXPECT_NEAR(as[i], 0.0, 1e-5) << i;
  // ... and read back from ARKit weights, the smile is the mean of the two.
  const std::vector<std::string> names(ChannelNames(ChannelSet::kArkit).begin(),
                                       ChannelNames(ChannelSet::kArkit).end());
  EXPECT_NEAR(MouthShapeOfArkit(names, as).smile, 0.5, 1e-5);
  // A wide mouth (corners 0.15 out: s = 1) with the lips apart: E; with them at rest: I. Weights stay in [0,
  // 1].
  MouthPoints wide = open;
  wide.mouth_left.x() -= 0.075f;
  wide.mouth_right.x() += 0.075f;
  EXPECT_NEAR(Weights(ChannelSet::kVrm, wide)[3], 0.5, 1e-5);
  MouthPoints smile = Neutral();
  smile.mouth_left.x() -= 0.5f;
  smile.mouth_right.x() += 0.5f;
  EXPECT_NEAR(Weights(ChannelSet::kVrm, smile)[1], 1.0, 1e-5);
}

// What the avatar app receives: every bundle's Val messages in order, then Apply.
struct Receiver {
  std::mutex mu;
  std::vector<std::pair<std::string, float>> pending;
  std::vector<std::vector<std::pair<std::string, float>>> frames;
  std::vector<std::int64_t> at_ns;
  std::int64_t malformed = 0;
};

int OnVal(const char*, const char* types, lo_arg** argv, int argc, lo_message, void* user) {
  auto* r = static_cast<Receiver*>(user);
  std::lock_guard<std::mutex> lock(r->mu);
  if (argc != 2 || std::string(types) != "sf") {
    ++r->malformed;
    return 0;
  }
  // liblo's arguments are packed at 4-byte offsets, below lo_arg's own alignment: read them as bytes.
  float value = 0.0f;
  std::memcpy(&value, static_cast<const void*>(argv[1]), sizeof value);
  r->pending.emplace_back(reinterpret_cast<const char*>(static_cast<const void*>(argv[0])), value);
  return 0;
}

int OnApply(const char*, const char*, lo_arg**, int, lo_message, void* user) {
  auto* r = static_cast<Receiver*>(user);
  std::lock_guard<std::mutex> lock(r->mu);
  r->frames.push_back(std::move(r->pending));
  r->pending.clear();
  r->at_ns.push_back(std::chrono::duration_cast<std::chrono::nanoseconds>(
                         std::chrono::steady_clock::now().time_since_epoch())
                         .count());
  return 0;
}

// The avatar app: a liblo UDP server on an ephemeral loopback port, served by its own thread into `rx`
// until Close() (or destruction).
class OscServer {
 public:
  explicit OscServer(Receiver* rx) : server_(lo_server_new_with_proto(nullptr, LO_UDP, nullptr)) {
    if (server_ == nullptr) throw std::runtime_error("liblo: cannot open a UDP server");
    lo_server_add_method(server_, "/VMC/Ext/Blend/Val", nullptr, OnVal, rx);
    lo_server_add_method(server_, "/VMC/Ext/Blend/Apply", "", OnApply, rx);
    serve_ = std::thread([this] {
      while (!stop_.load()) lo_server_recv_noblock(server_, 20);
    });
  }
  ~OscServer() { Close(); }
  int port() const { return lo_server_get_port(server_); }
  void Close() {
    if (server_ == nullptr) return;
    stop_.store(true);
    serve_.join();
    lo_server_free(server_);
    server_ = nullptr;
  }

 private:
  lo_server server_;
  std::atomic<bool> stop_{false};
  std::thread serve_;
};

// A VMC receiver on loopback gets one bundle per frame of the stream, at the stream's pace, with the
// channel set's names in order and weights in [0, 1]; the mouth opens less at the sentence's p, b and m
// than at its open vowels.
TEST(Vmc, AnAvatarAppOnLoopbackGetsEveryFramesWeights) {
  const auto& t = test::SharedTrainedModel();
  const test::Input& in = test::HeldOutSentence();
  test::PrivateDaemon d(t.model_path);
  const LabelSequence labels = ReadLabelFile(in.labels, test::DefaultInventory());
  // Unset (the default) is the model's own kind: a mesh model's VRM visemes.
  for (const std::optional<ChannelSet> asked :
       {std::optional<ChannelSet>{}, std::optional{ChannelSet::kVrm}, std::optional{ChannelSet::kArkit},
        std::optional{ChannelSet::kMeta}}) {
    const ChannelSet set = asked.value_or(ChannelSet::kVrm);
    Receiver rx;
    OscServer server(&rx);
    clients::VmcOptions o;
    o.endpoint = d.publish;
    o.control = d.control;
    o.stream = "avatar";
    o.port = server.port();
    o.channels = asked;
    o.count = in.frames;
    o.timeout_s = 60;
    o.quiet = true;
    std::thread feeder;
    o.on_subscribed = [&] {
      feeder = std::thread([&] {
        auto r = test::ReplayOf(d, in, "avatar");
        r.speed = 1.0;
        clients::Replay(r);
      });
    };
    const clients::VmcResult result = clients::RunVmc(o);
    if (feeder.joinable()) feeder.join();
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the last datagrams
    server.Close();
    const auto names = ChannelNames(set);
    EXPECT_EQ(result.frames, in.frames);
    EXPECT_EQ(result.bundles, in.frames);
    EXPECT_EQ(rx.malformed, 0);
    ASSERT_EQ(static_cast<std::int64_t>(rx.frames.size()), in.frames);
    for (const auto& f : rx.frames) {
      ASSERT_EQ(f.size(), names.size());
      for (std::size_t i = 0; i < f.size(); ++i) {
        EXPECT_EQ(f[i].first, names[i]);
        EXPECT_GE(f[i].second, 0.0f);
        EXPECT_LE(f[i].second, 1.0f);
      }
    }
    // Real-time pace: the bundles span (nearly) the sentence's length, not a burst.
    const double span_s = static_cast<double>(rx.at_ns.back() - rx.at_ns.front()) / 1e9;
    EXPECT_GT(span_s, 0.8 * 0.02 * static_cast<double>(in.frames - 1)) << span_s;
    // The mouth's opening channels: A + E + O (VRM), or jawOpen - mouthClose (ARKit: the lips' own).
    auto opening = [&](std::size_t k) {
      const auto& f = rx.frames[k];
      if (set == ChannelSet::kMeta) return f[10].second + f[11].second + f[13].second;  // aa + E + oh
      return set == ChannelSet::kVrm ? f[0].second + f[3].second + f[4].second : f[0].second - f[1].second;
    };
    double bilabial = 0.0, vowel = 0.0;
    int nb = 0, nv = 0;
    for (const PhoneLabel& l : labels.labels) {
      const auto k =
          static_cast<std::size_t>(std::llround(static_cast<double>(l.start + l.end) / 2.0 / 20000.0));
      if (k >= rx.frames.size()) continue;
      const std::string& name = test::DefaultInventory().Name(l.phone);
      if (test::DefaultInventory().IsBilabial(l.phone)) {
        bilabial += opening(k);
        ++nb;
      } else if (name == "aa" || name == "ae" || name == "ah" || name == "ao" || name == "aw" ||
                 name == "ay") {
        vowel += opening(k);
        ++nv;
      }
    }
    ASSERT_GT(nb, 0);
    ASSERT_GT(nv, 0);
    if (set == ChannelSet::kMeta) {
      // The daemon's frames name their phoneme: at the middle of every consonant of 40 ms or more, that
      // consonant's viseme (core/face/mouth_channels.h's table) is the one consonant viseme on, at 1 - o.
      int checked = 0;
      for (const PhoneLabel& l : labels.labels) {
        if (l.end - l.start < 40000) continue;
        const int v = MetaVisemeOf(test::DefaultInventory().Name(l.phone));
        const auto k =
            static_cast<std::size_t>(std::llround(static_cast<double>(l.start + l.end) / 2.0 / 20000.0));
        if (v < 1 || v > 9 || k >= rx.frames.size()) continue;
        for (int c = 1; c <= 9; ++c) {
          if (c == v) {
            EXPECT_GT(rx.frames[k][static_cast<std::size_t>(c)].second, 0.2f)
                << test::DefaultInventory().Name(l.phone) << " at frame " << k;
          } else {
            EXPECT_EQ(rx.frames[k][static_cast<std::size_t>(c)].second, 0.0f)
                << names[static_cast<std::size_t>(c)] << " during " << test::DefaultInventory().Name(l.phone);
          }
        }
        ++checked;
      }
      EXPECT_GE(checked, 5);
    }
    EXPECT_LT(bilabial / nb, vowel / nv) << "p/b/m " << bilabial / nb << ", open vowels " << vowel / nv;
    std::printf("%s: opening at p/b/m %.3f, at open vowels %.3f (%d, %d)\n",
                set == ChannelSet::kVrm ? "vrm" : (set == ChannelSet::kArkit ? "arkit" : "meta"),
                bilabial / nb, vowel / nv, nb, nv);
  }
}

// [vmc] enabled = true: the daemon itself sends the stream's frames to the avatar app, from a thread
// subscribed to its own PUB, here as Meta's visemes read from the frames' phonemes.
TEST(Vmc, TheDaemonsOwnVmcOutputSendsEveryFrameOfItsStream) {
  const auto& t = test::SharedTrainedModel();
  const test::Input& in = test::HeldOutSentence();
  Receiver rx;
  OscServer server(&rx);
  {
    test::PrivateDaemon d(t.model_path,
                          "[vmc]\nenabled = true\nto = \"127.0.0.1:" + std::to_string(server.port()) +
                              "\"\nstream = \"avatar\"\nchannels = \"meta\"\n");
    // The output's subscription is live within a status interval (100 ms) of the daemon's start.
    std::this_thread::sleep_for(std::chrono::milliseconds(1000));
    auto r = test::ReplayOf(d, in, "avatar");
    r.speed = 1.0;
    clients::Replay(r);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the last frames and datagrams
    {
      std::lock_guard<std::mutex> lock(rx.mu);
      ASSERT_EQ(static_cast<std::int64_t>(rx.frames.size()), in.frames) << d.Health();
    }
  }
  server.Close();
  const auto names = ChannelNames(ChannelSet::kMeta);
  EXPECT_EQ(rx.malformed, 0);
  int consonants = 0;  // FF .. RR: only the frames' phonemes can turn them on (PP could be the closure)
  for (const auto& f : rx.frames) {
    ASSERT_EQ(f.size(), names.size());
    for (std::size_t i = 0; i < f.size(); ++i) {
      EXPECT_EQ(f[i].first, names[i]);
      EXPECT_GE(f[i].second, 0.0f);
      EXPECT_LE(f[i].second, 1.0f);
    }
    for (std::size_t c = 2; c <= 9; ++c) consonants += f[c].second > 0.2f ? 1 : 0;
  }
  EXPECT_GT(consonants, 10) << "the frames' phonemes did not reach the output";
}

TEST(Vmc, TheDaemonsVmcSettingsAreCheckedAtLoad) {
  daemon::DaemonConfig c;
  for (const char* bad : {"vmc.to=nohost", "vmc.to=host:0", "vmc.to=host:70000", "vmc.to=:39539"}) {
    c = {};
    const std::string e = test::ErrorOf([&] {
      daemon::DaemonConfigSchema().ApplySetting(bad, &c);
      daemon::DaemonConfigSchema().ApplySetting("vmc.enabled=true", &c);
    });
    EXPECT_NE(e.find("'vmc.to'"), std::string::npos) << bad << ": " << e;
  }
  c = {};
  EXPECT_NE(test::ErrorOf([&] {
              daemon::DaemonConfigSchema().ApplySetting("vmc.channels=visemes", &c);
            }).find("vmc.channels"),
            std::string::npos);
  c = {};
  daemon::DaemonConfigSchema().ApplySetting("vmc.to=192.168.1.20:39540", &c);
  EXPECT_EQ(c.vmc_to, "192.168.1.20:39540");
  EXPECT_FALSE(c.vmc_enabled);
}

}  // namespace
}  // namespace speechmesh
