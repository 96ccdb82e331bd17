// The microphone source on a real audio path: JACK on its dummy driver (Debian's jackd2), a JACK client
// (jack-play from jack-tools) playing a recording into the daemon's PortAudio input; the frames arrive
// at 50 fps and the mouth follows the audio. With no audio device at all the daemon says so, publishes
// neutral frames, and picks the device up when it appears; a device that vanishes mid-stream is
// reported and recovered from the same way.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>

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
  std::string name_;
  long pid_ = -1;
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

// The fake backend (tests/fake_capture.cc) in place of the capture helper: every way a device can fail.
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
  auto launches = [&] {
    const std::string s = test::ReadText(state);
    return static_cast<int>(std::count(s.begin(), s.end(), '\n'));
  };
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
  std::int64_t running_moving = 0;
  for (const auto& f : running.frames) running_moving += !IsNeutral(f, t.model);
  EXPECT_GT(running_moving, 25) << "the face should follow the tone once the device runs";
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
  std::vector<long> pids;
  {
    std::istringstream in(test::ReadText(state));
    for (std::string line; std::getline(in, line);) pids.push_back(std::stol(line));
  }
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

}  // namespace
}  // namespace speechmesh
