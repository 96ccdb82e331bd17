// Soak: long speech replayed as fast as the machine allows through the network source on 8 concurrent
// streams, against one private daemon. Resident memory must stay flat after warm-up (<= 5 % growth),
// every stream must get exactly its frames, in order, none degraded, and the counters must agree.
// Media per stream: SPEECHMESH_SOAK_MINUTES (default 5, the CI run; docs/reliability.md has the
// one-hour run).
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <map>
#include <zmq.hpp>

#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "tests/support/daemon_util.h"
#include "tests/support/trained_model.h"

namespace speechmesh {
namespace {

long RssKb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  }
  return -1;
}

TEST(Soak, EightStreamsOfLongSpeechAsFastAsPossible) {
  const char* env = std::getenv("SPEECHMESH_SOAK_MINUTES");
  const double minutes = env != nullptr ? std::atof(env) : 5.0;
  const auto& t = test::SharedTrainedModel();
  // Long speech: the demo sentences one after another, with their labels shifted to match.
  const Corpus c = Corpus::Open(t.corpus);
  std::vector<float> audio;
  std::string labels;
  const auto target = static_cast<std::size_t>(minutes * 60.0 * 16000.0);
  char buf[128];
  while (audio.size() < target) {
    for (std::size_t i = 0; i < c.size() && audio.size() < target; ++i) {
      const CorpusSentence s = c.Load(i, test::DefaultInventory(), 16000);
      // Whole hops only, so that every sentence starts on a frame boundary.
      const std::size_t n = s.audio.samples.size() / 320 * 320;
      const double offset = static_cast<double>(audio.size()) / 16000.0;
      for (const auto& l : s.labels.labels) {
        const double end = std::min(MicrosToSeconds(l.end), static_cast<double>(n) / 16000.0);
        if (MicrosToSeconds(l.start) >= end) continue;
        std::snprintf(buf, sizeof buf, "%.6f %.6f %s\n", offset + MicrosToSeconds(l.start), offset + end,
                      test::DefaultInventory().Name(l.phone).c_str());
        labels += buf;
      }
      audio.insert(audio.end(), s.audio.samples.begin(), s.audio.samples.begin() + static_cast<long>(n));
    }
  }
  test::PrivateDaemon d(t.model_path, "[publish]\nhwm = 1000000\n");
  const std::string wav = d.dir / "long.wav", lab = d.dir / "long.txt";
  WriteWavFile(wav, audio, 16000);
  test::WriteText(lab, labels);
  const std::int64_t expected = 1 + static_cast<std::int64_t>(audio.size()) / 320;
  constexpr int kStreams = 8;
  // A counting subscriber: seq continuity per stream, degraded frames.
  zmq::context_t ctx(1);
  zmq::socket_t sub(ctx, zmq::socket_type::sub);
  sub.set(zmq::sockopt::rcvhwm, 0);  // unlimited: the subscriber must not be the one that drops
  sub.set(zmq::sockopt::rcvtimeo, 200);
  sub.set(zmq::sockopt::subscribe, "frame.");
  sub.connect(d.publish);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  std::map<std::string, std::int64_t> next;
  std::int64_t gaps = 0, degraded = 0, frames = 0;
  std::atomic<bool> feeding{true};
  std::vector<std::thread> feeders;
  const auto t0 = std::chrono::steady_clock::now();
  for (int s = 0; s < kStreams; ++s) {
    feeders.emplace_back([&, s] {
      clients::ReplayOptions o;
      o.audio = wav;
      o.labels = lab;
      o.to = d.ingest;
      o.stream = "soak" + std::to_string(s);
      o.speed = 0.0;
      clients::Replay(o);
    });
  }
  std::thread joiner([&] {
    for (auto& f : feeders) f.join();
    feeding = false;
  });
  // RSS sampled once per 10 % of the frames; warm-up is the first 30 % (every stream's buffers and the
  // allocator's arenas reach their size), the sample at 30 % is the reference.
  std::vector<long> rss;
  std::int64_t next_sample = kStreams * expected / 10;
  zmq::message_t topic, payload;
  auto idle_since = std::chrono::steady_clock::now();
  while (frames < kStreams * expected) {
    if (!sub.recv(topic)) {
      if (!feeding && std::chrono::steady_clock::now() - idle_since > std::chrono::seconds(10)) break;
      continue;
    }
    idle_since = std::chrono::steady_clock::now();
    if (!sub.recv(payload)) continue;
    const auto f = protocol::DecodeFrame({static_cast<const std::uint8_t*>(payload.data()), payload.size()});
    auto it = next.find(f.stream);
    const std::int64_t want = it == next.end() ? 0 : it->second;
    if (f.seq != want) ++gaps;
    next[f.stream] = f.seq + 1;
    degraded += f.degraded;
    if (++frames >= next_sample) {
      rss.push_back(RssKb(d.pid()));
      next_sample += kStreams * expected / 10;
    }
  }
  joiner.join();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto st = d.Status();
  std::printf("soak: %d streams x %.1f min of speech = %lld frames in %.1f s (%.0f x real time); RSS",
              kStreams, minutes, static_cast<long long>(frames), seconds,
              kStreams * minutes * 60.0 / seconds);
  for (long r : rss) std::printf(" %ld", r / 1024);
  std::printf(" MiB\n");
  EXPECT_EQ(frames, kStreams * expected);
  EXPECT_EQ(gaps, 0);
  EXPECT_EQ(degraded, 0);
  ASSERT_EQ(st.streams.size(), static_cast<std::size_t>(kStreams));
  for (const auto& s : st.streams) {
    EXPECT_EQ(s.frames, expected) << s.stream;
    EXPECT_EQ(s.degraded, 0) << s.stream;
    EXPECT_EQ(s.overruns, 0) << s.stream;
    EXPECT_EQ(s.dropped, 0) << s.stream;
    EXPECT_EQ(s.protocol_errors, 0) << s.stream;
    EXPECT_EQ(s.labels_rejected, 0) << s.stream;
  }
  ASSERT_GE(rss.size(), 5u);
  const long ref = rss[2];
  const long peak = *std::max_element(rss.begin() + 3, rss.end());
  EXPECT_LE(static_cast<double>(peak), 1.05 * static_cast<double>(ref)) << "resident memory grew";
}

}  // namespace
}  // namespace speechmesh
