// A private speechmeshd per test: free loopback ports, a temporary config, the real binary started as
// a child process, and a clean stop (SIGTERM, exit status and how long it took).
#pragma once

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "clients/clients.h"
#include "tests/support/daemon_process.h"
#include "tests/support/test_util.h"

namespace speechmesh::test {

inline int FreePort() { return clients::FreeLoopbackPort(); }

// Whether the recogniser keeps up at real time is judged only where it has headroom: a run whose
// recogniser used more than this share of a core (its status's recognizer_rtf) skips those checks, saying so.
inline constexpr double kRecognizerHeadroomRtf = 0.6;
inline std::string SlowRecognizer(double rtf) {
  return "the recogniser used " + std::to_string(rtf) + " of a core at real time (more than " +
         std::to_string(kRecognizerHeadroomRtf) + "): too slow a machine to judge whether it keeps up";
}

// The gateway's SO_SNDBUF (for every page) in the tests where one page never reads: smaller than the
// model's message, so that page's first write never completes and the frames behind it queue. Not much
// smaller: a tiny buffer holds a page that reads too (each write waits for the reader's delayed ACK).
inline constexpr int kStalledPageSendBuffer = 64 * 1024;

class PrivateDaemon {
 public:
  // `extra` is appended to the generated config (TOML); `model` is the model file.
  PrivateDaemon(const std::string& model, const std::string& extra = "", bool wait = true) {
    PickPorts();
    config = dir / "speechmeshd.toml";
    // The endpoints go on the command line, so that `extra` may hold any section.
    // One inference thread unless the test asks for more: CTest runs two tests at once on CI's two cores,
    // and a daemon replaying as fast as it can on both would starve the other test's real-time clients.
    const std::string threads =
        extra.find("inference_threads") == std::string::npos ? "inference_threads = 1\n" : "";
    // Every stream admitted unless the test is about admission: under the sanitizers a frame costs many
    // times more, and the capacity the daemon measures would refuse a test's streams.
    const std::string admit =
        extra.find("capacity") == std::string::npos && extra.find("max_load") == std::string::npos
            ? "capacity = 4096\n"
            : "";
    // A few spare streams (the default, 64, would be built by every test's daemon beside two tests at
    // once, dearer still under the sanitizers): the streams of most tests come from them.
    const std::string spares = extra.find("spare_streams") == std::string::npos ? "spare_streams = 4\n" : "";
    WriteText(config, "[daemon]\nmodel = \"" + model +
                          "\"\nstatus_interval_ms = 100\nlog_level = \"warn\"\n" + threads + admit + spares +
                          extra);
    log = dir / "daemon.log";
    Spawn();
    if (!wait) return;
    // A free port can be taken by another test's process (CTest runs two at once) before the daemon binds
    // it: then the daemon says so and exits, and it is started again on other ports.
    for (int retry = 0;; ++retry) {
      if (clients::WaitForControl(control, pid_)) return;
      int st = 0;
      if (retry == 5 || ReadText(log).find("Address already in use") == std::string::npos ||
          ::waitpid(pid_, &st, WNOHANG) != pid_)
        break;
      pid_ = -1;
      WriteText(log, "");
      PickPorts();
      Spawn();
    }
    FailNotReady();
  }
  void PickPorts() {
    publish = "tcp://127.0.0.1:" + std::to_string(FreePort());
    ingest = "tcp://127.0.0.1:" + std::to_string(FreePort());
    control = "tcp://127.0.0.1:" + std::to_string(FreePort());
  }
  ~PrivateDaemon() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  void Spawn() {
    const std::string bin = std::string(SPEECHMESH_BINARY_DIR) + "/speechmeshd";
    pid_ = clients::SpawnProcess(
        {bin, "--config", config, "--publish", publish, "--ingest", ingest, "--control", control}, log);
  }
  // Until the control endpoint answers (or the process died).
  void WaitReady() {
    if (!clients::WaitForControl(control, pid_)) FailNotReady();
  }
  // Why the daemon does not answer: it exited (reaped; its log), or it hangs.
  void FailNotReady() {
    int st = 0;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
      pid_ = -1;
      FAIL() << "speechmeshd exited: " << ReadText(log);
    }
    FAIL() << "speechmeshd did not answer: " << ReadText(log);
  }
  protocol::DaemonStatus Status() {
    return protocol::DecodeDaemonStatus(
        protocol::Bytes(clients::Request(control, protocol::EncodeStatusRequest())));
  }
  void Signal(int sig) { ::kill(pid_, sig); }
  // "running", or how the process ended (it is reaped), for failure messages.
  std::string Health() {
    if (pid_ <= 0) return "not running";
    int st = 0;
    if (::waitpid(pid_, &st, WNOHANG) != pid_) return "running";
    pid_ = -1;
    if (WIFSIGNALED(st))
      return "speechmeshd died of signal " + std::to_string(WTERMSIG(st)) + "\n" + ReadText(log);
    return "speechmeshd exited with status " + std::to_string(WEXITSTATUS(st)) + "\n" + ReadText(log);
  }
  pid_t pid() const { return pid_; }
  // SIGTERM; returns the exit status (-1 if killed by a signal) and the time to exit.
  std::pair<int, double> Stop() {
    const auto t0 = std::chrono::steady_clock::now();
    ::kill(pid_, SIGTERM);
    int st = 0;
    ::waitpid(pid_, &st, 0);
    pid_ = -1;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, s};
  }
  // Waits for the process to exit by itself (a start-up error); returns its exit status.
  int WaitExit() {
    int st = 0;
    ::waitpid(pid_, &st, 0);
    pid_ = -1;
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  }

  TempDir dir;
  std::string publish, ingest, control, config, log;

 private:
  pid_t pid_ = -1;
};

// Subscribes to `stream`, then runs `feed` once the subscription is live, until `count` frames arrived.
inline clients::SubscribeResult Record(const PrivateDaemon& d, const std::string& stream, std::int64_t count,
                                       const std::function<void()>& feed, double timeout_s = 60.0) {
  clients::SubscribeOptions o;
  o.endpoint = d.publish;
  o.stream = stream;
  o.count = count;
  o.timeout_s = timeout_s;
  o.quiet = true;
  std::thread feeder;
  o.on_subscribed = [&] { feeder = std::thread(feed); };
  clients::SubscribeResult r = clients::Subscribe(o);
  if (feeder.joinable()) feeder.join();
  return r;
}

}  // namespace speechmesh::test
