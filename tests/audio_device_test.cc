// The microphone source on a real audio path: JACK on its dummy driver (Debian's jackd2), a JACK client
// (jack-play from jack-tools) playing a recording into the daemon's PortAudio input; the frames arrive
// at 50 fps and the mouth follows the audio. With no audio device at all the daemon says so, publishes
// neutral frames, and picks the device up when it appears; a device that vanishes mid-stream is
// reported and recovered from the same way.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>

#include "core/audio.h"
#include "tests/daemon_util.h"
#include "tests/trained_model.h"

namespace speechmesh {
namespace {

using test::PrivateDaemon;

bool Have(const char* tool) {
  return std::system((std::string("command -v ") + tool + " > /dev/null 2>&1").c_str()) == 0;
}

// A private JACK server on the dummy driver at 16 kHz, named after this process.
class JackServer {
 public:
  JackServer() {
    name_ = "speechmesh-test-" + std::to_string(getpid());
    setenv("JACK_DEFAULT_SERVER", name_.c_str(), 1);
    setenv("JACK_NO_START_SERVER", "1", 1);
  }
  ~JackServer() { Stop(); }
  void Start() {
    const std::string cmd = "jackd -n " + name_ + " --no-realtime -d dummy -r 16000 -p 320 > " + log_ +
                            " 2>&1 & echo $! > " + pidfile_;
    ASSERT_EQ(std::system(cmd.c_str()), 0);
    for (int i = 0; i < 50; ++i) {
      if (std::system("jack_lsp > /dev/null 2>&1") == 0) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    FAIL() << "jackd did not start: " << test::ReadText(log_);
  }
  void Stop() {
    std::system(
        ("test -f " + pidfile_ + " && kill $(cat " + pidfile_ + ") 2>/dev/null; rm -f " + pidfile_).c_str());
    for (int i = 0; i < 50 && std::system("jack_lsp > /dev/null 2>&1") == 0; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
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
  std::string name_;
  std::string log_ = "/tmp/speechmesh-jackd-" + std::to_string(getpid()) + ".log";
  std::string pidfile_ = "/tmp/speechmesh-jackd-" + std::to_string(getpid()) + ".pid";
};

const std::string kMic = "[source]\ntype = \"mic\"\n[mic]\nretry_initial_ms = 100.0\nretry_max_ms = 400.0\n";

bool IsNeutral(const protocol::FrameMsg& f, const FaceModel& m) {
  for (int k = 0; k < m.pca.dim(); ++k)
    if (f.coeffs[static_cast<std::size_t>(k)] != m.neutral[k]) return false;
  return true;
}

TEST(AudioDevice, JackDummyServerIntoTheDaemonsPortAudioInput) {
  if (!Have("jackd") || !Have("jack-play") || !Have("jack_lsp"))
    GTEST_SKIP() << "jackd2 / jack-tools not installed";
  const auto& t = test::SharedTrainedModel();
  JackServer jack;
  jack.Start();
  PrivateDaemon d(t.model_path, kMic);
  ASSERT_TRUE(jack.WaitPort("PortAudio:in_0", 10)) << test::ReadText(d.log);
  // A sentence with a second of silence before and after it, played into the daemon's input.
  const std::string dir = t.corpus + "/sentences/s008/";
  std::vector<float> audio(16000, 0.0f);
  const std::vector<float> speech = ReadAudioFile(dir + "audio.wav").samples;
  audio.insert(audio.end(), speech.begin(), speech.end());
  audio.resize(audio.size() + 16000, 0.0f);
  const std::string wav = d.dir / "padded.wav";
  WriteWavFile(wav, audio, 16000);
  const double seconds = static_cast<double>(audio.size()) / 16000.0;
  const auto r = test::Record(d, "default", static_cast<std::int64_t>(seconds * 50), [&] {
    std::system(("JACK_PLAY_CONNECT_TO=PortAudio:in_0 jack-play " + wav + " > /dev/null 2>&1").c_str());
  });
  ASSERT_EQ(r.frames.size(), static_cast<std::size_t>(seconds * 50));
  EXPECT_EQ(r.gaps, 0);
  // The mouth follows the audio: the best correlation of lip distance and log energy over a lag search
  // (the daemon's clock and the player's start are not aligned).
  std::vector<double> open, loud;
  for (const auto& f : r.frames) open.push_back(LipDistance(t.model.pca, f.coeffs, t.model.lips()));
  for (std::size_t k = 0; k + 320 <= audio.size(); k += 320) {
    double e = 0;
    for (std::size_t i = k; i < k + 320; ++i) e += audio[i] * audio[i];
    loud.push_back(std::log(e + 1e-6));
  }
  double best = -1;
  for (int lag = -60; lag <= 60; ++lag) {
    std::vector<double> a, b;
    for (std::size_t i = 0; i < open.size(); ++i) {
      const long j = static_cast<long>(i) - lag;
      if (j < 0 || j >= static_cast<long>(loud.size())) continue;
      a.push_back(open[i]);
      b.push_back(loud[static_cast<std::size_t>(j)]);
    }
    if (a.size() < 100) continue;
    double ma = 0, mb = 0;
    for (std::size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
    ma /= static_cast<double>(a.size()), mb /= static_cast<double>(b.size());
    double sab = 0, saa = 0, sbb = 0;
    for (std::size_t i = 0; i < a.size(); ++i)
      sab += (a[i] - ma) * (b[i] - mb), saa += (a[i] - ma) * (a[i] - ma), sbb += (b[i] - mb) * (b[i] - mb);
    if (saa > 0 && sbb > 0) best = std::max(best, sab / std::sqrt(saa * sbb));
  }
  std::printf("lip distance vs log energy through JACK: best r = %.2f\n", best);
  EXPECT_GT(best, 0.3);
  const auto st = d.Status();
  EXPECT_EQ(st.streams[0].device_errors, 0);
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
  EXPECT_TRUE(IsNeutral(lost.frames.back(), t.model));
}

}  // namespace
}  // namespace speechmesh
