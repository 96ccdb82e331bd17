#include "clients/clients.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>
#include <thread>
#include <zmq.hpp>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/base/percentile.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "platform/clock.h"
#include "platform/config_paths.h"

namespace speechmesh::clients {

void SecureSocket(zmq::socket_t& s, const Security& sec) {
  if (sec.server_key.empty()) return;
  char pub[41] = {}, secret[41] = {};
  if (zmq_curve_keypair(pub, secret) != 0) throw Error("CURVE is not available in this libzmq");
  s.set(zmq::sockopt::curve_serverkey, sec.server_key);
  s.set(zmq::sockopt::curve_publickey, std::string(pub));
  s.set(zmq::sockopt::curve_secretkey, std::string(secret));
}

std::string Request(const std::string& endpoint, const std::string& request, double timeout_s,
                    const Security& security) {
  zmq::context_t ctx(1);
  zmq::socket_t req(ctx, zmq::socket_type::req);
  req.set(zmq::sockopt::linger, 0);
  req.set(zmq::sockopt::rcvtimeo, static_cast<int>(timeout_s * 1000));
  SecureSocket(req, security);
  req.connect(endpoint);
  req.send(zmq::buffer(request), zmq::send_flags::none);
  zmq::message_t reply;
  if (!req.recv(reply)) {
    throw Error("no reply from '" + endpoint + "' within " + std::to_string(timeout_s) +
                " s (is speechmeshd running?)");
  }
  return reply.to_string();
}

SubscribeResult Subscribe(const SubscribeOptions& o) {
  zmq::context_t ctx(1);
  zmq::socket_t sub(ctx, zmq::socket_type::sub);
  sub.set(zmq::sockopt::linger, 0);
  sub.set(zmq::sockopt::rcvhwm, 100000);
  SecureSocket(sub, o.security);
  sub.connect(o.endpoint);
  // Frames of the stream (or all), and status messages, which also tell when the subscription is live.
  sub.set(zmq::sockopt::subscribe, o.stream.empty() ? std::string("frame.") : protocol::FrameTopic(o.stream));
  sub.set(zmq::sockopt::subscribe,
          o.stream.empty() ? std::string("status.") : protocol::StatusTopic(o.stream));
  std::optional<protocol::ModelInfo> model;
  if (o.vertices)
    model = protocol::DecodeModelReply(
        protocol::Bytes(Request(o.control, protocol::EncodeModelRequest(), 5.0, o.security)));
  // A PUB/SUB subscription takes a moment to reach the publisher (libzmq's "slow joiner"): wait for it
  // by the first status message or frame, within a second, before telling the caller.
  SubscribeResult r;
  std::map<std::string, std::int64_t> next_seq;
  std::map<std::string, protocol::StreamStatus> status;
  std::vector<double> latency, transit;
  std::ofstream out;
  const bool csv = o.out.size() > 4 && o.out.substr(o.out.size() - 4) == ".csv";
  std::string tmp;
  if (!o.out.empty()) {
    tmp = o.out + ".tmp";
    out.open(tmp);
    if (!out) throw Error("sub: cannot write '" + o.out + "'");
    out.precision(9);
  }
  bool header = false;
  const std::int64_t t0 = MonotonicNs();
  std::int64_t last_frame_ns = t0, last_print = t0;
  bool subscribed = false;
  auto mark_subscribed = [&] {
    if (!subscribed) {
      subscribed = true;
      if (o.on_subscribed) o.on_subscribed();
    }
  };
  std::int64_t since_print = 0;
  zmq::message_t topic, payload;
  for (;;) {
    const std::int64_t now = MonotonicNs();
    if (!subscribed && now - t0 > 1500000000LL) mark_subscribed();  // a daemon without status yet
    if (o.timeout_s > 0 && static_cast<double>(now - t0) / 1e9 > o.timeout_s) break;
    if (o.idle_timeout_s > 0 && subscribed &&
        static_cast<double>(now - last_frame_ns) / 1e9 > o.idle_timeout_s)
      break;
    if (o.count > 0 && r.received >= o.count) break;
    if (o.stop != nullptr && o.stop->load(std::memory_order_relaxed)) break;
    zmq::pollitem_t items[] = {{static_cast<void*>(sub), 0, ZMQ_POLLIN, 0}};
    zmq::poll(items, 1, std::chrono::milliseconds(20));
    if (!(items[0].revents & ZMQ_POLLIN)) continue;
    while (sub.recv(topic, zmq::recv_flags::dontwait)) {
      if (!topic.more() || !sub.recv(payload, zmq::recv_flags::none)) continue;
      const std::int64_t recv_ns = MonotonicNs();
      const std::string t = topic.to_string();
      const auto bytes =
          std::span<const std::uint8_t>(static_cast<const std::uint8_t*>(payload.data()), payload.size());
      if (t.rfind("status.", 0) == 0) {
        mark_subscribed();
        try {
          const protocol::StreamStatus st = protocol::DecodeStreamStatus(bytes);
          status[st.stream] = st;
        } catch (const protocol::DecodeError&) {
        }
        continue;
      }
      protocol::FrameMsg f;
      try {
        f = protocol::DecodeFrame(bytes);
      } catch (const protocol::DecodeError& e) {
        std::fprintf(stderr, "sub: bad frame: %s\n", e.what());
        continue;
      }
      if (!o.stream.empty() && f.stream != o.stream) continue;  // a longer id with the same prefix
      mark_subscribed();
      last_frame_ns = recv_ns;
      auto it = next_seq.find(f.stream);
      if (it != next_seq.end()) {
        if (f.seq > it->second) r.gaps += f.seq - it->second;
        if (f.seq < it->second && f.seq != 0) ++r.duplicates;
      }
      next_seq[f.stream] = f.seq + 1;
      latency.push_back(static_cast<double>(f.t_publish_ns - f.t_capture_ns) / 1e3);
      transit.push_back(static_cast<double>(recv_ns - f.t_publish_ns) / 1e3);
      if (out) {
        if (csv) {
          if (!header) {
            out << "stream,seq,t_media,degraded";
            for (std::size_t d = 0; d < f.coeffs.size(); ++d) out << ",y" << d + 1;
            out << "\n";
            header = true;
          }
          out << f.stream << "," << f.seq << "," << f.t_media << "," << (f.degraded ? 1 : 0);
          for (float c : f.coeffs) out << "," << c;
          out << "\n";
        } else {
          out << "{\"stream\":\"" << f.stream << "\",\"seq\":" << f.seq << ",\"t_media\":" << f.t_media
              << ",\"t_capture_ns\":" << f.t_capture_ns << ",\"t_publish_ns\":" << f.t_publish_ns
              << ",\"degraded\":" << (f.degraded ? "true" : "false") << ",\"coeffs\":[";
          for (std::size_t d = 0; d < f.coeffs.size(); ++d) out << (d ? "," : "") << f.coeffs[d];
          out << "]";
          if (model && static_cast<int>(f.coeffs.size()) == model->dim) {
            out << ",\"vertices\":[";
            const auto D = static_cast<std::size_t>(model->dim);
            for (std::size_t v = 0; v < model->mean.size(); ++v) {
              double x = model->mean[v];
              for (std::size_t d = 0; d < D; ++d)
                x += static_cast<double>(model->basis[v * D + d]) * f.coeffs[d];
              out << (v ? "," : "") << static_cast<float>(x);
            }
            out << "]";
          }
          out << "}\n";
        }
      }
      ++r.received;
      if (o.on_frame) o.on_frame(f);
      if (o.keep_frames) {
        r.frames.push_back(std::move(f));
      } else if (latency.size() > 100000) {  // a long run keeps the recent latencies only
        latency.erase(latency.begin(), latency.begin() + 50000);
        transit.erase(transit.begin(), transit.begin() + 50000);
      }
      ++since_print;
      if (o.count > 0 && r.received >= o.count) break;
    }
    if (!o.quiet && MonotonicNs() - last_print > 1000000000LL) {
      const double dt = static_cast<double>(MonotonicNs() - last_print) / 1e9;
      std::fprintf(stderr, "\rsub: %lld frames, %.1f fps, %lld gaps, latency p50 %.0f us p99 %.0f us   ",
                   static_cast<long long>(r.received), static_cast<double>(since_print) / dt,
                   static_cast<long long>(r.gaps), Percentile(latency, 50), Percentile(latency, 99));
      last_print = MonotonicNs();
      since_print = 0;
    }
    // A stream reported inactive after it has sent frames has ended.
    if (o.count == 0 && !o.stream.empty()) {
      auto st = status.find(o.stream);
      if (st != status.end() && !st->second.active && r.received > 0 && st->second.frames > 0 &&
          next_seq[o.stream] >= st->second.frames) {
        break;
      }
    }
  }
  if (!o.quiet) std::fprintf(stderr, "\n");
  if (out) {
    out.close();
    std::rename(tmp.c_str(), o.out.c_str());
  }
  r.latency_p50_us = Percentile(latency, 50);
  r.latency_p99_us = Percentile(latency, 99);
  r.latency_max_us = latency.empty() ? 0.0 : *std::max_element(latency.begin(), latency.end());
  r.transit_p50_us = Percentile(transit, 50);
  r.transit_p99_us = Percentile(transit, 99);
  r.seconds = static_cast<double>(MonotonicNs() - t0) / 1e9;
  for (auto& [k, v] : status) r.statuses.push_back(v);
  return r;
}

ReplayResult Replay(const ReplayOptions& o) {
  if (o.chunk_samples < 1 || o.chunk_samples > 48000)
    throw Error("replay: --chunk must be within 1..48000 samples");
  const Audio audio = ReadAudioFile(o.audio);
  std::optional<LabelSequence> labels;
  PhonemeInventory inv = LoadInventory(o.inventory);
  if (!o.labels.empty()) labels = ReadLabelFile(o.labels, inv);
  zmq::context_t ctx(1);
  zmq::socket_t push(ctx, zmq::socket_type::push);
  // A small queue: sends block (back-pressure from the daemon) rather than pile up, so that what is
  // queued at the end is delivered within the linger time before the process exits.
  push.set(zmq::sockopt::linger, o.linger_ms);
  push.set(zmq::sockopt::sndtimeo, o.send_timeout_ms);
  push.set(zmq::sockopt::sndhwm, 1000);
  SecureSocket(push, o.security);
  push.connect(o.to);
  auto send = [&](const std::string& m) {
    if (!push.send(zmq::buffer(m), zmq::send_flags::none)) {
      throw Error("replay: '" + o.to + "' took nothing for " + std::to_string(o.send_timeout_ms) +
                  " ms (is speechmeshd running there? does it need --server-key?)");
    }
  };
  // The daemon's refusal, if it is listened for: ingest is one-way, so it comes on the PUB socket.
  std::optional<zmq::socket_t> notices;
  if (!o.notices.empty()) {
    notices.emplace(ctx, zmq::socket_type::sub);
    SecureSocket(*notices, o.security);
    notices->set(zmq::sockopt::subscribe, protocol::RefusedTopic(o.stream));
    notices->connect(o.notices);
    std::this_thread::sleep_for(std::chrono::milliseconds(o.notice_wait_ms));  // the subscription travels
  }
  auto check_refused = [&](int wait_ms) {
    if (!notices) return;
    zmq::pollitem_t item{static_cast<void*>(*notices), 0, ZMQ_POLLIN, 0};
    if (zmq::poll(&item, 1, std::chrono::milliseconds(wait_ms)) == 0) return;
    zmq::message_t topic, payload;
    // The subscription is a prefix: refused.s1 hears refused.s13 too. Only this stream's counts.
    while (notices->recv(topic, zmq::recv_flags::dontwait)) {
      if (!topic.more() || !notices->recv(payload, zmq::recv_flags::dontwait)) continue;
      const protocol::RefusedMsg m =
          protocol::DecodeRefused({static_cast<const std::uint8_t*>(payload.data()), payload.size()});
      if (m.stream == o.stream)
        throw Error("replay: the daemon refused stream '" + m.stream + "': " + m.reason);
    }
  };
  ReplayResult r;
  // The pace counts from the moment the daemon took the first chunk: a connection that is slow to come up
  // delays the whole replay instead of turning its first second into a burst.
  auto t0 = std::chrono::steady_clock::now();
  std::size_t next_label = 0;
  const std::size_t n_labels = labels ? labels->labels.size() : 0;
  const auto lead = MillisToMicros(o.label_lead_ms);
  std::vector<std::int16_t> pcm;
  const auto chunk = static_cast<std::size_t>(o.chunk_samples);
  for (std::size_t at = 0; at < audio.samples.size(); at += chunk) {
    const std::size_t n = std::min(chunk, audio.samples.size() - at);
    const auto end_us = static_cast<Micros>((at + n) * 1000000 / 16000);
    protocol::PhonemesMsg pm;
    pm.stream = o.stream;
    while (next_label < n_labels && labels->labels[next_label].start <= end_us + lead) {
      const PhoneLabel& l = labels->labels[next_label++];
      pm.events.push_back({inv.Name(l.phone), MicrosToSeconds(l.start), MicrosToSeconds(l.end)});
    }
    if (!pm.events.empty()) {
      pm.watermark = next_label < n_labels ? MicrosToSeconds(labels->labels[next_label].start)
                                           : MicrosToSeconds(labels->labels.back().end);
      send(protocol::EncodePhonemes(pm));
      r.events += static_cast<std::int64_t>(pm.events.size());
    }
    pcm.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      // x 32768, as libsndfile scales 16-bit PCM, so that a 16-bit file goes over the wire unchanged.
      const long v = std::lrint(static_cast<double>(audio.samples[at + i]) * 32768.0);
      pcm[i] = static_cast<std::int16_t>(std::clamp(v, -32768L, 32767L));
    }
    send(protocol::EncodeAudio(o.stream, 16000, r.chunks, pcm));
    if (r.chunks == 0) {
      t0 = std::chrono::steady_clock::now();
      r.start_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(t0.time_since_epoch()).count();
    }
    ++r.chunks;
    r.samples += static_cast<std::int64_t>(n);
    check_refused(0);
    if (o.speed > 0) {
      std::this_thread::sleep_until(
          t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                   std::chrono::duration<double>(static_cast<double>(at + n) / 16000.0 / o.speed)));
    }
  }
  check_refused(o.notice_wait_ms);
  if (o.send_end) send(protocol::EncodeEnd(o.stream));
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

}  // namespace speechmesh::clients
