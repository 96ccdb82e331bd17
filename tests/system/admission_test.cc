// Admission by measured load through the real daemon (daemon/admission.h). daemon.cost_factor makes each
// frame's synthesis dearer, as on a slower machine; it is set from the cost the daemon measured for the
// model here, so that a frame costs about the same (a few milliseconds) on any machine and build. The
// daemon must refuse the streams its threads' measurements leave no room for, shed its newest streams when
// the load rises after they were admitted, and serve the others completely.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/speech/audio.h"
#include "tests/support/daemon_util.h"
#include "tests/support/offline_reference.h"
#include "tests/support/trained_model.h"

namespace speechmesh {
namespace {

using test::ExpectMatchesOffline;
using test::Input;
using test::PrivateDaemon;

// The held-out sentence four times over (its labels moved along), so that streams outlast the daemon's
// decisions, which come once a second.
const Input& LongSentence() {
  static const Input in = [] {
    static test::TempDir dir;  // for the process's life
    const Input& one = test::HeldOutSentence();
    // Each copy starts where the previous one's audio and labels have both ended (the audio padded with
    // silence to the hop).
    double last_end = 0;
    {
      std::istringstream lines(test::ReadText(one.labels));
      double start = 0, end = 0;
      std::string phone;
      while (lines >> start >> end >> phone) last_end = std::max(last_end, end);
    }
    const auto copy_samples = static_cast<std::size_t>(
        std::ceil(std::max(last_end, static_cast<double>(one.samples.size()) / 16000.0) * 50.0) * 320.0);
    const double seconds = static_cast<double>(copy_samples) / 16000.0;
    std::vector<float> samples;
    std::ostringstream labels;
    labels.setf(std::ios::fixed);
    labels.precision(6);
    for (int k = 0; k < 4; ++k) {
      samples.insert(samples.end(), one.samples.begin(), one.samples.end());
      samples.resize(copy_samples * static_cast<std::size_t>(k + 1), 0.0f);
      std::istringstream lines(test::ReadText(one.labels));
      double start = 0, end = 0;
      std::string phone;
      while (lines >> start >> end >> phone)
        labels << start + k * seconds << ' ' << end + k * seconds << ' ' << phone << '\n';
    }
    const std::string wav = dir / "long.wav", lab = dir / "long.lab";
    WriteWavFile(wav, samples, 16000);
    test::WriteText(lab, labels.str());
    return test::Prepare(wav, lab);
  }();
  return in;
}

// Sets daemon.cost_factor so that one frame costs about `frame_us` here, by a reload, and waits for it.
// A reload measures the model's frame cost again (status: that cost x the factor, which is what the busy
// wait makes a frame cost), and one measurement may differ from the last on a busy machine: the factor is
// set again from each until the cost is within 10 % of `frame_us`.
void MakeFramesCost(PrivateDaemon& d, double frame_us) {
  protocol::DaemonStatus st = d.Status();
  ASSERT_GT(st.frame_cost_us, 0.0);
  const std::string config = test::ReadText(d.config);
  double factor = 1.0;
  for (int attempt = 0; attempt < 4 && std::abs(st.frame_cost_us / frame_us - 1.0) > 0.1; ++attempt) {
    factor = std::max(1.0, factor * frame_us / st.frame_cost_us);
    test::WriteText(d.config, config + "cost_factor = " + std::to_string(factor) + "\n");
    const std::int64_t reloads = st.reloads;
    d.Signal(SIGHUP);
    for (int i = 0; i < 200 && (st = d.Status()).reloads < reloads + 1; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    ASSERT_EQ(st.reloads, reloads + 1) << test::ReadText(d.log);
  }
  ASSERT_NEAR(st.frame_cost_us / frame_us, 1.0, 0.1) << "the frame cost after four reloads";
}

struct Offered {
  std::map<std::string, clients::SubscribeResult> frames;  // by stream
  std::map<std::string, std::string> refusals;             // the daemon's reason, by stream
};

// `n` streams of the long sentence at real time, joining `every` apart (at distinct phases of the 20 ms
// hop), each told of a refusal (then it stops). `during` runs once the last has joined.
Offered Feed(PrivateDaemon& d, int n, std::chrono::milliseconds every,
             const std::function<void()>& during = {}) {
  const Input& in = LongSentence();
  Offered run;
  std::mutex mu;
  clients::SubscribeOptions o;
  o.endpoint = d.publish;
  o.timeout_s = 120;
  o.idle_timeout_s = 4;
  o.quiet = true;
  std::vector<std::thread> feeders;
  std::thread starter;  // the streams join from here: Subscribe() receives meanwhile
  o.on_subscribed = [&] {
    starter = std::thread([&] {
      for (int i = 0; i < n; ++i) {
        if (i > 0) std::this_thread::sleep_for(every);
        std::lock_guard<std::mutex> lock(mu);
        feeders.emplace_back([&, i] {
          auto opt = test::ReplayOf(d, in, "s" + std::to_string(i));
          opt.speed = 1.0;
          opt.notices = d.publish;
          try {
            clients::Replay(opt);
          } catch (const Error& e) {
            std::lock_guard<std::mutex> lock(mu);
            run.refusals[opt.stream] = e.what();
          }
        });
      }
      if (during) during();
    });
  };
  const auto r = clients::Subscribe(o);
  starter.join();
  for (auto& f : feeders) f.join();
  for (const auto& f : r.frames) run.frames[f.stream].frames.push_back(f);
  return run;
}

TEST(MeasuredAdmission, StreamsBeyondTheMeasuredRoomAreRefusedWhileTheAdmittedAreServedWhole) {
  // One thread, its estimate generous (max_load 1.0: 20 ms / 2 ms = 10 streams), the rule's max_busy
  // 0.7: a 2 ms frame takes a tenth of the thread at 50 frames a second, so about 7 fit.
  PrivateDaemon d(test::SharedTrainedModel().model_path, "capacity = 0\nmax_load = 1.0\nmax_streams = 64\n");
  MakeFramesCost(d, 2000.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));  // a decision on the new cost's estimate
  const protocol::DaemonStatus at_start = d.Status();
  EXPECT_EQ(at_start.admission, "measured");
  EXPECT_GE(at_start.capacity_estimate, 5);  // 20 ms / about 2 ms
  EXPECT_LE(at_start.capacity_estimate, 20);
  const Offered run = Feed(d, 14, std::chrono::milliseconds(263));
  const protocol::DaemonStatus st = d.Status();
  // Every stream is one of three: served whole; refused at its start (no frame) with the capacity the
  // threads measured; or, admitted on the estimate before a measurement said otherwise, shed (its frames
  // in order up to there).
  std::int64_t whole = 0, refused = 0, shed = 0, measured_refusals = 0;
  double cheapest = 1.0;
  for (int i = 0; i < 14; ++i) {
    const std::string id = "s" + std::to_string(i);
    const auto why = run.refusals.find(id);
    const auto frames = run.frames.find(id);
    if (why == run.refusals.end()) {
      ++whole;
      ASSERT_NE(frames, run.frames.end()) << id;
      ExpectMatchesOffline(frames->second, LongSentence(), id);
      continue;
    }
    if (why->second.find("shed: the inference threads fell behind") != std::string::npos) {
      ++shed;
      ASSERT_NE(frames, run.frames.end()) << id << " was admitted before";
      for (std::size_t k = 0; k < frames->second.frames.size(); ++k)
        ASSERT_EQ(frames->second.frames[k].seq, static_cast<std::int64_t>(k)) << id;
      continue;
    }
    ++refused;
    EXPECT_EQ(frames, run.frames.end()) << id;
    ASSERT_NE(why->second.find("the daemon is at capacity: "), std::string::npos) << why->second;
    const auto takes = why->second.find("measured: a stream takes ");
    if (takes == std::string::npos) continue;  // refused on the estimate, before a measurement
    ++measured_refusals;
    long long cap = 0;
    double cost_pct = 0;
    ASSERT_EQ(std::sscanf(why->second.c_str() + why->second.find("at capacity: "),
                          "at capacity: %lld streams", &cap),
              1)
        << why->second;
    ASSERT_EQ(std::sscanf(why->second.c_str() + takes, "measured: a stream takes %lf %%", &cost_pct), 1)
        << why->second;
    // The capacity is no more than what that cost leaves at max_busy 0.7 (the reason rounds to 0.01 %).
    EXPECT_LE(static_cast<double>(cap), 70.0 / (cost_pct - 0.005)) << why->second;
    cheapest = std::min(cheapest, cost_pct / 100.0);
  }
  EXPECT_GE(whole, 3);
  EXPECT_GE(measured_refusals, 1) << "the threads' measurements refused some: " << test::ReadText(d.log);
  EXPECT_LE(static_cast<double>(whole), 0.7 / cheapest + 1.0);
  EXPECT_EQ(st.streams_refused, refused);
  EXPECT_EQ(st.streams_shed, shed);
}

TEST(MeasuredAdmission, WhenTheLoadRisesTheNewestStreamsAreShedAndTheOthersServedWhole) {
  // Eight cheap streams are admitted; then every frame becomes dear (5 ms: a quarter of the thread a
  // stream, two fit at max_busy 0.7), and the thread falls behind.
  PrivateDaemon d(test::SharedTrainedModel().model_path, "capacity = 0\nmax_streams = 64\n");
  const Offered run = Feed(d, 8, std::chrono::milliseconds(263), [&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    MakeFramesCost(d, 5000.0);
  });
  const protocol::DaemonStatus st = d.Status();
  std::vector<int> shed, kept;
  for (int i = 0; i < 8; ++i) {
    const std::string id = "s" + std::to_string(i);
    const auto why = run.refusals.find(id);
    if (why == run.refusals.end()) {
      kept.push_back(i);
      // Every frame, in order (their values change where the reload took over: the old synthesizer's
      // last frames have their future context zero-padded).
      ASSERT_TRUE(run.frames.count(id)) << id;
      const auto& frames = run.frames.at(id).frames;
      EXPECT_EQ(static_cast<std::int64_t>(frames.size()), LongSentence().frames) << id;
      for (std::size_t k = 0; k < frames.size(); ++k) {
        ASSERT_EQ(frames[k].seq, static_cast<std::int64_t>(k)) << id;
        EXPECT_FALSE(frames[k].degraded) << id << " frame " << k;
      }
      continue;
    }
    shed.push_back(i);
    EXPECT_NE(why->second.find("shed: the inference threads fell behind"), std::string::npos) << why->second;
    // What it sent before is served, in order.
    const auto f = run.frames.find(id);
    ASSERT_NE(f, run.frames.end()) << id << " was admitted before";
    for (std::size_t k = 0; k < f->second.frames.size(); ++k)
      ASSERT_EQ(f->second.frames[k].seq, static_cast<std::int64_t>(k)) << id;
  }
  ASSERT_FALSE(shed.empty()) << test::ReadText(d.log);
  ASSERT_FALSE(kept.empty());
  EXPECT_LT(kept.back(), shed.front()) << "the newest streams go first";
  EXPECT_EQ(st.streams_shed, static_cast<std::int64_t>(shed.size()));
  EXPECT_EQ(st.streams_refused, 0);
  EXPECT_NE(test::ReadText(d.log).find("shed ('s7'"), std::string::npos) << test::ReadText(d.log);
}

TEST(MeasuredAdmission, TheSpareStreamsAreBuiltForTheProducersWaitingForRoom) {
  // daemon.spare_streams 0: the spare thread builds only for the producers refused lately. 100 join at
  // once against a first step of at most 64 (the rule's), so some are refused; Feed()'s producers stop
  // when refused, so the spares built for them stay.
  PrivateDaemon d(test::SharedTrainedModel().model_path,
                  "capacity = 0\nmax_streams = 128\nspare_streams = 0\n");
  std::atomic<bool> done{false};
  std::int64_t most_spares = 0, most_refused = 0;
  std::thread poll([&] {
    while (!done.load()) {
      const protocol::DaemonStatus st = d.Status();
      most_spares = std::max(most_spares, st.spare_streams);
      most_refused = std::max(most_refused, st.streams_refused);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  const Offered run = Feed(d, 100, std::chrono::milliseconds(0));
  done.store(true);
  poll.join();
  ASSERT_GT(run.refusals.size(), 0u) << "a first step of 64 refuses some of 100";
  const protocol::DaemonStatus end = d.Status();
  EXPECT_GT(most_spares, 0) << "spares for the " << most_refused << " refused; capacity " << end.capacity
                            << " estimate " << end.capacity_estimate << " admitted "
                            << 100 - run.refusals.size() << "\n"
                            << test::ReadText(d.log);
  EXPECT_LE(most_spares, static_cast<std::int64_t>(run.refusals.size()));
  // The admitted ones are served whole.
  for (int i = 0; i < 100; ++i) {
    std::string id = "s";  // (not "s" + ...: GCC 12's -Wrestrict misfires on it here)
    id += std::to_string(i);
    if (run.refusals.count(id) != 0) continue;
    ASSERT_TRUE(run.frames.count(id)) << id;
    EXPECT_EQ(static_cast<std::int64_t>(run.frames.at(id).frames.size()), LongSentence().frames) << id;
  }
}

}  // namespace
}  // namespace speechmesh
