// A fake audio backend behind the microphone source: run by speechmeshd in place of its capture helper
// (mic.capture_command), it speaks the helper's record protocol (daemon/capture.h) and misbehaves to a
// plan. SPEECHMESH_FAKE_CAPTURE is a comma-separated list, one item per launch (the last repeats);
// SPEECHMESH_FAKE_CAPTURE_STATE names a file that gets one line per launch: "<pid> <item>".
//   absent     no device: an error record, exit status 2
//   vanish:N   a device, N blocks of 320 samples at real-time pace, then "vanished" and exit status 3
//   hang:N     N blocks, then silence for ever, never exiting (PortAudio stuck in a dead server)
//   crash:N    N blocks, then abort(): the pipe closes without a word
//   garbage:N  N blocks, then bytes that are no record at all
//   run        blocks for ever
// The audio is a 220 Hz tone, loud in every other 200 ms, at the requested rate (16 kHz expected).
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
#include "daemon/stream.h"

using speechmesh::daemon::CaptureRecord;

int main(int argc, char** argv) {
  std::signal(SIGPIPE, SIG_IGN);
  int rate = 0;
  for (int i = 1; i + 1 < argc; ++i)
    if (std::strcmp(argv[i], "--rate") == 0) rate = std::atoi(argv[i + 1]);
  const char* plan_env = std::getenv("SPEECHMESH_FAKE_CAPTURE");
  const char* state = std::getenv("SPEECHMESH_FAKE_CAPTURE_STATE");
  if (plan_env == nullptr || state == nullptr || rate != 16000) {
    speechmesh::daemon::WriteCaptureText(1, CaptureRecord::kError, "fake capture: bad environment or --rate");
    return 2;
  }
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
    const std::int64_t at = speechmesh::daemon::MonotonicNs();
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
