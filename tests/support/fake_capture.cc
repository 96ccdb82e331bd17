// A fake audio backend behind the microphone source and the voice output: run by speechmeshd in place
// of its capture helper (mic.capture_command) or its playback helper (tts.playback_command), it speaks
// the helpers' record protocol (daemon/capture.h, daemon/playback.h) and misbehaves to a plan.
//
// Capture (no --playback-helper): SPEECHMESH_FAKE_CAPTURE is a comma-separated list, one item per launch
// (the last repeats); SPEECHMESH_FAKE_CAPTURE_STATE names a file that gets one line per launch:
// "<pid> <item>".
//   absent     no device: an error record, exit status 2
//   vanish:N   a device, N blocks of 320 samples at real-time pace, then "vanished" and exit status 3
//   hang:N     N blocks, then silence for ever, never exiting (PortAudio stuck in a dead server)
//   crash:N    N blocks, then abort(): the pipe closes without a word
//   garbage:N  N blocks, then bytes that are no record at all
//   run        blocks for ever
// The audio is a 220 Hz tone, loud in every other 200 ms, at the requested rate (16 kHz expected).
//
// Playback (--playback-helper): SPEECHMESH_FAKE_PLAYBACK and SPEECHMESH_FAKE_PLAYBACK_STATE likewise;
// like the real helper it takes what stdin holds into a VoiceQueue (daemon/playback.h, with --delay-ms)
// and, as a sound card would, plays 320 samples of it every 20 ms. Each block played while something was
// queued is appended to SPEECHMESH_FAKE_PLAYBACK_OUT (float32), with a line "<CLOCK_MONOTONIC ns when it
// started playing> <its first sample's index in that file>" in SPEECHMESH_FAKE_PLAYBACK_OUT.times.
//   absent     no device: an error record, exit status 2
//   hang:N     N blocks of 20 ms, then it takes nothing more and never exits
//   crash:N    N blocks, then abort()
//   play       for ever; exits when stdin closes
#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "daemon/capture.h"
#include "daemon/playback.h"
#include "daemon/stream.h"

using speechmesh::daemon::CaptureRecord;

namespace {

// This launch's item of the plan in `plan_var`, recorded in the state file; "" on a bad environment.
std::string PlanItem(const char* plan_var, const char* state_var) {
  const char* plan_env = std::getenv(plan_var);
  const char* state = std::getenv(state_var);
  if (plan_env == nullptr || state == nullptr) return "";
  std::vector<std::string> plan;
  for (std::string rest = plan_env;;) {
    const auto comma = rest.find(',');
    plan.push_back(rest.substr(0, comma));
    if (comma == std::string::npos) break;
    rest = rest.substr(comma + 1);
  }
  std::size_t launch = 0;
  if (FILE* f = std::fopen(state, "r")) {
    for (int c; (c = std::fgetc(f)) != EOF;) launch += c == '\n';
    std::fclose(f);
  }
  const std::string item = plan[std::min(launch, plan.size() - 1)];
  if (FILE* f = std::fopen(state, "a")) {
    std::fprintf(f, "%ld %s\n", static_cast<long>(getpid()), item.c_str());
    std::fclose(f);
  }
  return item;
}

int Playback(int argc, char** argv) {
  const std::string item = PlanItem("SPEECHMESH_FAKE_PLAYBACK", "SPEECHMESH_FAKE_PLAYBACK_STATE");
  const char* out_path = std::getenv("SPEECHMESH_FAKE_PLAYBACK_OUT");
  if (item.empty() || out_path == nullptr) {
    speechmesh::daemon::WriteCaptureText(1, CaptureRecord::kError, "fake playback: bad environment");
    return 2;
  }
  double delay_ms = 0.0;
  for (int i = 1; i + 1 < argc; ++i)
    if (std::strcmp(argv[i], "--delay-ms") == 0) delay_ms = std::atof(argv[i + 1]);
  const std::string what = item.substr(0, item.find(':'));
  const long blocks = item.find(':') == std::string::npos ? -1 : std::atol(item.c_str() + item.find(':') + 1);
  if (what == "absent") {
    speechmesh::daemon::WriteCaptureText(1, CaptureRecord::kError, "no audio output device (fake backend)");
    return 2;
  }
  ::fcntl(0, F_SETFL, O_NONBLOCK);
  speechmesh::daemon::WriteCaptureText(1, CaptureRecord::kOpened, "fake speaker");
  FILE* out = std::fopen(out_path, "ab");
  FILE* times = std::fopen((std::string(out_path) + ".times").c_str(), "a");
  if (out == nullptr || times == nullptr) return 2;
  std::fseek(out, 0, SEEK_END);
  long long offset = std::ftell(out) / static_cast<long>(sizeof(float));
  // The real helper's queue (with its delay after a pause), played by a "sound card" at 320 samples per
  // 20 ms; whatever stdin holds is taken at each block.
  // Its delay as the real helper sets it: the face's less one 20 ms block (no output latency here).
  const double queue_delay_ms = speechmesh::daemon::VoiceDelayMs(delay_ms, 20.0, 0.0);
  speechmesh::daemon::VoiceQueue queue(32000, static_cast<std::size_t>(queue_delay_ms * 16.0));
  std::vector<char> bytes(64 * 1024);
  std::vector<float> samples(bytes.size() / sizeof(float));
  std::size_t have = 0;  // bytes of an incomplete sample
  float block[320];
  auto next = std::chrono::steady_clock::now();
  for (long b = 0; blocks < 0 || b < blocks; ++b) {
    next += std::chrono::milliseconds(20);
    std::this_thread::sleep_until(next);
    for (;;) {
      const std::size_t room = queue.room() * sizeof(float);
      if (room <= have + sizeof(float)) break;
      const ssize_t n = ::read(0, bytes.data() + have, std::min(bytes.size(), room) - have);
      if (n == 0) return 0;  // the daemon closed our input
      if (n < 0) break;      // nothing more queued
      have += static_cast<std::size_t>(n);
      const std::size_t whole = have / sizeof(float);
      std::memcpy(samples.data(), bytes.data(), whole * sizeof(float));
      queue.Push(std::span<const float>(samples.data(), whole));
      std::memmove(bytes.data(), bytes.data() + whole * sizeof(float), have - whole * sizeof(float));
      have -= whole * sizeof(float);
    }
    // Only blocks with something queued are written down (a real device plays silence meanwhile).
    if (queue.empty()) continue;
    queue.Pull(block);
    std::fwrite(block, sizeof(float), 320, out);
    std::fflush(out);
    std::fprintf(times, "%lld %lld\n", static_cast<long long>(speechmesh::MonotonicNs()), offset);
    std::fflush(times);
    offset += 320;
  }
  if (what == "crash") std::abort();
  for (;;) pause();  // hang: takes nothing more
}

}  // namespace

int main(int argc, char** argv) {
  std::signal(SIGPIPE, SIG_IGN);
  if (argc > 1 && std::strcmp(argv[1], "--playback-helper") == 0) return Playback(argc, argv);
  int rate = 0;
  for (int i = 1; i + 1 < argc; ++i)
    if (std::strcmp(argv[i], "--rate") == 0) rate = std::atoi(argv[i + 1]);
  const std::string item = PlanItem("SPEECHMESH_FAKE_CAPTURE", "SPEECHMESH_FAKE_CAPTURE_STATE");
  if (item.empty() || rate != 16000) {
    speechmesh::daemon::WriteCaptureText(1, CaptureRecord::kError, "fake capture: bad environment or --rate");
    return 2;
  }
  const std::string what = item.substr(0, item.find(':'));
  const long blocks = item.find(':') == std::string::npos ? -1 : std::atol(item.c_str() + item.find(':') + 1);
  if (what == "absent") {
    speechmesh::daemon::WriteCaptureText(1, CaptureRecord::kError, "no audio input device (fake backend)");
    return 2;
  }
  speechmesh::daemon::WriteCaptureText(1, CaptureRecord::kOpened, "fake device");
  std::vector<std::byte> record(sizeof(std::int64_t) + 320 * sizeof(float));
  float samples[320];
  auto next = std::chrono::steady_clock::now();
  for (long b = 0; blocks < 0 || b < blocks; ++b) {
    const bool loud = (b / 10) % 2 == 0;
    for (int i = 0; i < 320; ++i)
      samples[i] = loud ? 0.3f * static_cast<float>(
                                     std::sin(2 * M_PI * 220.0 * static_cast<double>(b * 320 + i) / 16000.0))
                        : 0.0f;
    next += std::chrono::milliseconds(20);
    std::this_thread::sleep_until(next);
    const std::int64_t at = speechmesh::MonotonicNs();
    std::memcpy(record.data(), &at, sizeof at);
    std::memcpy(record.data() + sizeof at, samples, sizeof samples);
    if (!speechmesh::daemon::WriteCaptureRecord(1, CaptureRecord::kAudio, record)) return 0;
  }
  if (what == "vanish") {
    speechmesh::daemon::WriteCaptureText(1, CaptureRecord::kError, "fake device vanished");
    return 3;
  }
  if (what == "crash") std::abort();
  if (what == "garbage") {
    const char junk[] = "\x7fnot a record at all";
    (void)!::write(1, junk, sizeof junk);
  }
  for (;;) pause();  // hang (and garbage: the daemon must give up on us)
}
