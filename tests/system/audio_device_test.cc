// The microphone source on a real audio path: JACK on its dummy driver (Debian's jackd2), a JACK client
// (jack-play from jack-tools) playing a recording into the daemon's PortAudio input; the frames arrive
// at 50 fps and the mouth follows the audio. With no audio device at all the daemon says so, publishes
// neutral frames, and picks the device up when it appears; a device that vanishes mid-stream is
// reported and recovered from the same way.
#include <gtest/gtest.h>
#include <jack/jack.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "core/eval/evaluation.h"
#include "core/face/corpus.h"
#include "core/model/face_model.h"
#include "core/model/model_io.h"
#include "core/model/stream_synth.h"
#include "core/speech/audio.h"
#include "platform/clock.h"
#include "platform/thread_pool.h"
#include "recognizers/phone_recognizer.h"
#include "tests/support/daemon_util.h"
#include "tests/support/trained_model.h"
#include "voices/espeak_tts.h"

namespace speechmesh {
namespace {

using test::PrivateDaemon;

bool Have(const char* tool) {
  return std::system((std::string("command -v ") + tool + " > /dev/null 2>&1").c_str()) == 0;
}

// A private JACK server on the dummy driver (16 kHz unless told), named after this process and itself.
class JackServer {
 public:
  explicit JackServer(int rate = 16000) : rate_(rate) {
    // Unique per server: one that was stopped may take seconds to go (waiting for its clients).
    static int count = 0;
    name_ = "speechmesh-test-" + std::to_string(getpid()) + "-" + std::to_string(++count);
    setenv("JACK_DEFAULT_SERVER", name_.c_str(), 1);
    setenv("JACK_NO_START_SERVER", "1", 1);
  }
  ~JackServer() { Stop(); }
  void Start() {
    const std::string cmd = "jackd -n " + name_ + " --no-realtime -d dummy -r " + std::to_string(rate_) +
                            " -p " + std::to_string(rate_ / 50) + " > " + log_ + " 2>&1 & echo $! > " +
                            pidfile_;
    ASSERT_EQ(std::system(cmd.c_str()), 0);
    pid_ = std::stol(test::ReadText(pidfile_));
    for (int i = 0; i < 50; ++i) {
      if (std::system("jack_lsp > /dev/null 2>&1") == 0) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    FAIL() << "jackd did not start: " << test::ReadText(log_);
  }
  // `sig`: SIGTERM (an orderly shutdown) or SIGKILL. Returns once the server process is gone (it is
  // the shell's child, not ours, so it is polled rather than reaped).
  void Stop(int sig = SIGTERM) {
    if (pid_ <= 0) return;
    ::kill(static_cast<pid_t>(pid_), sig);
    for (int i = 0; i < 100 && ::kill(static_cast<pid_t>(pid_), 0) == 0; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    pid_ = -1;
    std::remove(pidfile_.c_str());
  }
  // Waits for the daemon's PortAudio input port.
  bool WaitPort(const std::string& port, double seconds) {
    for (int i = 0; i < seconds * 10; ++i) {
      if (std::system(("jack_lsp 2>/dev/null | grep -qx '" + port + "'").c_str()) == 0) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }

 private:
  int rate_;
  std::string name_;
  long pid_ = -1;
  std::string log_ = "/tmp/speechmesh-jackd-" + std::to_string(getpid()) + ".log";
  std::string pidfile_ = "/tmp/speechmesh-jackd-" + std::to_string(getpid()) + ".pid";
};

// An in-process JACK client recording one port of the server (the daemon's voice) and when each of its
// samples reaches the air: the start of the cycle that carried it, plus the sample's offset in the
// period and the playback latency the server reports for its first physical playback port (JACK's
// latency counts from the cycle in which data is written); on MonotonicNs()'s clock, the frames'
// t_publish_ns.
class JackProbe {
 public:
  JackProbe(const std::string& port, double seconds) {
    client_ = jack_client_open("speechmesh-probe", JackNoStartServer, nullptr);
    if (client_ == nullptr) return;
    rate_ = static_cast<int>(jack_get_sample_rate(client_));
    samples_.resize(static_cast<std::size_t>(seconds * rate_));
    cycles_.resize(samples_.size() / 16 + 16);
    in_ = jack_port_register(client_, "in", JACK_DEFAULT_AUDIO_TYPE, JackPortIsInput, 0);
    jack_set_process_callback(client_, &JackProbe::Process, this);
    if (in_ == nullptr || jack_activate(client_) != 0) {
      Close();
      return;
    }
    if (jack_port_t* play = jack_port_by_name(client_, "system:playback_1")) {
      jack_latency_range_t range{};
      jack_port_get_latency_range(play, JackPlaybackLatency, &range);
      latency_frames_ = range.max;
    }
    connected_ = jack_connect(client_, port.c_str(), jack_port_name(in_)) == 0;
  }
  ~JackProbe() { Close(); }
  JackProbe(const JackProbe&) = delete;
  JackProbe& operator=(const JackProbe&) = delete;
  bool connected() const { return connected_; }
  int rate() const { return rate_; }
  double latency_ms() const { return 1000.0 * latency_frames_ / rate_; }
  // Leaves the server: what was recorded stays readable.
  void Close() {
    if (client_ != nullptr) jack_client_close(client_);
    client_ = nullptr;
  }
  std::size_t size() const { return recorded_.load(std::memory_order_acquire); }
  std::vector<float> samples() const {
    return {samples_.begin(), samples_.begin() + static_cast<long>(size())};
  }
  // When recorded sample i leaves (i < size()), MonotonicNs() time.
  std::int64_t LeaveNs(std::size_t i) const {
    const std::size_t n = cycles_done_.load(std::memory_order_acquire);
    std::size_t c = 0;
    while (c + 1 < n && cycles_[c + 1].first <= i) ++c;
    return cycles_[c].second +
           static_cast<std::int64_t>((i - cycles_[c].first) + latency_frames_) * 1000000000 / rate_;
  }

 private:
  static int Process(jack_nframes_t n, void* arg) {
    auto* p = static_cast<JackProbe*>(arg);
    const std::int64_t mono_ns = MonotonicNs();
    const jack_time_t now_us = jack_get_time();
    jack_nframes_t frames = 0;
    jack_time_t current_us = 0, next_us = 0;
    float period_us = 0;
    if (jack_get_cycle_times(p->client_, &frames, &current_us, &next_us, &period_us) != 0) return 0;
    const std::size_t at = p->recorded_.load(std::memory_order_relaxed);
    const std::size_t c = p->cycles_done_.load(std::memory_order_relaxed);
    if (at + n > p->samples_.size() || c >= p->cycles_.size()) return 0;
    const auto* in = static_cast<const float*>(jack_port_get_buffer(p->in_, n));
    std::copy(in, in + n, p->samples_.begin() + static_cast<long>(at));
    p->cycles_[c] = {
        at, mono_ns + (static_cast<std::int64_t>(current_us) - static_cast<std::int64_t>(now_us)) * 1000};
    p->cycles_done_.store(c + 1, std::memory_order_release);
    p->recorded_.store(at + n, std::memory_order_release);
    return 0;
  }

  jack_client_t* client_ = nullptr;
  jack_port_t* in_ = nullptr;
  int rate_ = 1;
  jack_nframes_t latency_frames_ = 0;
  bool connected_ = false;
  std::vector<float> samples_;
  std::vector<std::pair<std::size_t, std::int64_t>> cycles_;  // first sample, its cycle's start (ns)
  std::atomic<std::size_t> recorded_{0}, cycles_done_{0};
};

const std::string kMic = "[source]\ntype = \"mic\"\n[mic]\nretry_initial_ms = 100.0\nretry_max_ms = 400.0\n";

bool IsNeutral(const protocol::FrameMsg& f, const FaceModel& m) {
  for (int k = 0; k < m.pca.dim(); ++k)
    if (f.coeffs[static_cast<std::size_t>(k)] != m.neutral[k]) return false;
  return true;
}

// How many of `frames` move off the neutral face, and when the first of them was published (0: none).
struct Moving {
  std::size_t frames = 0;
  std::int64_t first_publish_ns = 0;
};
Moving MovingFrames(const std::vector<protocol::FrameMsg>& frames, const FaceModel& m) {
  Moving out;
  for (const auto& f : frames) {
    if (IsNeutral(f, m)) continue;
    if (out.frames++ == 0) out.first_publish_ns = f.t_publish_ns;
  }
  return out;
}

// Per 20 ms block, log energy.
std::vector<double> LogEnergy(const std::vector<float>& audio) {
  std::vector<double> loud;
  for (std::size_t k = 0; k + 320 <= audio.size(); k += 320) {
    double e = 0;
    for (std::size_t i = k; i < k + 320; ++i) e += audio[i] * audio[i];
    loud.push_back(std::log(e + 1e-6));
  }
  return loud;
}

std::vector<double> LipDistances(const std::vector<protocol::FrameMsg>& frames, const FaceModel& m) {
  std::vector<double> open;
  for (const auto& f : frames) open.push_back(LipDistance(m.pca, f.coeffs, m.lips()));
  return open;
}

// The best correlation of two series over lags of up to 60 frames (at least `min_overlap` overlapping).
double BestLagCorrelation(const std::vector<double>& open, const std::vector<double>& loud,
                          std::size_t min_overlap = 100) {
  double best = -1;
  for (int lag = -60; lag <= 60; ++lag) {
    std::vector<double> a, b;
    for (std::size_t i = 0; i < open.size(); ++i) {
      const long j = static_cast<long>(i) - lag;
      if (j < 0 || j >= static_cast<long>(loud.size())) continue;
      a.push_back(open[i]);
      b.push_back(loud[static_cast<std::size_t>(j)]);
    }
    if (a.size() < min_overlap) continue;
    double ma = 0, mb = 0;
    for (std::size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
    ma /= static_cast<double>(a.size()), mb /= static_cast<double>(b.size());
    double sab = 0, saa = 0, sbb = 0;
    for (std::size_t i = 0; i < a.size(); ++i)
      sab += (a[i] - ma) * (b[i] - mb), saa += (a[i] - ma) * (a[i] - ma), sbb += (b[i] - mb) * (b[i] - mb);
    if (saa > 0 && sbb > 0) best = std::max(best, sab / std::sqrt(saa * sbb));
  }
  return best;
}

// The held-out sentence with a second of silence before and after it, cut to whole 20 ms frames.
std::vector<float> HeldOutPadded() {
  std::vector<float> audio(16000, 0.0f);
  const std::vector<float> speech =
      ReadAudioFile(test::SharedTrainedModel().corpus + "/sentences/s008/audio.wav").samples;
  audio.insert(audio.end(), speech.begin(), speech.end());
  audio.resize((audio.size() + 16000) / 320 * 320, 0.0f);
  return audio;
}

// `audio` written to `wav` and played by jack-play into the daemon's PortAudio input: the frames it
// published meanwhile, one per 20 ms of the audio.
clients::SubscribeResult PlayIntoTheDaemon(const PrivateDaemon& d, const std::vector<float>& audio,
                                           const std::string& wav) {
  WriteWavFile(wav, audio, 16000);
  return test::Record(d, "default", static_cast<std::int64_t>(audio.size() / 320), [&] {
    std::system(("JACK_PLAY_CONNECT_TO=PortAudio:in_0 jack-play " + wav + " > /dev/null 2>&1").c_str());
  });
}

TEST(AudioDevice, JackDummyServerIntoTheDaemonsPortAudioInput) {
  if (!Have("jackd") || !Have("jack-play") || !Have("jack_lsp"))
    GTEST_SKIP() << "jackd2 / jack-tools not installed";
  const auto& t = test::SharedTrainedModel();
  JackServer jack;
  jack.Start();
  PrivateDaemon d(t.model_path, kMic);
  ASSERT_TRUE(jack.WaitPort("PortAudio:in_0", 10)) << test::ReadText(d.log);
  const std::vector<float> audio = HeldOutPadded();
  const std::string wav = d.dir / "padded.wav";
  const auto r = PlayIntoTheDaemon(d, audio, wav);
  ASSERT_EQ(r.frames.size(), audio.size() / 320);
  EXPECT_EQ(r.gaps, 0);
  // The mouth follows the audio (the daemon's clock and the player's start are not aligned).
  const double best = BestLagCorrelation(LipDistances(r.frames, t.model), LogEnergy(audio));
  std::printf("lip distance vs log energy through JACK: best r = %.2f\n", best);
  EXPECT_GT(best, 0.3);
  const auto st = d.Status();
  EXPECT_EQ(st.streams[0].device_errors, 0);
  // An x model on a microphone: the labels come from the recogniser, and the frames wait for them.
  EXPECT_EQ(st.streams[0].labels, "recognized");
  std::int64_t degraded = 0;
  std::string which;
  for (const auto& f : r.frames) {
    degraded += f.degraded;
    if (f.degraded) which += " " + std::to_string(f.seq);
  }
  // The closures below are judged on frames that had their labels in time.
  if (st.streams[0].recognizer_rtf > test::kRecognizerHeadroomRtf)
    GTEST_SKIP() << test::SlowRecognizer(st.streams[0].recognizer_rtf) << " (" << degraded << " of "
                 << r.frames.size() << " frames degraded)";
  EXPECT_LE(degraded, static_cast<std::int64_t>(r.frames.size()) / 50) << "at most 2 % degraded:" << which;
  // Closures at the recognised bilabials: the offline recogniser's labels of the same audio and the
  // offline synthesis with them; the daemon's mouth, aligned to it (the player's start is not the
  // daemon's), shuts where they put a p, b or m.
  std::unique_ptr<PhoneRecognizer> rec = MakePhoneRecognizer({});
  const LabelSequence heard = RecognizeLabels(*rec, audio, test::DefaultInventory(), wav);
  SynthOptions so;
  so.causal = true;
  const Tracks offline = Synthesize(t.model, audio, &heard, test::DefaultInventory(), so);
  std::vector<double> off_open;
  for (Eigen::Index k = 0; k < offline.rows(); ++k) {
    const Eigen::VectorXf row = offline.row(k).transpose();
    off_open.push_back(
        LipDistance(t.model.pca, {row.data(), static_cast<std::size_t>(row.size())}, t.model.lips()));
  }
  const std::vector<double> live_open = LipDistances(r.frames, t.model);
  int best_lag = 0;
  double best_r = -2;
  for (int lag = -60; lag <= 60; ++lag) {  // live[i] = offline[i - lag]
    std::vector<double> a, b;
    for (std::size_t i = 0; i < live_open.size(); ++i) {
      const long j = static_cast<long>(i) - lag;
      if (j < 0 || j >= static_cast<long>(off_open.size())) continue;
      a.push_back(live_open[i]);
      b.push_back(off_open[static_cast<std::size_t>(j)]);
    }
    const double c = Pearson(a, b);
    if (c > best_r) best_r = c, best_lag = lag;
  }
  EXPECT_GT(best_r, 0.8) << "the live mouth is the offline one, shifted";
  // The player's start falls between two of the daemon's frames, so the live recogniser hears the audio
  // at another sub-frame phase than the offline one: the closures are judged at the best-correlated lag
  // and at its neighbours, and the best of the three counts (a lag off by one missed one of 4 in 2 of 6
  // runs).
  ClosureMetrics live_c;
  for (int lag = best_lag - 1; lag <= best_lag + 1; ++lag) {
    std::vector<double> aligned;
    for (std::size_t j = 0; j < off_open.size(); ++j) {
      const long i = static_cast<long>(j) + lag;
      aligned.push_back(
          i >= 0 && i < static_cast<long>(live_open.size()) ? live_open[static_cast<std::size_t>(i)] : 1e9);
    }
    const ClosureMetrics c =
        MeasureClosure(aligned, heard, test::DefaultInventory(), ClosedThreshold(t.model), 50.0);
    if (lag == best_lag - 1 || c.closed_pct > live_c.closed_pct) live_c = c;
  }
  std::printf(
      "through JACK with recognised labels: %lld of %zu frames degraded, %d recognised p/b/m, closed %.0f "
      "%%, "
      "mouth r with offline %.3f at lag %d frames\n",
      static_cast<long long>(degraded), r.frames.size(), live_c.bilabials, live_c.closed_pct, best_r,
      best_lag);
  ASSERT_GT(live_c.bilabials, 0);
  EXPECT_GE(live_c.closed_pct, 80.0);
}

// A live-budget model (train --latency live) on a microphone: JACK's dummy server plays a recording into
// the daemon's PortAudio input, the daemon's recogniser labels it with the model's settings, and the
// daemon's own measure of each frame (the audio at its time arrived -> the frame published) stays within
// the model's reported bound plus one recogniser block: never earlier than the audio it needs.
TEST(AudioDevice, JackDummyServerIntoALiveBudgetModelKeepsItsBound) {
  if (!Have("jackd") || !Have("jack-play") || !Have("jack_lsp"))
    GTEST_SKIP() << "jackd2 / jack-tools not installed";
  const auto& t = test::SharedTrainedModel();
  const std::string path = t.dir / "live.smm";
  const FaceModel m = test::TrainLiveBudgetModel(path);
  JackServer jack;
  jack.Start();
  PrivateDaemon d(path, kMic);
  ASSERT_TRUE(jack.WaitPort("PortAudio:in_0", 10)) << test::ReadText(d.log);
  const std::vector<float> audio = HeldOutPadded();
  const auto r = PlayIntoTheDaemon(d, audio, d.dir / "padded.wav");
  ASSERT_EQ(r.frames.size(), audio.size() / 320);
  EXPECT_EQ(r.gaps, 0);
  const auto st = d.Status();
  EXPECT_DOUBLE_EQ(st.live_latency_ms, LiveLatencyMs(m));
  const auto& s = st.streams.at(0);
  EXPECT_EQ(s.labels, "recognized");
  EXPECT_EQ(s.device_errors, 0);
  if (s.recognizer_rtf > test::kRecognizerHeadroomRtf) GTEST_SKIP() << test::SlowRecognizer(s.recognizer_rtf);
  std::printf(
      "live budget through JACK: bound %.0f ms; audio to face p50 %.0f ms, p99 %.0f ms, max %.0f ms\n",
      st.live_latency_ms, s.e2e_p50_ms, s.e2e_p99_ms, s.e2e_max_ms);
  // The audio context and the post-processing come first: no frame before them.
  const double floor_ms =
      static_cast<double>(FeatureLookahead(m.features).audio_us) / 1000.0 + (m.smoother_frames + 1) * 20.0;
  EXPECT_GE(s.e2e_p50_ms, floor_ms - 20.0);
  EXPECT_LE(s.e2e_p50_ms, st.live_latency_ms + m.live.block_ms + 5.0 * test::TimeScale());
  const std::vector<double> open = LipDistances(r.frames, m);
  EXPECT_GT(BestLagCorrelation(open, LogEnergy(audio)), 0.3) << "the mouth follows the audio";
}

// The tts voice on a real output: the daemon's playback helper plays into JACK's dummy server, which
// runs at 48 kHz as JACK usually does (the helper resamples the 16 kHz voice), and an in-process JACK
// client (JackProbe) records it from the helper's port. The recording is the sentence (as long as its
// animated frames, and the mouth follows its loudness), and it leaves within 20 ms of its face; with the
// server killed the face goes on and the failure is reported; when the server is back, so is the voice.
TEST(AudioDevice, JackDummyServerPlaysTheVoiceWithItsFaceAndTheVoiceComesBackWithTheServer) {
  if (!Have("jackd") || !Have("jack_lsp")) GTEST_SKIP() << "jackd2 not installed";
  const auto& t = test::SharedTrainedModel();
  JackServer jack(48000);
  jack.Start();
  PrivateDaemon d(t.model_path,
                  "[source]\ntype = \"tts\"\n[tts]\noutput_device = \"default\"\n"
                  "output_retry_initial_ms = 100.0\noutput_retry_max_ms = 400.0\n");
  ASSERT_TRUE(jack.WaitPort("PortAudio:out_0", 10)) << test::ReadText(d.log);
  const char* sentence = "Glue the sheet to the dark blue background.";
  std::vector<float> played48;
  std::int64_t first_sample_ns = 0;
  double port_latency_ms = 0;
  {
    JackProbe probe("PortAudio:out_0", 8.0);
    ASSERT_TRUE(probe.connected()) << "the probe could not connect to PortAudio:out_0";
    ASSERT_EQ(probe.rate(), 48000);
    const auto r = test::Record(d, "default", 250, [&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
      const auto reply = clients::Request(d.control, protocol::EncodeSay(sentence));
      EXPECT_EQ(protocol::DecodeReplyHeader(protocol::Bytes(reply)).type, "ok");
    });
    ASSERT_EQ(r.frames.size(), 250u);
    EXPECT_EQ(r.gaps, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the voice's tail, played after its face
    probe.Close();
    played48 = probe.samples();
    port_latency_ms = probe.latency_ms();
    // The utterance's first sample: the first the probe heard (the queue before it is exact zeros),
    // less espeak-ng's own quiet lead-in, measured on the same sentence synthesised here.
    EspeakTts lead_tts("en-us");
    TtsVoice lead_voice;
    lead_voice.name = "en-us";
    const TtsResult lead = lead_tts.Synthesize(sentence, lead_voice);
    std::size_t lead_n = 0, heard = 0;
    while (lead_n < lead.samples.size() && std::abs(lead.samples[lead_n]) < 1e-3f) ++lead_n;
    while (heard < played48.size() && std::abs(played48[heard]) < 1e-3f) ++heard;
    ASSERT_LT(heard, played48.size()) << "nothing was played";
    first_sample_ns =
        probe.LeaveNs(heard) - static_cast<std::int64_t>(lead_n) * 1000000000 / lead.sample_rate;
    const Moving m = MovingFrames(r.frames, t.model);
    const std::size_t moving = m.frames;
    const std::int64_t first_frame_ns = m.first_publish_ns;
    ASSERT_GT(first_frame_ns, 0);
    const double offset_ms = static_cast<double>(first_sample_ns - first_frame_ns) / 1e6;
    std::printf(
        "voice - face at the utterance's start through JACK: %.1f ms (playback port latency %.1f ms)\n",
        offset_ms, port_latency_ms);
    // Voice and face leave together: within 20 ms of each other.
    EXPECT_LE(std::abs(offset_ms), 20.0 * test::TimeScale());
    const std::vector<float> voice = Resample(played48, 48000, 16000);
    const std::vector<double> loud = LogEnergy(voice);
    std::size_t first = loud.size(), last = 0;
    for (std::size_t k = 0; k < loud.size(); ++k)
      if (loud[k] > std::log(320 * 1e-6)) first = std::min(first, k), last = k;  // RMS above 1e-3
    ASSERT_LT(first, last) << "nothing was played";
    const double voiced_s = static_cast<double>(last + 1 - first) * 0.02;
    std::printf("voice through JACK: %.2f s above -60 dB; %zu animated frames (%.2f s)\n", voiced_s, moving,
                static_cast<double>(moving) * 0.02);
    EXPECT_LT(voiced_s, static_cast<double>(moving) * 0.02 + 0.05);
    EXPECT_GT(voiced_s, static_cast<double>(moving) * 0.02 - 0.5);  // espeak's quiet lead-in and tail
    // It is the sentence: its loudness follows that of the same text synthesised here (espeak-ng carries
    // state between utterances, so the two are alike rather than equal), at the best lag.
    const std::vector<double> ref_loud = LogEnergy(Resample(lead.samples, lead.sample_rate, 16000));
    const std::vector<double> played(loud.begin() + static_cast<long>(first),
                                     loud.begin() + static_cast<long>(last) + 1);
    const double match = BestLagCorrelation(played, ref_loud, played.size() * 3 / 4);
    std::printf("the played voice's loudness vs the sentence's: best r = %.2f\n", match);
    EXPECT_GT(match, 0.8);
  }
  EXPECT_EQ(d.Status().streams.at(0).device_errors, 0);
  // The server is killed: the face goes on, the voice output's failure is counted.
  jack.Stop(SIGKILL);
  const auto lost = test::Record(d, "default", 100, [&] {
    clients::Request(d.control, protocol::EncodeSay("The birch canoe slid on the smooth planks."));
  });
  EXPECT_EQ(lost.frames.size(), 100u) << d.Health();
  EXPECT_EQ(lost.gaps, 0);
  EXPECT_GT(d.Status().streams.at(0).device_errors, 0) << test::ReadText(d.log);
  // Back: a new helper opens the new server's output.
  jack.Start();
  EXPECT_TRUE(jack.WaitPort("PortAudio:out_0", 10)) << test::ReadText(d.log);
  EXPECT_EQ(d.Stop().first, 0);
}

TEST(AudioDevice, NoDeviceIsReportedTheFaceStaysNeutralAndADeviceThatAppearsIsTaken) {
  if (!Have("jackd") || !Have("jack_lsp")) GTEST_SKIP() << "jackd2 not installed";
  const auto& t = test::SharedTrainedModel();
  JackServer jack;  // not started: no JACK, and no ALSA device in a container
  PrivateDaemon d(t.model_path, kMic);
  const auto r = test::Record(d, "default", 25, [] {});
  ASSERT_EQ(r.frames.size(), 25u);
  for (const auto& f : r.frames) EXPECT_TRUE(IsNeutral(f, t.model));
  bool said = false;
  for (int i = 0; i < 40 && !said; ++i) {
    said = test::ReadText(d.log).find("microphone: no audio input device") != std::string::npos;
    if (!said) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(said) << test::ReadText(d.log);
  EXPECT_GT(d.Status().streams[0].device_errors, 0);
  // The device appears: the daemon takes it within its retry period and the stream runs on.
  jack.Start();
  EXPECT_TRUE(jack.WaitPort("PortAudio:in_0", 10)) << test::ReadText(d.log);
  const auto after = test::Record(d, "default", 25, [] {});
  EXPECT_EQ(after.frames.size(), 25u);
  EXPECT_EQ(after.gaps, 0);
  // The device vanishes mid-stream: reported, neutral frames, seq runs on.
  const std::int64_t errors_before = d.Status().streams[0].device_errors;
  jack.Stop();
  const auto lost = test::Record(d, "default", 50, [] {});
  EXPECT_EQ(lost.frames.size(), 50u);
  EXPECT_EQ(lost.gaps, 0);
  EXPECT_GT(d.Status().streams[0].device_errors, errors_before);
  EXPECT_TRUE(IsNeutral(lost.frames.back(), t.model)) << d.Health();
  // Back again, then killed outright (SIGKILL: no goodbye to its clients): PortAudio's JACK host then
  // blocks for ever in its stream teardown, which is why capture runs in a helper process the daemon
  // can kill. The device is taken again each time.
  jack.Start();
  EXPECT_TRUE(jack.WaitPort("PortAudio:in_0", 10)) << test::ReadText(d.log);
  jack.Stop(SIGKILL);
  const auto killed = test::Record(d, "default", 25, [] {});
  EXPECT_EQ(killed.frames.size(), 25u) << d.Health();
  EXPECT_EQ(killed.gaps, 0);
  jack.Start();
  EXPECT_TRUE(jack.WaitPort("PortAudio:in_0", 10)) << test::ReadText(d.log);
  const auto back = test::Record(d, "default", 25, [] {});
  EXPECT_EQ(back.frames.size(), 25u) << d.Health();
  EXPECT_EQ(back.gaps, 0);
}

// The pids of the fake backend's launches, in order (its state file: a line "<pid> <item>" per launch).
std::vector<long> Launches(const std::string& state) {
  std::vector<long> pids;
  std::istringstream in(test::ReadText(state));
  for (std::string line; std::getline(in, line);) pids.push_back(std::stol(line));
  return pids;
}

// The fake backend (tests/support/fake_capture.cc) in place of the capture helper: every way a device can
// fail.
TEST(AudioDevice, FakeBackendAbsentVanishingHangingCrashingGarbledEachReportedAndRecovered) {
  const auto& t = test::SharedTrainedModel();
  test::TempDir tmp;
  const std::string state = tmp / "launches.txt";
  setenv("SPEECHMESH_FAKE_CAPTURE", "absent,absent,vanish:50,hang:50,crash:50,garbage:50,run", 1);
  setenv("SPEECHMESH_FAKE_CAPTURE_STATE", state.c_str(), 1);
  // A stall limit well above the scheduling noise of a sanitizer build.
  const double stall_ms = 300.0 * test::TimeScale();
  PrivateDaemon d(t.model_path,
                  "[source]\ntype = \"mic\"\n[mic]\nretry_initial_ms = 100.0\nretry_max_ms = 400.0\n"
                  "stall_ms = " +
                      std::to_string(stall_ms) + "\ncapture_command = \"" +
                      std::string(SPEECHMESH_FAKE_CAPTURE) + "\"\n");
  // Until the seventh launch ('run') has streamed for a second.
  auto launches = [&] { return static_cast<int>(Launches(state).size()); };
  std::int64_t frames = 0, gaps = 0, neutral = 0, moving = 0;
  bool finite = true;
  for (int round = 0; round < 40 && launches() < 7; ++round) {
    const auto r = test::Record(d, "default", 50, [] {});
    EXPECT_EQ(r.frames.size(), 50u) << d.Health() << test::ReadText(d.log);
    frames += static_cast<std::int64_t>(r.frames.size());
    gaps += r.gaps;
    for (const auto& f : r.frames) {
      (IsNeutral(f, t.model) ? neutral : moving) += 1;
      for (float c : f.coeffs) finite = finite && std::isfinite(c);
    }
  }
  ASSERT_EQ(launches(), 7) << test::ReadText(d.log);
  const auto running = test::Record(d, "default", 50, [] {});
  EXPECT_EQ(running.frames.size(), 50u);
  EXPECT_EQ(running.gaps, 0);
  EXPECT_GT(MovingFrames(running.frames, t.model).frames, 25u)
      << "the face should follow the tone once the device runs";
  EXPECT_EQ(gaps, 0);
  EXPECT_TRUE(finite);
  EXPECT_GT(neutral, 20);  // while no device delivered
  EXPECT_GT(moving, 50);   // while one did (3 s of tone before 'run')
  EXPECT_EQ(launches(), 7) << "'run' must not be given up on";
  EXPECT_EQ(d.Status().streams[0].device_errors, 6);
  const std::string log = test::ReadText(d.log);
  for (const char* said :
       {"microphone: no audio input device (fake backend)", "microphone: fake device vanished",
        "the capture helper stopped answering", "the capture helper ended without a word",
        "capture helper: unknown record kind 127"})
    EXPECT_NE(log.find(said), std::string::npos) << said << "\n" << log;
  // Every helper but the running one is gone (the hung one was killed), and that one goes with the daemon.
  const std::vector<long> pids = Launches(state);
  for (std::size_t i = 0; i + 1 < pids.size(); ++i)
    EXPECT_NE(::kill(static_cast<pid_t>(pids[i]), 0), 0) << "helper " << pids[i] << " still there";
  EXPECT_EQ(::kill(static_cast<pid_t>(pids.back()), 0), 0);
  EXPECT_EQ(d.Stop().first, 0);
  bool gone = false;
  for (int i = 0; i < 50 && !gone; ++i) {
    gone = ::kill(static_cast<pid_t>(pids.back()), 0) != 0;
    if (!gone) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_TRUE(gone) << "the running helper outlived the daemon";
  unsetenv("SPEECHMESH_FAKE_CAPTURE");
  unsetenv("SPEECHMESH_FAKE_CAPTURE_STATE");
}

std::vector<float> ReadFloats(const std::string& path, std::size_t from = 0) {
  const std::string bytes = test::ReadText(path);
  std::vector<float> v(bytes.size() / sizeof(float) > from ? bytes.size() / sizeof(float) - from : 0);
  std::memcpy(v.data(), bytes.data() + from * sizeof(float), v.size() * sizeof(float));
  return v;
}

// The fake backend in place of the playback helper (tts.playback_command): a device that is absent, one
// that stops taking audio, one that crashes, then one that plays. Each failure is reported and the next
// helper started; the face is never held up by the voice; and once a device plays, the voice reaches it
// delayed by the look-ahead, so that it leaves when its face does.
TEST(AudioDevice, VoiceOutputAbsentHangingCrashingReportedTheFaceGoesOnAndTheVoiceLeavesWithItsFace) {
  const auto& t = test::SharedTrainedModel();
  test::TempDir tmp;
  const std::string state = tmp / "launches.txt", played = tmp / "played.f32";
  setenv("SPEECHMESH_FAKE_PLAYBACK", "absent,hang:5,crash:5,play", 1);
  setenv("SPEECHMESH_FAKE_PLAYBACK_STATE", state.c_str(), 1);
  setenv("SPEECHMESH_FAKE_PLAYBACK_OUT", played.c_str(), 1);
  const double stall_ms = 300.0 * test::TimeScale();
  PrivateDaemon d(t.model_path,
                  "[source]\ntype = \"tts\"\n[tts]\noutput_device = \"fake\"\n"
                  "output_retry_initial_ms = 100.0\noutput_retry_max_ms = 200.0\n"
                  "output_stall_ms = " +
                      std::to_string(stall_ms) + "\nplayback_command = \"" +
                      std::string(SPEECHMESH_FAKE_CAPTURE) + "\"\n");
  auto launches = [&] { return static_cast<int>(Launches(state).size()); };
  auto say = [&](const char* text) {
    const auto reply = clients::Request(d.control, protocol::EncodeSay(text));
    EXPECT_EQ(protocol::DecodeReplyHeader(protocol::Bytes(reply)).type, "ok");
  };
  for (int i = 0; i < 100 && launches() < 2; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_EQ(launches(), 2) << test::ReadText(d.log);  // absent, then the one that will hang
  // Speaking into the hanging device: the pipe fills, the helper is killed after output_stall_ms, the
  // next one crashes, the one after plays; the face runs at 50 fps throughout.
  const auto first = test::Record(d, "default", 250, [&] {
    say("Glue the sheet to the dark blue background, and bob paid me a bit more for the maps.");
  });
  EXPECT_EQ(first.frames.size(), 250u) << d.Health();
  EXPECT_EQ(first.gaps, 0);
  for (int i = 0; i < 100 && launches() < 4; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_EQ(launches(), 4) << test::ReadText(d.log);
  const auto st = d.Status().streams.at(0);
  EXPECT_EQ(st.device_errors, 3);
  EXPECT_GT(st.voice_dropped, 0);
  const std::string log = test::ReadText(d.log);
  for (const char* said :
       {"voice output: no audio output device (fake backend)", "the playback helper took no audio for",
        "the playback helper ended without a word"})
    EXPECT_NE(log.find(said), std::string::npos) << said << "\n" << log;
  // The playing device: what it played of the first sentence is set aside once that is over.
  std::size_t before = 0;
  for (int quiet = 0, i = 0; i < 200 && quiet < 8; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    const std::size_t now = test::ReadText(played).size() / sizeof(float);
    quiet = now == before ? quiet + 1 : 0;
    before = now;
  }
  const auto second = test::Record(d, "default", 200, [&] { say("Bob paid me a bit more for the maps."); });
  EXPECT_EQ(second.frames.size(), 200u);
  EXPECT_EQ(second.gaps, 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(d.Status().streams.at(0).voice_dropped, st.voice_dropped) << "nothing dropped while it plays";
  const std::vector<float> voice = ReadFloats(played, before);
  // The voice: the look-ahead's silence (the queue had run dry), then the utterance, as long as its frames.
  const double lookahead_ms =
      protocol::DecodeModelReply(protocol::Bytes(clients::Request(d.control, protocol::EncodeModelRequest())))
          .lookahead_ms;
  // The queue's delay: the look-ahead less the device's 20 ms block (daemon/playback.h, VoiceDelayMs).
  const auto delay = static_cast<std::size_t>((lookahead_ms - 20.0) * 16.0);
  ASSERT_GT(voice.size(), delay + 16000) << "the sentence is about 2 s";
  for (std::size_t i = 0; i < delay; ++i) ASSERT_EQ(voice[i], 0.0f) << "sample " << i;
  const Moving m = MovingFrames(second.frames, t.model);
  const std::size_t moving = m.frames;
  const double voice_s = static_cast<double>(voice.size() - delay) / 16000.0;
  EXPECT_NEAR(voice_s, static_cast<double>(moving) * 0.02, 0.1) << "voice and animated frames";
  // In sync: the device starts playing the utterance's first sample when the utterance's first frame
  // is published (both the look-ahead after its audio went in).
  // The device plays 20 ms blocks; the utterance's first sample plays inside the block that holds it, at
  // the block's start plus its offset in the block (16 samples per ms).
  std::int64_t first_sample_ns = 0;
  {
    std::istringstream in(test::ReadText(played + ".times"));
    long long ns = 0, at = 0;
    const auto target = static_cast<long long>(before + delay);
    while (first_sample_ns == 0 && in >> ns >> at)
      if (at + 320 > target) first_sample_ns = ns + std::max(0LL, target - at) * 1000000 / 16;
  }
  const std::int64_t first_frame_ns = m.first_publish_ns;
  ASSERT_GT(first_sample_ns, 0);
  ASSERT_GT(first_frame_ns, 0);
  const double offset_ms = static_cast<double>(first_sample_ns - first_frame_ns) / 1e6;
  std::printf("voice - face at the utterance's start: %.1f ms (look-ahead %.0f ms)\n", offset_ms,
              lookahead_ms);
  // Voice and face leave together: within 20 ms of each other.
  EXPECT_LE(std::abs(offset_ms), 20.0 * test::TimeScale());
  // Every helper but the playing one is gone, and that one goes with the daemon.
  const std::vector<long> pids = Launches(state);
  for (std::size_t i = 0; i + 1 < pids.size(); ++i)
    EXPECT_NE(::kill(static_cast<pid_t>(pids[i]), 0), 0) << "helper " << pids[i] << " still there";
  const auto [code, seconds] = d.Stop();
  EXPECT_EQ(code, 0);
  EXPECT_LT(seconds, 1.0 * test::TimeScale());
  EXPECT_NE(::kill(static_cast<pid_t>(pids.back()), 0), 0) << "the playing helper outlived the daemon";
  unsetenv("SPEECHMESH_FAKE_PLAYBACK");
  unsetenv("SPEECHMESH_FAKE_PLAYBACK_STATE");
  unsetenv("SPEECHMESH_FAKE_PLAYBACK_OUT");
}

}  // namespace
}  // namespace speechmesh
