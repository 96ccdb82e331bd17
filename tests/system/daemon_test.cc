// speechmeshd end to end: a private daemon per test on loopback, recorded speech replayed into it, and
// what a subscriber receives checked against the offline path (`synth --causal`, the same core code).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>
#include <zmq.hpp>

#include "core/eval/evaluation.h"
#include "core/face/corpus.h"
#include "core/face/mesh.h"
#include "core/model/model_io.h"
#include "core/model/stream_synth.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "recognizers/live_synthesis.h"
#include "recognizers/phone_recognizer.h"
#include "tests/support/daemon_util.h"
#include "tests/support/offline_reference.h"
#include "tests/support/trained_model.h"

namespace speechmesh {
namespace {

namespace fs = std::filesystem;
using test::PrivateDaemon;
using test::Record;

using test::ExpectMatchesOffline;
using test::HeldOutSentence;
using test::Input;
using test::Prepare;
using test::ReplayOf;

TEST(Daemon, ReplayedSpeechEqualsSynthCausalAndTheMouthFollowsTheAudio) {
  const auto& t = test::SharedTrainedModel();
  PrivateDaemon d(t.model_path);
  const Input& in = HeldOutSentence();
  const auto r = Record(d, "s008", in.frames, [&] { clients::Replay(ReplayOf(d, in, "s008")); });
  ExpectMatchesOffline(r, in, "demo sentence");
  // Each frame carries its closure weight: above 0 on frames whose time is inside a labelled p, b or m,
  // 0 on frames more than the ramps (the model's spread_frames) and a frame away from every one.
  const LabelSequence labels = ReadLabelFile(in.labels, test::DefaultInventory());
  const Micros reach = (t.model.bilabial.spread_frames + 1) * 20000;
  int inside = 0, far = 0;
  for (const protocol::FrameMsg& f : r.frames) {
    const Micros tk = f.seq * 20000;
    bool in_one = false, near_one = false;
    for (const auto& l : labels.labels) {
      if (!test::DefaultInventory().IsBilabial(l.phone)) continue;
      in_one = in_one || (tk >= l.start && tk < l.end);
      near_one = near_one || (tk >= l.start - reach && tk <= l.end + reach);
    }
    if (in_one) {
      ++inside;
      EXPECT_GT(f.closure, 0.0f) << "frame " << f.seq << " is inside a p/b/m";
    } else if (!near_one) {
      ++far;
      EXPECT_EQ(f.closure, 0.0f) << "frame " << f.seq << " is far from every p/b/m";
    }
  }
  EXPECT_GT(inside, 0);
  EXPECT_GT(far, 0);
  // Mouth opening (lip distance) follows the loudness of the audio around each frame.
  std::vector<double> open, loud;
  for (std::size_t i = 0; i < r.frames.size(); ++i) {
    open.push_back(LipDistance(t.model.pca, r.frames[i].coeffs, t.model.lips()));
    double e = 0.0;
    const std::size_t c = i * 320;
    for (std::size_t k = c > 320 ? c - 320 : 0; k < std::min(in.samples.size(), c + 320); ++k)
      e += in.samples[k] * in.samples[k];
    loud.push_back(std::log(e + 1e-6));
  }
  const auto corr = [](const std::vector<double>& a, const std::vector<double>& b) {
    double ma = 0, mb = 0;
    for (std::size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
    ma /= a.size(), mb /= b.size();
    double sab = 0, saa = 0, sbb = 0;
    for (std::size_t i = 0; i < a.size(); ++i)
      sab += (a[i] - ma) * (b[i] - mb), saa += (a[i] - ma) * (a[i] - ma), sbb += (b[i] - mb) * (b[i] - mb);
    return sab / std::sqrt(saa * sbb);
  };
  const double c = corr(open, loud);
  std::printf("lip distance vs log energy: r = %.2f\n", c);
  EXPECT_GT(c, 0.3);
  const auto [code, seconds] = d.Stop();
  EXPECT_EQ(code, 0);
  EXPECT_LT(seconds, 1.0 * test::TimeScale());  // 1 s; more under a sanitizer
}

// A recording with known events: 600 ms of silence, a 200 ms tone burst, 400 ms of silence, then the
// held-out sentence, replayed at real-time pace into a daemon serving the default model (240 ms) and one
// trained for the low-latency budget (60 ms). From each frame's publication time and the replay's
// schedule: the audio that had been sent when frame k went out reaches at most D_k past t_k; D_k is never
// below the model's reported total (no frame before its look-ahead is in) and its median is within one
// frame of it. The burst moves the face, and the content does not lag the offline synthesis.
TEST(Daemon, RecordedStreamLatencyIsTheReportedTotalForEachProfile) {
  const auto& t = test::SharedTrainedModel();
  test::TempDir dir;
  const Input& sentence = HeldOutSentence();
  std::vector<float> audio(9600, 0.0f);
  for (int i = 0; i < 3200; ++i)
    audio.push_back(0.3f * static_cast<float>(std::sin(2.0 * 3.14159265 * 220.0 * i / 16000.0)));
  audio.insert(audio.end(), 6400, 0.0f);
  audio.insert(audio.end(), sentence.samples.begin(), sentence.samples.end());
  const std::string wav = dir / "events.wav", lab = dir / "events.lab";
  WriteWavFile(wav, audio, 16000);
  audio = ReadAudioFile(wav).samples;  // as 16-bit PCM, what the replay sends
  {
    // HTK labels (100 ns units): silence, "aa" over the burst, silence, then the sentence's shifted by 1.2 s.
    const LabelSequence l = ReadLabelFile(sentence.labels, test::DefaultInventory());
    std::string text = "0 6000000 sil\n6000000 8000000 aa\n8000000 12000000 sil\n";
    for (const auto& p : l.labels) {
      text += std::to_string((p.start + 1200000) * 10) + " " + std::to_string((p.end + 1200000) * 10) + " " +
              test::DefaultInventory().Name(p.phone) + "\n";
    }
    test::WriteText(lab, text);
  }
  const std::string low_path = dir / "low.smm";
  {
    TrainOptions o;
    o.forest.n_trees = 20;
    o.exclude = {"s008"};
    ApplyLatencyBudget(60.0, &o);
    SaveModel(low_path,
              TrainFaceModel(Corpus::Open(t.corpus), test::DefaultInventory(), o, {}, ThreadPoolFor(2)));
  }
  const LabelSequence labels = ReadLabelFile(lab, test::DefaultInventory());
  for (const auto& [path, expected_ms] :
       {std::pair<std::string, double>{t.model_path, 240.0}, {low_path, 60.0}}) {
    const FaceModel m = LoadModel(path);
    const Tracks offline = Synthesize(m, audio, &labels, test::DefaultInventory(), {});
    PrivateDaemon d(path);
    const protocol::ModelInfo info = protocol::DecodeModelReply(
        protocol::Bytes(clients::Request(d.control, protocol::EncodeModelRequest())));
    EXPECT_DOUBLE_EQ(info.lookahead_ms, expected_ms) << path;
    clients::ReplayOptions ro;
    ro.audio = wav;
    ro.labels = lab;
    ro.to = d.ingest;
    ro.stream = "events";
    ro.speed = 1.0;
    clients::ReplayResult replay;
    const std::int64_t frames = 1 + static_cast<std::int64_t>(audio.size()) / 320;
    const auto r = Record(d, "events", frames, [&] { replay = clients::Replay(ro); });
    ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), frames) << path;
    std::vector<double> delays_ms;
    double worst = 0.0;
    for (std::size_t i = 0; i < r.frames.size(); ++i) {
      const auto& f = r.frames[i];
      // Chunks out by t_publish: those whose send time start + j x 20 ms had come.
      const std::int64_t sent = (f.t_publish_ns - replay.start_ns) / 20000000 + 1;
      const double sent_until_ms = std::min<double>(static_cast<double>(sent) * 20.0, audio.size() / 16.0);
      if (sent_until_ms >= audio.size() / 16.0) break;  // the end: frames follow the last chunk at once
      delays_ms.push_back(sent_until_ms - f.t_media * 1000.0);
      for (int k = 0; k < offline.cols(); ++k) {
        worst = std::max(worst, std::abs(static_cast<double>(f.coeffs[static_cast<std::size_t>(k)]) -
                                         offline(static_cast<Eigen::Index>(i), k)));
      }
    }
    ASSERT_GT(delays_ms.size(), 100u);
    std::vector<double> sorted = delays_ms;
    std::sort(sorted.begin(), sorted.end());
    const double median = sorted[sorted.size() / 2];
    std::printf("%s: reported %.0f ms; measured delay min %.0f, median %.0f, max %.0f ms over %zu frames\n",
                path.c_str(), info.lookahead_ms, sorted.front(), median, sorted.back(), sorted.size());
    EXPECT_GE(sorted.front(), expected_ms) << path;
    EXPECT_LE(median, expected_ms + 20.0 + 5.0 * test::TimeScale()) << path;
    // The live face is the offline face: equal, so no lag either.
    EXPECT_LE(worst, 1e-4) << path;
    std::vector<double> live_open, offline_open;
    for (std::size_t i = 0; i < r.frames.size(); ++i) {
      live_open.push_back(LipDistance(m.pca, r.frames[i].coeffs, m.lips()));
      const Eigen::VectorXf row = offline.row(static_cast<Eigen::Index>(i)).transpose();
      offline_open.push_back(
          LipDistance(m.pca, {row.data(), static_cast<std::size_t>(row.size())}, m.lips()));
    }
    EXPECT_EQ(CrossCorrelationLagMs(offline_open, live_open, 50.0), 0.0) << path;
    // The burst (600-800 ms) opens the mouth beyond what the silence before it shows.
    double before = 0.0, during = 0.0;
    for (int k = 5; k < 25; ++k) before = std::max(before, live_open[static_cast<std::size_t>(k)]);
    for (int k = 30; k < 40; ++k) during = std::max(during, live_open[static_cast<std::size_t>(k)]);
    EXPECT_GT(during, before) << path;
  }
}

TEST(Daemon, ARealRecordingFromSharedData) {
  SPEECHMESH_REQUIRE_DATA(test::SharedData("cmu-arctic/arctic_a0009.wav"));
  const Input in = Prepare(test::SharedData("cmu-arctic/arctic_a0009.wav"),
                           test::SharedData("cmu-arctic/arctic_a0009_phone.lab"));
  PrivateDaemon d(test::SharedTrainedModel().model_path);
  const auto r = Record(d, "arctic", in.frames, [&] { clients::Replay(ReplayOf(d, in, "arctic")); });
  ExpectMatchesOffline(r, in, "arctic_a0009");
}

TEST(Daemon, ChunkSizesFromOneTo4800SamplesGiveIdenticalFrames) {
  PrivateDaemon d(test::SharedTrainedModel().model_path);
  const Input& in = HeldOutSentence();
  std::vector<std::vector<float>> first;
  for (int chunk : {1, 37, 320, 4800}) {
    const std::string id = "chunk" + std::to_string(chunk);
    auto opt = ReplayOf(d, in, id);
    opt.chunk_samples = chunk;
    const auto r = Record(d, id, in.frames, [&] { clients::Replay(opt); });
    ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), in.frames) << chunk;
    for (std::size_t i = 0; i < r.frames.size(); ++i) {
      if (first.size() < r.frames.size()) {
        first.push_back(r.frames[i].coeffs);
      } else {
        ASSERT_EQ(r.frames[i].coeffs, first[i]) << "chunk " << chunk << " frame " << i;
      }
    }
  }
}

// `n` streams <prefix>0 .. <prefix>n-1 of the same sentence replayed at once (4x real time) into the
// daemon: the frames each stream's subscriber got, by stream.
std::vector<clients::SubscribeResult> ReplayAtOnce(const PrivateDaemon& d, const Input& in,
                                                   const std::string& prefix, int n) {
  clients::SubscribeOptions o;
  o.endpoint = d.publish;
  o.count = n * in.frames;
  o.timeout_s = 60;
  o.quiet = true;
  std::vector<std::thread> feeders;
  o.on_subscribed = [&] {
    for (int s = 0; s < n; ++s) {
      feeders.emplace_back([&, s] {
        auto opt = ReplayOf(d, in, prefix + std::to_string(s));
        opt.speed = 4.0;
        clients::Replay(opt);
      });
    }
  };
  const auto r = clients::Subscribe(o);
  for (auto& f : feeders) f.join();
  std::vector<clients::SubscribeResult> per(static_cast<std::size_t>(n));
  for (const auto& f : r.frames) {
    EXPECT_EQ(f.stream.rfind(prefix, 0), 0u) << f.stream;
    if (f.stream.rfind(prefix, 0) != 0) continue;
    per[static_cast<std::size_t>(std::stoi(f.stream.substr(prefix.size())))].frames.push_back(f);
  }
  return per;
}

TEST(Daemon, ServesManyStreamsAtOnceEachWithItsOwnState) {
  PrivateDaemon d(test::SharedTrainedModel().model_path);
  const Input& in = HeldOutSentence();
  const auto per = ReplayAtOnce(d, in, "many", 4);
  for (int s = 0; s < 4; ++s)
    ExpectMatchesOffline(per[static_cast<std::size_t>(s)], in, "stream " + std::to_string(s));
}

// Streams taken from the spares the daemon builds ahead (daemon.spare_streams) and streams built as their
// first message comes give the frames synth --causal gives; the spares are rebuilt as they are taken, up
// to the room left under daemon.max_streams.
TEST(Daemon, StreamsFromTheSparesAndStreamsBuiltOnArrivalGiveTheSameFrames) {
  const Input& in = HeldOutSentence();
  for (int spares : {0, 3}) {
    PrivateDaemon d(test::SharedTrainedModel().model_path,
                    "spare_streams = " + std::to_string(spares) + "\nmax_streams = 5\n");
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (d.Status().spare_streams < spares && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    ASSERT_EQ(d.Status().spare_streams, spares);
    const auto per = ReplayAtOnce(d, in, "spare", 4);
    for (int s = 0; s < 4; ++s) {
      ExpectMatchesOffline(per[static_cast<std::size_t>(s)], in,
                           std::to_string(spares) + " spares, stream " + std::to_string(s));
    }
    // Four of five streams taken: room for one spare.
    const std::int64_t left = std::min(spares, 1);
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (d.Status().spare_streams != left && std::chrono::steady_clock::now() < until)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    EXPECT_EQ(d.Status().spare_streams, left) << spares << " spares";
  }
}

TEST(Daemon, StreamsShardedOverTwoInferenceThreadsStayInOrderAndBitIdentical) {
  // Five streams of the same sentence on two threads (three on one, two on the other): each stream's
  // frames complete and in order, as synth --causal gives them, and the same bits whichever thread ran it.
  PrivateDaemon d(test::SharedTrainedModel().model_path, "inference_threads = 2\n");
  const Input& in = HeldOutSentence();
  constexpr int kStreams = 5;
  const auto per = ReplayAtOnce(d, in, "shard", kStreams);
  for (int s = 0; s < kStreams; ++s) {
    ExpectMatchesOffline(per[static_cast<std::size_t>(s)], in, "stream " + std::to_string(s));
    for (std::size_t i = 0; i < per[0].frames.size() && s > 0; ++i) {
      ASSERT_EQ(per[static_cast<std::size_t>(s)].frames[i].coeffs, per[0].frames[i].coeffs)
          << "stream " << s << " frame " << i;
    }
  }
  const protocol::DaemonStatus st = d.Status();
  ASSERT_EQ(st.inference_load.size(), 2u);
  for (double load : st.inference_load) {
    EXPECT_GE(load, 0.0);
    EXPECT_LE(load, 1.0);
  }
  EXPECT_EQ(st.streams_refused, 0);
}

TEST(Daemon, AStreamBeyondCapacityIsRefusedAndCountedWhileTheAdmittedOnesAreServed) {
  PrivateDaemon d(test::SharedTrainedModel().model_path, "capacity = 2\n");
  const Input& in = HeldOutSentence();
  clients::SubscribeOptions o;
  o.endpoint = d.publish;
  o.count = 2 * in.frames;
  o.timeout_s = 60;
  o.quiet = true;
  std::vector<std::thread> feeders;
  std::string refusal;
  o.on_subscribed = [&] {
    for (const char* id : {"first", "second"}) {
      feeders.emplace_back([&, id] {
        auto opt = ReplayOf(d, in, id);
        opt.speed = 2.0;
        clients::Replay(opt);
      });
    }
    // The third comes once both are admitted, and is refused: twice over, counted once. The first time
    // its producer listens on the daemon's PUB socket and hears why; the second time it does not listen.
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    auto third = ReplayOf(d, in, "third");
    third.speed = 0.0;
    third.notices = d.publish;
    try {
      clients::Replay(third);
    } catch (const Error& e) {
      refusal = e.what();
    }
    third.notices.clear();
    clients::Replay(third);
  };
  const auto r = clients::Subscribe(o);
  for (auto& f : feeders) f.join();
  std::map<std::string, clients::SubscribeResult> per;
  for (const auto& f : r.frames) per[f.stream].frames.push_back(f);
  EXPECT_EQ(per.count("third"), 0u);
  ExpectMatchesOffline(per["first"], in, "first");
  ExpectMatchesOffline(per["second"], in, "second");
  const protocol::DaemonStatus st = d.Status();
  EXPECT_EQ(st.capacity, 2);
  EXPECT_EQ(st.streams_refused, 1);
  EXPECT_NE(
      test::ReadText(d.log).find("stream 'third' refused: the daemon is at capacity: 2 streams admitted"),
      std::string::npos)
      << test::ReadText(d.log);
  EXPECT_EQ(refusal,
            "replay: the daemon refused stream 'third': the daemon is at capacity: 2 streams admitted "
            "(daemon.capacity)");
  // Both ended: a new stream is admitted again.
  const auto again = Record(d, "fourth", in.frames, [&] { clients::Replay(ReplayOf(d, in, "fourth")); });
  ExpectMatchesOffline(again, in, "after the others ended");
}

TEST(Daemon, TheMeasuredCapacityStartsFromTheModelsCostPerFrame) {
  PrivateDaemon d(test::SharedTrainedModel().model_path,
                  "inference_threads = 2\nmax_load = 0.25\nmax_streams = 4096\n");
  const protocol::DaemonStatus st = d.Status();
  ASSERT_GT(st.frame_cost_us, 0.0);
  EXPECT_EQ(st.admission, "measured");
  // The estimate: max_load x threads x one 20 ms hop / the cost of one frame, at most max_streams.
  const auto expected =
      std::min<std::int64_t>(4096, static_cast<std::int64_t>(0.25 * 2 * 20000.0 / st.frame_cost_us));
  EXPECT_LT(expected, 4096) << "the bound, not the cost, decided";
  EXPECT_NEAR(static_cast<double>(st.capacity_estimate),
              static_cast<double>(std::max<std::int64_t>(1, expected)), 1.0);
  // Admitted at first: its first step (64), or the estimate when smaller; measurements decide after.
  EXPECT_EQ(st.capacity, std::min<std::int64_t>(64, st.capacity_estimate));
  std::printf("measured: one frame %.1f us, estimate %lld streams on 2 threads at max_load 0.25\n",
              st.frame_cost_us, static_cast<long long>(st.capacity_estimate));
}

TEST(Daemon, AudioPausingForHalfASecondResumesWithoutDrift) {
  PrivateDaemon d(test::SharedTrainedModel().model_path);
  const Input& in = HeldOutSentence();
  const auto r = Record(d, "pause", in.frames, [&] {
    // The first half, a 500 ms silence on the wire, then the rest: the same frames as without the pause.
    zmq::context_t ctx(1);
    zmq::socket_t push(ctx, zmq::socket_type::push);
    push.set(zmq::sockopt::linger, 2000);
    push.connect(d.ingest);
    const LabelSequence l = ReadLabelFile(in.labels, test::DefaultInventory());
    protocol::PhonemesMsg pm{"pause", {}, -1};
    for (const auto& x : l.labels)
      pm.events.push_back({test::DefaultInventory().Name(x.phone), x.start / 1e6, x.end / 1e6});
    push.send(zmq::buffer(protocol::EncodePhonemes(pm)), zmq::send_flags::none);
    std::int64_t seq = 0;
    for (std::size_t at = 0; at < in.samples.size(); at += 320) {
      if (at == in.samples.size() / 640 * 320) std::this_thread::sleep_for(std::chrono::milliseconds(500));
      std::vector<std::int16_t> pcm;
      for (std::size_t k = at; k < std::min(in.samples.size(), at + 320); ++k)
        pcm.push_back(static_cast<std::int16_t>(std::lrint(in.samples[k] * 32768.0)));
      push.send(zmq::buffer(protocol::EncodeAudio("pause", 16000, seq++, pcm)), zmq::send_flags::none);
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    push.send(zmq::buffer(protocol::EncodeEnd("pause")), zmq::send_flags::none);
  });
  ExpectMatchesOffline(r, in, "with a pause");
}

TEST(Daemon, LabelsThatNeverArriveDegradeButNeverFreezeTheFace) {
  // No recogniser: network audio without phoneme messages brings no labels at all.
  PrivateDaemon d(test::SharedTrainedModel().model_path, "[recognizer]\nmode = \"off\"\n");
  const Input& in = HeldOutSentence();
  auto opt = ReplayOf(d, in, "nolabels");
  opt.labels.clear();
  opt.speed = 2.0;
  const auto r = Record(d, "nolabels", in.frames, [&] { clients::Replay(opt); });
  ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), in.frames);
  std::int64_t degraded = 0;
  for (const auto& f : r.frames) {
    degraded += f.degraded;
    for (float c : f.coeffs) ASSERT_TRUE(std::isfinite(c));
  }
  // Every frame is degraded except those released after "end" (nothing more to wait for): at most the
  // label wait (200 ms) plus the audio look-ahead (180 ms) and the bilabial delay (80 ms) before the end.
  EXPECT_GE(degraded, in.frames - (200 + 180 + 80) / 20 - 1);
  EXPECT_LT(degraded, in.frames);
  EXPECT_EQ(r.gaps, 0);
  const auto st = d.Status();
  ASSERT_EQ(st.streams.size(), 1u);
  EXPECT_EQ(st.streams[0].degraded, degraded);
}

// Network audio without phoneme messages: the daemon's recogniser gives the stream its labels. With no
// label wait limit every frame waits for them, so what a subscriber gets equals the offline path fed the
// recogniser's labels of the whole recording (the recogniser gives the same segments for any chunking).
// A second stream that sends phonemes switches to them; a third sends none at all and keeps recognised
// labels to its end.
TEST(Daemon, NetworkAudioWithoutPhonemesGetsRecognisedLabelsEqualToTheOfflineRecogniser) {
  SPEECHMESH_REQUIRE_DATA(test::SharedData("cmu-arctic/arctic_a0009.wav"));
  const auto& t = test::SharedTrainedModel();
  const std::string wav = test::SharedData("cmu-arctic/arctic_a0009.wav");
  const std::vector<float> samples = ReadAudioFile(wav).samples;
  std::unique_ptr<PhoneRecognizer> rec = MakePhoneRecognizer({});
  const LabelSequence recognized = RecognizeLabels(*rec, samples, test::DefaultInventory(), wav);
  ASSERT_GT(recognized.labels.size(), 20u);
  SynthOptions so;
  so.causal = true;
  Input in;
  in.audio = wav;
  in.samples = samples;
  in.frames = 1 + static_cast<std::int64_t>(samples.size()) / 320;
  in.offline = Synthesize(t.model, samples, &recognized, test::DefaultInventory(), so);

  PrivateDaemon d(t.model_path, "[recognizer]\nlabel_wait_ms = -1\n");
  auto opt = ReplayOf(d, in, "heard");
  opt.labels.clear();
  opt.chunk_samples = 517;  // not a multiple of the recogniser's blocks
  const auto r = Record(d, "heard", in.frames, [&] { clients::Replay(opt); });
  ExpectMatchesOffline(r, in, "recognised labels");
  for (const auto& f : r.frames) EXPECT_FALSE(f.degraded);
  // The same recording with its reference labels: the network's labels replace the recogniser's.
  const Input ref = Prepare(wav, test::SharedData("cmu-arctic/arctic_a0009_phone.lab"));
  const auto r2 = Record(d, "told", ref.frames, [&] { clients::Replay(ReplayOf(d, ref, "told")); });
  ExpectMatchesOffline(r2, ref, "network labels");
  const auto st = d.Status();
  ASSERT_EQ(st.streams.size(), 2u);
  for (const auto& s : st.streams) {
    if (s.stream == "heard") {
      EXPECT_EQ(s.labels, "recognized");
      EXPECT_GT(s.recognizer_rtf, 0.0);
      EXPECT_GT(s.recognizer_lag_p50_ms, 0.0);
      EXPECT_EQ(s.recognizer_dropped, 0);
      EXPECT_EQ(s.degraded, 0);
      EXPECT_EQ(s.labels_rejected, 0);
    } else {
      EXPECT_EQ(s.labels, "network");
    }
    // Audio to face: at least the model's look-ahead.
    EXPECT_GE(s.e2e_p50_ms, 0.0);
  }
}

// At real-time pace with the default label wait, as a microphone would: the recogniser keeps up, at most
// 2 % of the frames are degraded, the stream says where its labels come from, and its audio-to-face
// latency is the look-ahead plus the recogniser's lag. (Timing: release builds only.)
TEST(Daemon, RecordedStreamLatencyWithRecognisedLabelsAtRealTime) {
  SPEECHMESH_REQUIRE_DATA(
      test::SharedData("librivox-alignments/sense_and_sensibility_01_austen_64kb-0870.wav"));
  const auto& t = test::SharedTrainedModel();
  PrivateDaemon d(t.model_path);
  Input in;
  in.audio = test::SharedData("librivox-alignments/sense_and_sensibility_01_austen_64kb-0870.wav");
  in.samples = ReadAudioFile(in.audio).samples;
  in.frames = 1 + static_cast<std::int64_t>(in.samples.size()) / 320;
  auto opt = ReplayOf(d, in, "live");
  opt.labels.clear();
  opt.speed = 1.0;
  const auto r = Record(d, "live", in.frames, [&] { clients::Replay(opt); });
  ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), in.frames);
  EXPECT_EQ(r.gaps, 0);
  std::int64_t degraded = 0;
  for (const auto& f : r.frames) degraded += f.degraded;
  const auto st = d.Status();
  ASSERT_EQ(st.streams.size(), 1u);
  const auto& s = st.streams[0];
  EXPECT_EQ(s.labels, "recognized");
  EXPECT_GT(s.recognizer_rtf, 0.0);
  if (s.recognizer_rtf > test::kRecognizerHeadroomRtf)
    GTEST_SKIP() << test::SlowRecognizer(s.recognizer_rtf) << " (" << degraded << " of " << in.frames
                 << " frames degraded)";
  EXPECT_LE(degraded, in.frames / 50) << degraded << " of " << in.frames << " frames degraded";
  const double lookahead = 240.0;  // the shared model's (paper window)
  std::printf(
      "recognised at real time: degraded %lld/%lld, audio to face p50 %.0f ms p99 %.0f ms, "
      "recogniser lag p50 %.0f ms p99 %.0f ms, real-time factor %.3f\n",
      static_cast<long long>(degraded), static_cast<long long>(in.frames), s.e2e_p50_ms, s.e2e_p99_ms,
      s.recognizer_lag_p50_ms, s.recognizer_lag_p99_ms, s.recognizer_rtf);
  EXPECT_GE(s.e2e_p50_ms, lookahead - 20.0);
  EXPECT_LE(s.e2e_p50_ms, lookahead + 20.0 + 600.0) << "beyond the look-ahead and the label wait";
}

// A live-budget model (train --latency live) on real speech without labels, replayed at real-time pace
// over the network: the daemon recognises it with the model's own recogniser settings, every published
// frame is the offline live path's (`synth --recognize`, recognizers/live_synthesis.h), and each frame
// goes out once the audio sent reaches the point where the offline path released it (never before; the
// median within one block of it), which is never past the bound the model reports.
TEST(Daemon, ALiveBudgetStreamIsSynthRecognizeAndLeavesWithinItsBound) {
  SPEECHMESH_REQUIRE_DATA(
      test::SharedData("librivox-alignments/sense_and_sensibility_01_austen_64kb-0870.wav"));
  test::TempDir dir;
  const std::string path = dir / "live.smm";
  const FaceModel m = test::TrainLiveBudgetModel(path);
  Input in;
  in.audio = test::SharedData("librivox-alignments/sense_and_sensibility_01_austen_64kb-0870.wav");
  in.samples = ReadAudioFile(in.audio).samples;
  in.frames = 1 + static_cast<std::int64_t>(in.samples.size()) / 320;
  RecognizerConfig rc;
  ApplyLiveTiming(m, &rc);
  auto rec = MakePhoneRecognizer(rc);
  const LiveSynthesis offline = SynthesizeRecognized(m, in.samples, *rec, test::DefaultInventory(),
                                                     RecognizedStreamOptions(m, {}, -1.0), in.audio);
  PrivateDaemon d(path);
  const protocol::ModelInfo info = protocol::DecodeModelReply(
      protocol::Bytes(clients::Request(d.control, protocol::EncodeModelRequest())));
  EXPECT_DOUBLE_EQ(info.live_latency_ms, LiveLatencyMs(m));
  auto opt = ReplayOf(d, in, "live");
  opt.labels.clear();
  opt.speed = 1.0;
  clients::ReplayResult replay;
  const auto r = Record(d, "live", in.frames, [&] { replay = clients::Replay(opt); });
  ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), in.frames);
  EXPECT_EQ(r.gaps, 0);
  const auto st = d.Status();
  EXPECT_DOUBLE_EQ(st.live_latency_ms, LiveLatencyMs(m));
  ASSERT_EQ(st.streams.size(), 1u);
  EXPECT_EQ(st.streams[0].labels, "recognized");
  if (st.streams[0].recognizer_rtf > test::kRecognizerHeadroomRtf)
    GTEST_SKIP() << test::SlowRecognizer(st.streams[0].recognizer_rtf);
  double worst = 0.0;
  std::vector<double> excess_ms;
  const double end_ms = static_cast<double>(in.samples.size()) / 16.0;
  for (std::size_t i = 0; i < r.frames.size(); ++i) {
    const auto& f = r.frames[i];
    for (int k = 0; k < offline.y.cols(); ++k) {
      worst = std::max(worst, std::abs(static_cast<double>(f.coeffs[static_cast<std::size_t>(k)]) -
                                       offline.y(static_cast<Eigen::Index>(i), k)));
    }
    const Micros released = offline.released_at[i];
    const std::int64_t sent = (f.t_publish_ns - replay.start_ns) / 20000000 + 1;
    const double sent_until_ms = std::min<double>(static_cast<double>(sent) * 20.0, end_ms);
    if (released < 0 || sent_until_ms >= end_ms) continue;  // the end: frames follow the last chunk
    EXPECT_GE(sent_until_ms, static_cast<double>(released) / 1000.0) << "frame " << i << " before its labels";
    EXPECT_LE(static_cast<double>(released) / 1000.0 - f.t_media * 1000.0, LiveLatencyMs(m) + 1e-6) << i;
    excess_ms.push_back(sent_until_ms - static_cast<double>(released) / 1000.0);
  }
  EXPECT_LE(worst, 1e-4) << "the live frames are synth --recognize's";
  ASSERT_GT(excess_ms.size(), 100u);
  std::sort(excess_ms.begin(), excess_ms.end());
  const double median = excess_ms[excess_ms.size() / 2];
  std::printf(
      "live budget at real time: bound %.0f ms; published past the offline release by median %.0f ms, "
      "max %.0f ms over %zu frames; e2e p50 %.0f ms p99 %.0f ms\n",
      LiveLatencyMs(m), median, excess_ms.back(), excess_ms.size(), st.streams[0].e2e_p50_ms,
      st.streams[0].e2e_p99_ms);
  EXPECT_LE(median, m.live.block_ms + 5.0 * test::TimeScale()) << "more than one block past the release";
}

TEST(Daemon, BadMessagesAreCountedDroppedAndEveryStreamGoesOn) {
  PrivateDaemon d(test::SharedTrainedModel().model_path);
  const Input& in = HeldOutSentence();
  int sent_bad = 0;
  const auto r = Record(d, "good", in.frames, [&] {
    std::thread good([&] {
      auto opt = ReplayOf(d, in, "good");
      opt.speed = 2.0;
      clients::Replay(opt);
    });
    zmq::context_t ctx(1);
    zmq::socket_t push(ctx, zmq::socket_type::push);
    push.set(zmq::sockopt::linger, 2000);
    push.connect(d.ingest);
    const std::vector<std::string> bad = {
        "",
        "\xc1",
        "garbage bytes",
        protocol::EncodeEnd("good") + "x",
        protocol::EncodeAudio("../etc", 16000, 0, std::vector<std::int16_t>(4)),
        protocol::EncodeAudio("s", 100, 0, std::vector<std::int16_t>(4)),
        protocol::EncodeAudio("s", 16000, 0, std::vector<std::int16_t>(48001))};
    for (int i = 0; i < 500; ++i) {
      push.send(zmq::buffer(bad[static_cast<std::size_t>(i) % bad.size()]), zmq::send_flags::none);
      ++sent_bad;
    }
    good.join();
  });
  ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), in.frames);
  EXPECT_EQ(r.gaps, 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto st = d.Status();
  EXPECT_EQ(st.protocol_errors, sent_bad);
  // Control requests that are garbage get an error reply, and the socket still serves.
  const auto reply = clients::Request(d.control, "not msgpack");
  EXPECT_EQ(protocol::DecodeReplyHeader(protocol::Bytes(reply)).type, "error");
  EXPECT_EQ(d.Status().protocol_errors, sent_bad + 1);
}

TEST(Daemon, TheModelReplyRebuildsTheFace) {
  const auto& t = test::SharedTrainedModel();
  PrivateDaemon d(t.model_path);
  const auto m = protocol::DecodeModelReply(
      protocol::Bytes(clients::Request(d.control, protocol::EncodeModelRequest())));
  EXPECT_EQ(m.dim, 17);
  EXPECT_EQ(m.vertices * 3, t.model.pca.size());
  EXPECT_EQ(m.sha256, ModelChecksum(t.model_path));
  EXPECT_EQ(m.faces.size(), t.model.faces.size());
  // mean + basis * y equals the model's own reconstruction.
  std::vector<float> y(17, 0.5f);
  std::vector<float> v(static_cast<std::size_t>(t.model.pca.size()));
  t.model.pca.ReconstructFrame(y, v);
  for (int i = 0; i < t.model.pca.size(); i += 97) {
    double x = m.mean[static_cast<std::size_t>(i)];
    for (int k = 0; k < 17; ++k)
      x += m.basis[static_cast<std::size_t>(i) * 17 + static_cast<std::size_t>(k)] *
           y[static_cast<std::size_t>(k)];
    EXPECT_NEAR(x, v[static_cast<std::size_t>(i)], 1e-4);
  }
}

TEST(Daemon, SighupReloadsAGoodModelWithoutAGapAndKeepsServingOnABadOne) {
  const auto& t = test::SharedTrainedModel();
  test::TempDir dir;
  const std::string live = dir / "live.smm";
  fs::copy_file(t.model_path, live);
  PrivateDaemon d(live);
  const Input& in = HeldOutSentence();
  const auto r = Record(d, "reload", in.frames, [&] {
    auto opt = ReplayOf(d, in, "reload");
    opt.speed = 1.0;
    std::thread feed([&] { clients::Replay(opt); });
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
    // A truncated model: rejected, the old one serves on.
    const std::string bytes = test::ReadText(t.model_path);
    test::WriteText(live, bytes.substr(0, bytes.size() / 2));
    d.Signal(SIGHUP);
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
    // A good one: takes over between frames. With it, the configuration: its new log level applies at
    // once, a key read only at start is named as such.
    test::WriteText(live, bytes);
    std::string config = test::ReadText(d.config);
    config.replace(config.find("log_level = \"warn\""), 18, "log_level = \"info\"");
    test::WriteText(d.config, config + "[ingest]\nmax_chunk_samples = 4800\n");
    d.Signal(SIGHUP);
    feed.join();
  });
  ASSERT_EQ(static_cast<std::int64_t>(r.frames.size()), in.frames);
  EXPECT_EQ(r.gaps, 0);
  EXPECT_EQ(r.duplicates, 0);
  for (std::size_t i = 0; i < r.frames.size(); ++i) ASSERT_EQ(r.frames[i].seq, static_cast<std::int64_t>(i));
  const auto st = d.Status();
  EXPECT_EQ(st.reload_failures, 1);
  EXPECT_EQ(st.reloads, 1);
  // The log is written by an asynchronous logger: give it a moment. The info line is there only if the
  // reloaded log level took effect (the daemon started at warn).
  for (const char* said : {"reload rejected", "reload: model '",
                           "reload: changes to ingest.max_chunk_samples take effect at the next start"}) {
    bool logged = false;
    for (int i = 0; i < 50 && !logged; ++i) {
      logged = test::ReadText(d.log).find(said) != std::string::npos;
      if (!logged) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    EXPECT_TRUE(logged) << said << "\n" << test::ReadText(d.log);
  }
}

TEST(Daemon, StopsWithinASecondWithAStalledSubscriber) {
  PrivateDaemon d(test::SharedTrainedModel().model_path,
                  "[tts]\nidle_fps = 50.0\n[source]\ntype = \"tts\"\n");
  // A subscriber that never reads, with the smallest queue.
  zmq::context_t ctx(1);
  zmq::socket_t stalled(ctx, zmq::socket_type::sub);
  stalled.set(zmq::sockopt::rcvhwm, 1);
  stalled.set(zmq::sockopt::subscribe, "");
  stalled.connect(d.publish);
  // A well-behaved one sees the idle stream at 50 fps, without a gap.
  const auto r = Record(d, "default", 50, [] {});
  EXPECT_EQ(r.frames.size(), 50u);
  EXPECT_EQ(r.gaps, 0);
  const auto [code, seconds] = d.Stop();
  EXPECT_EQ(code, 0);
  EXPECT_LT(seconds, 1.0 * test::TimeScale());  // 1 s; more under a sanitizer
}

TEST(Daemon, TtsSpeaksAndTheFaceMovesThenRests) {
  const auto& t = test::SharedTrainedModel();
  PrivateDaemon d(t.model_path, "[source]\ntype = \"tts\"\n");
  const auto r = Record(d, "default", 200, [&] {
    // In flite's voice built from a CMU ARCTIC speaker (the daemon's default is espeak-ng's).
    const auto reply = clients::Request(d.control, protocol::EncodeSay("Bob paid me a bit.", "flite:slt"));
    EXPECT_EQ(protocol::DecodeReplyHeader(protocol::Bytes(reply)).type, "ok");
  });
  ASSERT_EQ(r.frames.size(), 200u);
  EXPECT_EQ(r.gaps, 0);
  // Neutral frames while idle, and lips that move (and close for the b/p/m) while speaking.
  double lo = 1e9, hi = 0;
  int neutral = 0;
  for (const auto& f : r.frames) {
    const double lip = LipDistance(t.model.pca, f.coeffs, t.model.lips());
    lo = std::min(lo, lip);
    hi = std::max(hi, lip);
    bool is_neutral = true;
    for (int k = 0; k < 17; ++k) is_neutral &= f.coeffs[static_cast<std::size_t>(k)] == t.model.neutral[k];
    neutral += is_neutral;
  }
  EXPECT_GT(neutral, 0);
  EXPECT_GT(hi - lo, 0.3 * (t.model.rest_lip - t.model.closed_lip));
  // say to a daemon without tts is refused with a reason.
  PrivateDaemon n(t.model_path);
  const auto reply = clients::Request(n.control, protocol::EncodeSay("hello"));
  EXPECT_NE(protocol::DecodeReplyHeader(protocol::Bytes(reply)).error.find("source.type = tts"),
            std::string::npos);
}

TEST(Daemon, FileSourceReplaysAFileAsFastAsAsked) {
  const Input& in = HeldOutSentence();
  PrivateDaemon d(test::SharedTrainedModel().model_path,
                  "[source]\ntype = \"file\"\nstream = \"f\"\n[file]\naudio = \"" + in.audio +
                      "\"\nlabels = \"" + in.labels + "\"\nspeed = 2.0\n",
                  /*wait=*/false);
  // The file starts at once: subscribe fast, and read the frames from the start via the count.
  clients::SubscribeOptions o;
  o.endpoint = d.publish;
  o.stream = "f";
  o.count = in.frames;
  o.timeout_s = 30;
  o.quiet = true;
  const auto r = clients::Subscribe(o);
  ASSERT_GT(r.frames.size(), 0u);
  // The frames seen (the first ones may pass before the subscription) equal the offline ones.
  const std::int64_t first = r.frames.front().seq;
  for (std::size_t i = 0; i < r.frames.size(); ++i) {
    const auto& f = r.frames[i];
    ASSERT_EQ(f.seq, first + static_cast<std::int64_t>(i));
    for (int k = 0; k < 17; ++k)
      EXPECT_NEAR(f.coeffs[static_cast<std::size_t>(k)], in.offline(f.seq, k), 1e-4);
  }
}

TEST(Daemon, ANonLoopbackBindIsRefusedAtStart) {
  test::TempDir dir;
  const std::string cfg = dir / "d.toml";
  test::WriteText(cfg, "[daemon]\nmodel = \"" + test::SharedTrainedModel().model_path +
                           "\"\n[ingest]\nendpoint = \"tcp://0.0.0.0:" + std::to_string(test::FreePort()) +
                           "\"\n");
  const std::string cmd = std::string(SPEECHMESH_BINARY_DIR) + "/speechmeshd --config " + cfg + " > " +
                          (dir / "out.txt") + " 2>&1";
  const int st = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 1);
  EXPECT_NE(test::ReadText(dir / "out.txt").find("is not a loopback address"), std::string::npos)
      << test::ReadText(dir / "out.txt");
}

// A PUSH socket on the daemon's ingest endpoint that delivers what it holds before it closes.
zmq::socket_t IngestPush(zmq::context_t& ctx, const PrivateDaemon& d) {
  zmq::socket_t push(ctx, zmq::socket_type::push);
  push.set(zmq::sockopt::linger, 2000);
  push.connect(d.ingest);
  return push;
}

// Network streams beyond recognizer.max_streams get no recogniser: the first is named in the log, the
// others of that second are counted in one line after it, not one line each.
TEST(Daemon, StreamsWithoutAFreeRecogniserAreCountedInOneLineASecond) {
  PrivateDaemon d(test::SharedTrainedModel().model_path, "[recognizer]\nmax_streams = 1\n");
  zmq::context_t ctx(1);
  zmq::socket_t push = IngestPush(ctx, d);
  const std::vector<std::int16_t> pcm(320, 100);
  for (const char* id : {"n0", "n1", "n2", "n3", "n4"})
    push.send(zmq::buffer(protocol::EncodeAudio(id, 16000, 0, pcm)), zmq::send_flags::none);
  const std::string counted = "3 more network streams found no free recogniser";
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(20.0 * test::TimeScale());
  while (test::ReadText(d.log).find(counted) == std::string::npos &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(d.Status().streams.size(), 5u);
  const std::string log = test::ReadText(d.log);
  std::size_t named = 0;
  for (std::size_t at = log.find("no free recogniser (recognizer.max_streams = 1)"); at != std::string::npos;
       at = log.find("no free recogniser (recognizer.max_streams = 1)", at + 1))
    ++named;
  EXPECT_EQ(named, 1u) << log;
  EXPECT_NE(log.find("stream 'n1': no free recogniser"), std::string::npos) << log;
  EXPECT_NE(log.find(counted), std::string::npos) << log;
}

// A stream that opens with its phonemes brings its own labels: it takes no recogniser, so the one there is
// stays free for a stream of audio alone, and nothing is logged about recognisers.
TEST(Daemon, AStreamThatOpensWithItsPhonemesTakesNoRecogniser) {
  PrivateDaemon d(test::SharedTrainedModel().model_path, "[recognizer]\nmax_streams = 1\n");
  zmq::context_t ctx(1);
  zmq::socket_t push = IngestPush(ctx, d);
  const std::vector<std::int16_t> pcm(320, 100);
  for (const char* id : {"p0", "p1", "p2", "p3"}) {
    protocol::PhonemesMsg pm{id, {{"sil", 0.0, 0.5}}, 0.5};
    push.send(zmq::buffer(protocol::EncodePhonemes(pm)), zmq::send_flags::none);
    push.send(zmq::buffer(protocol::EncodeAudio(id, 16000, 0, pcm)), zmq::send_flags::none);
  }
  push.send(zmq::buffer(protocol::EncodeAudio("alone", 16000, 0, pcm)), zmq::send_flags::none);
  std::map<std::string, std::string> labels;
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(20.0 * test::TimeScale());
  while (labels.size() < 5 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    for (const auto& st : d.Status().streams)
      if (st.labels != "none") labels[st.stream] = st.labels;
  }
  for (const char* id : {"p0", "p1", "p2", "p3"}) EXPECT_EQ(labels[id], "network") << id;
  EXPECT_EQ(labels["alone"], "recognized");
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the asynchronous log
  EXPECT_EQ(test::ReadText(d.log).find("no free recogniser"), std::string::npos) << test::ReadText(d.log);
}

// The recogniser's model is loaded at start for a model that uses labels: a missing one is an error
// naming it, before anything is served. A c model needs no labels and loads none.
TEST(Daemon, AMissingRecogniserModelIsNamedAtStartAndACModelNeedsNone) {
  test::TempDir dir;
  const std::string cfg = dir / "d.toml";
  test::WriteText(cfg, "[daemon]\nmodel = \"" + test::SharedTrainedModel().model_path +
                           "\"\n[recognizer]\nhmm = \"/nonexistent/acoustic-model\"\n");
  const std::string bin = std::string(SPEECHMESH_BINARY_DIR) + "/speechmeshd";
  const int st =
      std::system((bin + " --config " + cfg + " --check-config > " + (dir / "out.txt") + " 2>&1").c_str());
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 1);
  EXPECT_NE(test::ReadText(dir / "out.txt").find("recognizer.hmm '/nonexistent/acoustic-model'"),
            std::string::npos)
      << test::ReadText(dir / "out.txt");
  // A c model trained on the same corpus: the same configuration is valid.
  const std::string c_model = dir / "c.smm";
  const std::string train = test::CliBinary() + " train --corpus " + test::SharedTrainedModel().corpus +
                            " --features c --trees 2 --out " + c_model + " > /dev/null 2>&1";
  ASSERT_EQ(std::system(train.c_str()), 0);
  test::WriteText(
      cfg, "[daemon]\nmodel = \"" + c_model + "\"\n[recognizer]\nhmm = \"/nonexistent/acoustic-model\"\n");
  const int ok =
      std::system((bin + " --config " + cfg + " --check-config > " + (dir / "out2.txt") + " 2>&1").c_str());
  ASSERT_TRUE(WIFEXITED(ok));
  EXPECT_EQ(WEXITSTATUS(ok), 0) << test::ReadText(dir / "out2.txt");
}

TEST(Daemon, ThePythonClientRebuildsTheSameVertices) {
  const auto& t = test::SharedTrainedModel();
  const Input& in = HeldOutSentence();
  PrivateDaemon d(t.model_path);
  // The reference, from the C++ side: frame 10 of the offline synthesis, back-projected.
  std::vector<float> y(in.offline.cols()), v(static_cast<std::size_t>(t.model.pca.size()));
  for (int k = 0; k < in.offline.cols(); ++k) y[static_cast<std::size_t>(k)] = in.offline(10, k);
  t.model.pca.ReconstructFrame(y, v);
  const std::string npy = d.dir / "frame10.npy";
  const std::int64_t shape[] = {t.model.pca.size() / 3, 3};
  WriteNpy(npy, shape, v);
  const std::string cmd = "SPEECHMESH_PUBLISH=" + d.publish + " SPEECHMESH_CONTROL=" + d.control +
                          " SPEECHMESH_INGEST=" + d.ingest + " SPEECHMESH_BIN=" + test::CliBinary() +
                          " SPEECHMESH_AUDIO=" + in.audio + " SPEECHMESH_LABELS=" + in.labels +
                          " SPEECHMESH_EXPECT_FRAMES=" + std::to_string(in.frames) +
                          " SPEECHMESH_VERTICES_NPY=" + npy + " /usr/bin/python3 " + SPEECHMESH_SOURCE_DIR +
                          "/clients/python/test_speechmesh_client.py > " + (d.dir / "py.txt") + " 2>&1";
  const int st = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << test::ReadText(d.dir / "py.txt");
}

}  // namespace
}  // namespace speechmesh
