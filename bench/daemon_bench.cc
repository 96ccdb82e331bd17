// speechmeshd's latency and capacity on this machine, measured through the real daemon and sockets.
//
// For each stream count N: a private speechmeshd (network source) on loopback; N streams of demo
// speech fed at real-time pace, each with its own phase within the 20 ms tick (independent talkers),
// phoneme events 500 ms ahead; a subscriber receives every frame. Reported per N: frames delivered
// per second, processing latency t_publish - t_capture (p50/p99/max over all frames, as the daemon
// stamps them, after a 1 s warm-up since all N streams join within the same 20 ms), delivery
// (receive - t_publish), degraded frames, gaps, the CPU time per audio hop fed of the daemon (from /proc)
// and of this load generator (and of each daemon thread, with its waits and preemptions), the share of the
// hops fed that came back as frames (the rest: the look-ahead still held at the end), and how late the load
// generator sent its hops (p99). The capacity is the largest N with p99 <= 5 ms, no degraded frame, no gap,
// and hops sent at most 20 ms late at p99 (a load generator that fell behind on the same cores offered less
// than N streams). The unloaded reference in the same run is the first count (N = 1).
//
// Usage: daemon_bench [--model MODEL --audio WAV --labels LAB] [--streams 1,50,100,200,300] [--seconds 10]
//        [--threads N] [--admit-all | --capacity C] [--timeline] [--spare-streams S]
//        [--baseline [--baseline-model OLD]]
// Without --model, --audio and --labels: the quick start's model and held-out sentence, from the working
// directory (run from the repository after scripts/quickstart.sh).
// By default the daemon admits as it ships (admission by measured load, daemon.capacity = 0): it refuses
// what its threads' measurements leave no room for and sheds its newest streams when they fall behind; a
// refused producer here keeps sending, so the daemon tries it again once a second. The row then says how
// many streams were served to the end, how many were ever refused and how many shed, and the latency is
// that of the frames served. --capacity C sets a fixed capacity; --admit-all admits every stream (the
// sweep that finds where they all fall behind). --baseline runs each count a second time, right after,
// with every stream admitted and --baseline-model's model: the daemon as it was, in the same run.
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>
#include <zmq.hpp>

#include "clients/clients.h"
#include "core/base/percentile.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "platform/clock.h"
#include "platform/config_paths.h"
#include "tests/support/daemon_process.h"

namespace {

using namespace speechmesh;
using Clock = std::chrono::steady_clock;

// CPU time (user + system) of a process so far, in us: another one's from /proc, this one's from getrusage.
// utime + stime of a /proc/.../stat line, in us. Fields 14 and 15 count from the pid, and the command
// name before them (field 2) may hold spaces: it ends at the last ')'.
double StatCpuUs(const std::string& line) {
  const std::size_t close = line.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream in(line.substr(close + 2));
  std::string field;
  double ticks = 0;
  for (int i = 3; i <= 15 && in >> field; ++i) {
    if (i == 14 || i == 15) ticks += std::stod(field);
  }
  return ticks * 1e6 / static_cast<double>(sysconf(_SC_CLK_TCK));
}
double ProcessCpuUs(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  std::getline(f, line);
  return StatCpuUs(line);
}
double OwnCpuUs() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) * 1e6 +
         static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// Each thread of a process by name (the daemon names its own: sm-infer-0, sm-ingest, ...; ZeroMQ's are
// ZMQbg/...): CPU time so far (us) and context switches, voluntary (it waited: a wake-up each) and not.
struct ThreadUse {
  double cpu_us = 0;
  long long waits = 0, preempted = 0;
};
std::map<std::string, ThreadUse> ThreadsOf(pid_t pid) {
  std::map<std::string, ThreadUse> out;
  const std::string task = "/proc/" + std::to_string(pid) + "/task";
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(task, ec)) {
    std::ifstream stat(e.path() / "stat"), status(e.path() / "status");
    std::string line;
    if (!std::getline(stat, line)) continue;
    const std::size_t open = line.find('('), close = line.rfind(')');
    if (open == std::string::npos || close == std::string::npos) continue;
    ThreadUse& u = out[line.substr(open + 1, close - open - 1)];
    u.cpu_us += StatCpuUs(line);
    while (std::getline(status, line)) {
      if (line.rfind("voluntary_ctxt_switches:", 0) == 0) u.waits += std::stoll(line.substr(24));
      if (line.rfind("nonvoluntary_ctxt_switches:", 0) == 0) u.preempted += std::stoll(line.substr(27));
    }
  }
  return out;
}

struct Row {
  int streams = 0;
  double fps = 0, p50 = 0, p99 = 0, max = 0, d50 = 0, d99 = 0;
  std::int64_t frames = 0, degraded = 0, gaps = 0, overruns = 0;
  std::int64_t refused = 0, served = 0, capacity = 0;   // from the daemon's status; streams with frames
  std::int64_t served_end = 0, shed = 0, estimate = 0;  // streams with frames in the last second; shed
  double daemon_cpu = 0, bench_cpu = 0;                 // CPU us per frame fed, while feeding
  std::string per_thread;  // the daemon's threads while feeding: CPU us, waits and preemptions per hop fed
  double fed = 0;          // frames received / audio hops sent
  double feed_late = 0;    // p99 of how late the load generator sent a hop, ms
};

Row RunOnce(const std::string& daemon, const std::string& model, const std::vector<float>& audio,
            const LabelSequence& labels, const PhonemeInventory& inv, int n, double seconds, int rt,
            int threads, int capacity, bool timeline, int spares) {
  const std::string pub = "tcp://127.0.0.1:" + std::to_string(clients::FreeLoopbackPort());
  const std::string ing = "tcp://127.0.0.1:" + std::to_string(clients::FreeLoopbackPort());
  const std::string ctl = "tcp://127.0.0.1:" + std::to_string(clients::FreeLoopbackPort());
  const std::string cfg = "/tmp/speechmesh-bench-" + std::to_string(getpid()) + ".toml";
  // daemon.capacity: every stream admitted (the sweep finds where they fall behind; capacity < 0:
  // --admit-all), admission by measured load (0, the default) or a given one (--capacity).
  std::ofstream(cfg) << "[daemon]\nmodel = \"" << model << "\"\nlog_level = \"warn\"\nmax_streams = " << n + 1
                     << "\ninference_threads = " << threads
                     << "\ncapacity = " << (capacity < 0 ? n + 1 : capacity)
                     << (spares >= 0 ? "\nspare_streams = " + std::to_string(spares) : std::string())
                     << "\n[publish]\nendpoint = \"" << pub << "\"\nhwm = 100000\n[ingest]\nendpoint = \""
                     << ing << "\"\n[control]\nendpoint = \"" << ctl
                     << "\"\n[stream]\nrealtime_priority = " << rt << "\n";
  const pid_t pid = clients::SpawnProcess({daemon, "--config", cfg});
  if (!clients::WaitForControl(ctl, pid))
    throw std::runtime_error(daemon + " did not start (see its output above)");
  // The streams the daemon builds ahead (daemon.spare_streams; its default, 64, unless --spare-streams):
  // the run starts once they are built, as a daemon that has been up a while has them.
  {
    std::int64_t want = std::min<std::int64_t>(spares >= 0 ? spares : 64, n + 1);
    const auto t_spares = Clock::now();
    std::int64_t built = 0;
    while (Clock::now() - t_spares < std::chrono::seconds(60)) {
      const protocol::DaemonStatus st = protocol::DecodeDaemonStatus(
          protocol::Bytes(clients::Request(ctl, protocol::EncodeStatusRequest())));
      want = std::min(want, st.capacity);  // no more are built than can be admitted
      built = st.spare_streams;
      if (built >= want) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (timeline) {
      std::printf("  %lld spare streams built in %.2f s\n", static_cast<long long>(built),
                  std::chrono::duration<double>(Clock::now() - t_spares).count());
    }
  }
  // The subscriber.
  zmq::context_t ctx(2);
  zmq::socket_t sub(ctx, zmq::socket_type::sub);
  sub.set(zmq::sockopt::rcvhwm, 1000000);
  sub.set(zmq::sockopt::subscribe, "frame.");
  sub.set(zmq::sockopt::rcvtimeo, 100);
  sub.connect(pub);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the subscription reaches the daemon
  std::atomic<bool> done{false};
  std::vector<double> latency, delivery;
  std::map<int, std::vector<double>> by_second;  // latency by second of media (--timeline)
  std::int64_t degraded = 0, gaps = 0, frames = 0;
  std::map<std::string, std::int64_t> next;
  std::map<std::string, std::int64_t> last_seen;  // receive time of each stream's last frame
  std::thread receiver([&] {
    zmq::message_t topic, payload;
    while (!done.load()) {
      if (!sub.recv(topic)) continue;  // ZMQ_RCVTIMEO bounds the wait
      if (!sub.recv(payload)) continue;
      const std::int64_t now = MonotonicNs();
      const auto f =
          protocol::DecodeFrame({static_cast<const std::uint8_t*>(payload.data()), payload.size()});
      ++frames;
      auto it = next.find(f.stream);
      // seq 0 again: a new incarnation (a stream admitted again after it was shed), not a gap.
      if (it != next.end() && f.seq != it->second && f.seq != 0) gaps += std::abs(f.seq - it->second);
      next[f.stream] = f.seq + 1;
      last_seen[f.stream] = now;
      degraded += f.degraded;
      // Latency after a 1 s warm-up: every stream joins in the same 20 ms here, which real talkers do not.
      if (f.t_media < 1.0) continue;
      latency.push_back(static_cast<double>(f.t_publish_ns - f.t_capture_ns) / 1e3);
      if (timeline) by_second[static_cast<int>(f.t_media)].push_back(latency.back());
      delivery.push_back(static_cast<double>(now - f.t_publish_ns) / 1e3);
    }
  });
  // The feeder: one PUSH socket, N streams each with its own phase within the 20 ms tick.
  zmq::socket_t push(ctx, zmq::socket_type::push);
  push.set(zmq::sockopt::sndhwm, 1000000);
  push.set(zmq::sockopt::linger, 1000);
  push.connect(ing);
  const std::size_t chunks = static_cast<std::size_t>(seconds * 50.0);
  std::vector<std::int16_t> pcm(320);
  std::vector<std::size_t> next_label(static_cast<std::size_t>(n), 0);
  const auto t0 = Clock::now() + std::chrono::milliseconds(50);
  // Message k of the run goes to stream k % n, chunk k / n, at its own phase; sent in 1 ms batches.
  const std::size_t total = chunks * static_cast<std::size_t>(n);
  const double daemon_cpu0 = ProcessCpuUs(pid), bench_cpu0 = OwnCpuUs();
  const std::map<std::string, ThreadUse> threads0 = ThreadsOf(pid);
  std::vector<double> feed_late;  // ms after its due time that each hop was sent
  feed_late.reserve(total);
  std::size_t k = 0;
  while (k < total) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    const auto now = Clock::now();
    for (; k < total; ++k) {
      const std::size_t c = k / static_cast<std::size_t>(n);
      const int s = static_cast<int>(k % static_cast<std::size_t>(n));
      const auto due = t0 + std::chrono::microseconds(static_cast<std::int64_t>(c) * 20000 + s * 20000 / n);
      if (due > now) break;
      feed_late.push_back(std::chrono::duration<double, std::milli>(now - due).count());
      std::string id = "b";
      id += std::to_string(s);
      // The sentence, looped; media time runs on.
      const std::size_t at = (c * 320) % (audio.size() / 320 * 320);
      const auto end_us = static_cast<Micros>((c + 1) * 20000);
      protocol::PhonemesMsg pm{id, {}, -1};
      const Micros loop_us = static_cast<Micros>(audio.size() / 320 * 20000);
      auto& nl = next_label[static_cast<std::size_t>(s)];
      for (;;) {
        const std::size_t k = nl % labels.labels.size();
        const Micros base = static_cast<Micros>(nl / labels.labels.size()) * loop_us;
        const PhoneLabel& l = labels.labels[k];
        if (base + l.start > end_us + 500000) break;
        const Micros e = std::min(l.end, loop_us);
        if (l.start < loop_us)
          pm.events.push_back({inv.Name(l.phone), (base + l.start) / 1e6, (base + e) / 1e6});
        ++nl;
        if (k + 1 == labels.labels.size() && e < loop_us) {
          pm.events.push_back({"sil", (base + e) / 1e6, (base + loop_us) / 1e6});
        }
      }
      if (!pm.events.empty()) {
        pm.watermark = pm.events.back().end;
        push.send(zmq::buffer(protocol::EncodePhonemes(pm)), zmq::send_flags::none);
      }
      for (std::size_t i = 0; i < 320; ++i)
        pcm[i] = static_cast<std::int16_t>(std::lrint(audio[at + i] * 32767.0f));
      push.send(zmq::buffer(protocol::EncodeAudio(id, 16000, static_cast<std::int64_t>(c), pcm)),
                zmq::send_flags::none);
    }
  }
  const double daemon_cpu = ProcessCpuUs(pid) - daemon_cpu0, bench_cpu = OwnCpuUs() - bench_cpu0;
  const std::int64_t feed_end = MonotonicNs();
  std::string per_thread;
  for (const auto& [name, u] : ThreadsOf(pid)) {
    const auto was = threads0.find(name);
    const ThreadUse b = was == threads0.end() ? ThreadUse{} : was->second;
    const double hops = static_cast<double>(total);
    char part[160];
    std::snprintf(part, sizeof part, "%s%s %.1f us %.2f waits %.2f preempted", per_thread.empty() ? "" : ", ",
                  name.c_str(), (u.cpu_us - b.cpu_us) / hops, static_cast<double>(u.waits - b.waits) / hops,
                  static_cast<double>(u.preempted - b.preempted) / hops);
    per_thread += part;
  }
  // The capacity while every stream still talks (after, with no frames, it is the estimate again).
  const auto during =
      protocol::DecodeDaemonStatus(protocol::Bytes(clients::Request(ctl, protocol::EncodeStatusRequest())));
  std::this_thread::sleep_for(std::chrono::milliseconds(700));  // the look-ahead's frames
  const auto status =
      protocol::DecodeDaemonStatus(protocol::Bytes(clients::Request(ctl, protocol::EncodeStatusRequest())));
  done.store(true);
  receiver.join();
  for (auto& [sec, v] : by_second) {
    std::printf("  media second %d: %zu frames, latency p50 %.0f us, p99 %.0f us\n", sec, v.size(),
                Percentile(v, 50), Percentile(v, 99));
  }
  ::kill(pid, SIGTERM);
  ::waitpid(pid, nullptr, 0);
  std::remove(cfg.c_str());
  Row r;
  r.streams = n;
  r.frames = frames;
  for (const auto& st : status.streams) r.overruns += st.overruns;
  r.refused = status.streams_refused;
  r.capacity = during.capacity;
  r.served = static_cast<std::int64_t>(next.size());
  r.shed = status.streams_shed;
  r.estimate = status.capacity_estimate;
  for (const auto& [id, t] : last_seen) r.served_end += t > feed_end - 1000000000 ? 1 : 0;
  r.fps = static_cast<double>(frames) / seconds;
  r.p50 = Percentile(latency, 50);
  r.p99 = Percentile(latency, 99);
  r.max = latency.empty() ? 0 : *std::max_element(latency.begin(), latency.end());
  r.d50 = Percentile(delivery, 50);
  r.d99 = Percentile(delivery, 99);
  r.degraded = degraded;
  r.gaps = gaps;
  r.fed = static_cast<double>(frames) / static_cast<double>(total);
  r.feed_late = Percentile(feed_late, 99);
  r.daemon_cpu = daemon_cpu / static_cast<double>(total);
  r.bench_cpu = bench_cpu / static_cast<double>(total);
  r.per_thread = per_thread;
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"speechmeshd latency and capacity benchmark"};
  // By default the quick start's model and its held-out sentence (scripts/quickstart.sh makes them).
  const std::string demo = "demo-out/corpus/sentences/s040-espeak-en-us/";
  std::string model = "demo-out/model.smm", audio_path = demo + "audio.wav",
              labels_path = demo + "labels.lab";
  std::string daemon = std::string(SPEECHMESH_BINARY_DIR) + "/speechmeshd";
  std::vector<int> counts = {1, 50, 100, 200, 300};
  double seconds = 10;
  int rt = 0, threads = 0, capacity = 0, spares = -1;
  bool admit_all = false, timeline = false, baseline = false;
  std::string baseline_model;
  app.add_option("--model", model, "model file (default: the quick start's)")->capture_default_str();
  app.add_option("--threads", threads, "the daemon's daemon.inference_threads (0: one per core)");
  app.add_flag("--admit-all", admit_all,
               "admit every stream (daemon.capacity above the offered load); otherwise the daemon admits by "
               "its measured load, as it ships");
  app.add_flag("--baseline", baseline,
               "after each count, run it again as the daemon ran before admission by measured load: every "
               "stream admitted, with --baseline-model; prints both rows and their ratios");
  app.add_option("--baseline-model", baseline_model,
                 "the baseline's model (default: --model); e.g. one trained with train --min-leaf 1, the "
                 "forest before min_samples_leaf 5");
  app.add_option("--capacity", capacity,
                 "the daemon's daemon.capacity: streams beyond it are refused (0, the default: admission by "
                 "measured load)");
  app.add_flag("--timeline", timeline, "also print the latency of each second of media");
  app.add_option(
      "--spare-streams", spares,
      "the daemon's daemon.spare_streams: streams built ahead (default: the daemon's, 64); the run "
      "starts once they are built");
  app.add_option("--realtime-priority", rt, "the daemon's stream.realtime_priority (0: normal scheduling)");
  app.add_option("--audio", audio_path, "speech (16 kHz WAV; default: the quick start's held-out sentence)")
      ->capture_default_str();
  app.add_option("--labels", labels_path, "its labels")->capture_default_str();
  app.add_option("--streams", counts, "stream counts")->delimiter(',');
  app.add_option("--seconds", seconds, "media seconds per run");
  app.add_option("--daemon", daemon, "speechmeshd binary");
  CLI11_PARSE(app, argc, argv);
  if (baseline_model.empty()) baseline_model = model;
  for (const std::string& f : {model, audio_path, labels_path, baseline_model}) {
    if (!std::filesystem::exists(f)) {
      std::fprintf(stderr,
                   "daemon_bench: '%s' does not exist (run scripts/quickstart.sh for the defaults, "
                   "or pass --model, --audio and --labels)\n",
                   f.c_str());
      return 2;
    }
  }
  std::printf("model %s, speech %s\n", model.c_str(), audio_path.c_str());
  const auto inv = LoadInventory("");
  const std::vector<float> audio = ReadAudioFile(audio_path).samples;
  const LabelSequence labels = ReadLabelFile(labels_path, inv);
  std::printf(
      "speechmeshd at real-time pace, %.0f s of media per run, one 50 fps stream per talker, "
      "inference thread %s\n",
      seconds, rt > 0 ? ("SCHED_FIFO " + std::to_string(rt)).c_str() : "at normal priority");
  std::printf("%8s %-9s %10s %10s %10s %10s %10s %10s %9s %6s %9s %7s %7s %8s %5s %11s %10s %8s %11s\n",
              "streams", "run", "frames/s", "lat p50us", "lat p99us", "lat max us", "deliv p50", "deliv p99",
              "degraded", "gaps", "overruns", "served", "at end", "refused", "shed", "daemon us/f",
              "bench us/f", "frames %", "fed late ms");
  // Served in time, and really offered: a load generator that fell behind (on the same cores) did not.
  const auto in_time = [](const Row& r) {
    return r.p99 <= 5000 && r.degraded == 0 && r.gaps == 0 && r.overruns == 0 && r.feed_late <= 20.0;
  };
  const auto print = [&](const Row& r, const char* run, bool admitting) {
    std::printf(
        "%8d %-9s %10.0f %10.0f %10.0f %10.0f %10.0f %10.0f %9lld %6lld %9lld %7lld %7lld %8lld %5lld %11.1f "
        "%10.1f %8.1f %11.1f\n",
        r.streams, run, r.fps, r.p50, r.p99, r.max, r.d50, r.d99, static_cast<long long>(r.degraded),
        static_cast<long long>(r.gaps), static_cast<long long>(r.overruns), static_cast<long long>(r.served),
        static_cast<long long>(r.served_end), static_cast<long long>(r.refused),
        static_cast<long long>(r.shed), r.daemon_cpu, r.bench_cpu, 100.0 * r.fed, r.feed_late);
    std::printf("         per hop fed, by daemon thread: %s\n", r.per_thread.c_str());
    if (admitting) {
      std::printf(
          "         the daemon's capacity as the feed ended: %lld streams (%s; its load-time estimate "
          "%lld)\n",
          static_cast<long long>(r.capacity), capacity > 0 ? "daemon.capacity" : "measured load",
          static_cast<long long>(r.estimate));
    }
    std::fflush(stdout);
  };
  int best = 0, best_baseline = 0;
  double base_p99 = 0;
  std::vector<std::string> ratios;
  for (int n : counts) {
    const Row r = RunOnce(daemon, model, audio, labels, inv, n, seconds, rt, threads,
                          admit_all ? -1 : capacity, timeline, spares);
    print(r, admit_all ? "admit-all" : "shipped", !admit_all);
    if (n == counts.front()) base_p99 = r.p99;
    if (in_time(r)) best = std::max(best, n);
    if (!baseline) continue;
    // The same count, right after, as the daemon ran before admission by measured load: every stream
    // admitted, with the baseline model.
    const Row b =
        RunOnce(daemon, baseline_model, audio, labels, inv, n, seconds, rt, threads, -1, timeline, spares);
    print(b, "baseline", false);
    if (in_time(b)) best_baseline = std::max(best_baseline, n);
    char ratio[160];
    std::snprintf(ratio, sizeof ratio, "%d streams: p99 %.2fx, served %lld of %lld", n,
                  r.p99 > 0 ? b.p99 / r.p99 : 0.0, static_cast<long long>(r.served_end),
                  static_cast<long long>(b.served_end));
    ratios.emplace_back(ratio);
  }
  std::printf(
      "largest offered load served in time (p99 <= 5 ms of the served streams, no degraded frame, no gap, "
      "the hops fed at most 20 ms late at p99): %d streams; p99 at %d streams %.0f us "
      "(the unloaded reference)\n",
      best, counts.front(), base_p99);
  if (baseline) {
    std::printf("the baseline (every stream admitted, %s): served in time up to %d streams\n",
                baseline_model.c_str(), best_baseline);
    std::printf("baseline against shipped, in the same run:");
    for (const std::string& s : ratios) std::printf(" %s;", s.c_str());
    std::printf("\n");
  }
  return 0;
}
