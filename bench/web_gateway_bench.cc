// What `speechmesh web` adds to a frame's latency, measured through the real daemon, gateway and sockets.
//
// For each case (streams x pages): a private speechmeshd (network source) on loopback, the gateway
// (in this process, as `speechmesh web` runs it), `pages` WebSocket clients each subscribed to every
// stream (not the warm-up stream that opens the run) and reading in its own thread, and `streams` copies of a
// recording replayed at real-time pace. Beside them, in the same run, a plain ZeroMQ subscriber of the
// daemon: the baseline. Reported per case:
//   - gateway: frame published (the daemon's t_publish_ns) -> written to a page's socket, p50/p99, as the
//     gateway measures it (`speechmesh web` prints the same figures, /stats serves them);
//   - page: t_publish -> received by a page (the browser's side of the socket), p50/p99;
//   - direct: t_publish -> received by the ZeroMQ subscriber, p50/p99, and the ratio page / direct;
//   - frames each page missed (gaps) and frames the gateway dropped.
// Usage: web_gateway_bench --model MODEL --audio WAV [--labels LAB] [--streams 1,8] [--pages 1,8]
#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <map>
#include <thread>
#include <zmq.hpp>

#include "clients/clients.h"
#include "clients/web_gateway.h"
#include "core/base/percentile.h"
#include "platform/clock.h"
#include "tests/support/daemon_process.h"
#include "tests/support/web_page.h"

namespace {

using namespace speechmesh;

struct Case {
  int streams = 0, pages = 0;
  double gw50 = 0, gw99 = 0, page50 = 0, page99 = 0, direct50 = 0, direct99 = 0;
  std::int64_t page_frames = 0, expected = 0, gaps = 0, dropped = 0;
};

Case Run(const std::string& daemon, const std::string& model, const std::string& audio,
         const std::string& labels, int streams, int pages) {
  const std::string pub = "tcp://127.0.0.1:" + std::to_string(clients::FreeLoopbackPort());
  const std::string ing = "tcp://127.0.0.1:" + std::to_string(clients::FreeLoopbackPort());
  const std::string ctl = "tcp://127.0.0.1:" + std::to_string(clients::FreeLoopbackPort());
  const std::string cfg = "/tmp/speechmesh-webbench-" + std::to_string(getpid()) + ".toml";
  std::ofstream(cfg) << "[daemon]\nmodel = \"" << model
                     << "\"\nlog_level = \"warn\"\nmax_streams = " << streams + 1
                     << "\n[publish]\nendpoint = \"" << pub << "\"\n[ingest]\nendpoint = \"" << ing
                     << "\"\n[control]\nendpoint = \"" << ctl << "\"\n[recognizer]\nmode = \"off\"\n";
  const pid_t pid = clients::SpawnProcess({daemon, "--config", cfg});
  if (!clients::WaitForControl(ctl, pid)) throw std::runtime_error(daemon + " did not start");

  clients::WebGatewayOptions o;
  o.listen = "127.0.0.1:0";
  o.control = ctl;
  o.publish = pub;
  clients::WebGateway gateway(o);
  gateway.Start();

  std::atomic<bool> done{false};
  // The baseline: the daemon's own PUB socket, read directly.
  std::vector<double> direct;
  std::thread direct_thread([&] {
    zmq::context_t ctx(1);
    zmq::socket_t sub(ctx, zmq::socket_type::sub);
    sub.set(zmq::sockopt::rcvtimeo, 100);
    sub.set(zmq::sockopt::subscribe, "frame.");
    sub.connect(pub);
    zmq::message_t topic, payload;
    while (!done.load()) {
      if (!sub.recv(topic) || !sub.recv(payload)) continue;
      const std::int64_t now = MonotonicNs();
      const auto f =
          protocol::DecodeFrame({static_cast<const std::uint8_t*>(payload.data()), payload.size()});
      if (f.stream != "warmup") direct.push_back(static_cast<double>(now - f.t_publish_ns) / 1e3);
    }
  });
  // The pages.
  std::vector<std::vector<double>> page_latency(static_cast<std::size_t>(pages));
  std::vector<std::int64_t> page_gaps(static_cast<std::size_t>(pages), 0), page_frames(page_gaps);
  std::vector<std::thread> page_threads;
  std::atomic<int> subscribed{0};
  for (int p = 0; p < pages; ++p) {
    page_threads.emplace_back([&, p] {
      clients::WebPage page(gateway.port());
      if (!page.open()) throw std::runtime_error("a page could not connect: " + page.error());
      std::vector<std::string> names;  // not the warm-up stream, whose burst would count in the figures
      for (int s = 0; s < streams; ++s) names.push_back("s" + std::to_string(s));
      page.Subscribe(names);
      (void)page.ReadType("subscribed");
      subscribed.fetch_add(1);
      std::map<std::string, std::int64_t> next;
      while (!done.load()) {
        const std::string m = page.Read();
        if (m.empty()) continue;
        const std::int64_t now = MonotonicNs();
        if (protocol::DecodeReplyHeader(protocol::Bytes(m)).type != "frame") continue;
        const auto f = protocol::DecodeFrame(protocol::Bytes(m));
        auto& n = next[f.stream];
        if (f.seq != n) page_gaps[static_cast<std::size_t>(p)] += std::abs(f.seq - n);
        n = f.seq + 1;
        ++page_frames[static_cast<std::size_t>(p)];
        page_latency[static_cast<std::size_t>(p)].push_back(static_cast<double>(now - f.t_publish_ns) / 1e3);
      }
    });
  }
  while (subscribed.load() < pages) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  // Until frames reach the gateway (ZeroMQ's subscription takes a moment): a warm-up stream.
  clients::ReplayOptions warm;
  warm.audio = audio;
  warm.to = ing;
  warm.stream = "warmup";
  warm.speed = 0.0;
  for (int i = 0; i < 50 && gateway.stats().frames_in == 0; ++i) {
    if (i % 10 == 0) clients::Replay(warm);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const clients::WebGatewayStats before = gateway.stats();
  std::vector<std::thread> feeders;
  for (int s = 0; s < streams; ++s) {
    feeders.emplace_back([&, s] {
      std::this_thread::sleep_for(std::chrono::microseconds(20000 * s / streams));  // own phase in the tick
      clients::ReplayOptions r;
      r.audio = audio;
      r.labels = labels;
      r.to = ing;
      r.stream = "s" + std::to_string(s);
      r.speed = 1.0;
      clients::Replay(r);
    });
  }
  for (auto& f : feeders) f.join();
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // the last frames (look-ahead, end)
  const clients::WebGatewayStats after = gateway.stats();
  done.store(true);
  for (auto& t : page_threads) t.join();
  direct_thread.join();
  gateway.Stop();
  ::kill(pid, SIGTERM);
  ::waitpid(pid, nullptr, 0);
  std::remove(cfg.c_str());

  Case c;
  c.streams = streams;
  c.pages = pages;
  c.gw50 = after.send_latency_p50_us;  // over every send of the run (the warm-up's are a few)
  c.gw99 = after.send_latency_p99_us;
  std::vector<double> all;
  for (std::size_t p = 0; p < page_latency.size(); ++p) {
    all.insert(all.end(), page_latency[p].begin(), page_latency[p].end());
    c.gaps += page_gaps[p];
    c.page_frames += page_frames[p];
  }
  c.page50 = Percentile(all, 50);
  c.page99 = Percentile(all, 99);
  c.direct50 = Percentile(direct, 50);
  c.direct99 = Percentile(direct, 99);
  c.expected = static_cast<std::int64_t>(direct.size()) * pages;
  c.dropped = after.frames_dropped - before.frames_dropped;
  return c;
}

std::vector<int> Parse(const std::string& s) {
  std::vector<int> v;
  std::size_t start = 0;
  while (start < s.size()) {
    const std::size_t comma = s.find(',', start);
    v.push_back(std::stoi(s.substr(start, comma - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"web_gateway_bench: the latency `speechmesh web` adds, against a direct ZeroMQ subscriber"};
  std::string model, audio, labels, streams = "1,8", pages = "1,8";
  app.add_option("--model", model, "Model file")->required();
  app.add_option("--audio", audio, "A recording, replayed at real time per stream")->required();
  app.add_option("--labels", labels, "Its labels");
  app.add_option("--streams", streams, "Stream counts")->capture_default_str();
  app.add_option("--pages", pages, "Page counts")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  const std::string daemon = std::string(SPEECHMESH_BINARY_DIR) + "/speechmeshd";
  std::printf("%7s %5s | %9s %9s | %9s %9s | %9s %9s | %6s | %9s %5s %7s\n", "streams", "pages", "gw p50",
              "gw p99", "page p50", "page p99", "zmq p50", "zmq p99", "ratio", "frames", "gaps", "dropped");
  for (int s : Parse(streams)) {
    for (int p : Parse(pages)) {
      const Case c = Run(daemon, model, audio, labels, s, p);
      std::printf(
          "%7d %5d | %6.0f us %6.0f us | %6.0f us %6.0f us | %6.0f us %6.0f us | %6.2f | %9lld %5lld %7lld\n",
          c.streams, c.pages, c.gw50, c.gw99, c.page50, c.page99, c.direct50, c.direct99,
          c.direct50 > 0 ? c.page50 / c.direct50 : 0.0, static_cast<long long>(c.page_frames),
          static_cast<long long>(c.gaps), static_cast<long long>(c.dropped));
      std::fflush(stdout);
    }
  }
  std::printf(
      "gw: published -> written to the page's socket (the gateway's figure); page: published -> received by\n"
      "the page; zmq: published -> received by a direct ZeroMQ subscriber (the baseline, same run); ratio:\n"
      "page p50 / zmq p50. frames: received by all pages (each page gets every stream's frames).\n");
  return 0;
}
