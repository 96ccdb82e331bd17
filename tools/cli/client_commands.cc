#include "tools/cli/client_commands.h"

#include <signal.h>
#include <time.h>

#include <cctype>
#include <cstdio>
#include <functional>
#include <iostream>
#include <memory>

#include "clients/clients.h"
#include "clients/vmc.h"
#include "clients/web_gateway.h"
#include "core/base/error.h"
#include "core/base/text.h"
#include "core/model/model_io.h"
#include "exporters/gltf.h"
#include "proxy/proxy.h"

namespace speechmesh::cli {

namespace {

// SIGINT and SIGTERM, blocked in this thread (and in every thread it starts after), for ReportUntil.
sigset_t BlockStopSignals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  return signals;
}

// Calls `report` every 10 s until one of `signals` arrives.
void ReportUntil(const sigset_t& signals, const std::function<void()>& report) {
  const timespec every{10, 0};
  while (sigtimedwait(&signals, nullptr, &every) < 0) report();
}

}  // namespace

Runner AddSubCommand(CLI::App& app) {
  auto o = std::make_shared<clients::SubscribeOptions>();
  auto model = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand("sub", "Record frames from speechmeshd and show live statistics");
  cmd->add_option("--endpoint", o->endpoint, "PUB endpoint of the daemon")->capture_default_str();
  cmd->add_option("--stream", o->stream, "Only this stream (default: all)");
  cmd->add_option("--count", o->count, "Stop after this many frames (0: when the stream ends)")
      ->capture_default_str();
  cmd->add_option("--timeout", o->timeout_s, "Stop after this many seconds (0: never)")
      ->capture_default_str();
  cmd->add_option("--idle-timeout", o->idle_timeout_s,
                  "Stop after this many seconds without a frame (0: never)")
      ->capture_default_str();
  cmd->add_option(
      "--out", o->out,
      "Write the frames: .jsonl (one frame per line), .csv (stream,seq,t_media,degraded,y1..yD) or "
      ".glb (an animation; needs --model)");
  cmd->add_flag("--vertices", o->vertices, "Add the vertices to each .jsonl line (fetches the model first)");
  cmd->add_option("--control", o->control, "Control endpoint, for --vertices")->capture_default_str();
  cmd->add_option("--model", *model, "The model file the daemon serves, for --out FILE.glb");
  cmd->add_option("--server-key", o->security.server_key,
                  "The daemon's CURVE public key (Z85), if CURVE is on");
  return [cmd, o, model] {
    if (!cmd->parsed()) return;
    clients::SubscribeOptions opt = *o;
    const bool glb = opt.out.size() > 4 && opt.out.substr(opt.out.size() - 4) == ".glb";
    if (glb && model->empty()) throw Error("sub: --out FILE.glb needs --model MODEL");
    const std::string glb_path = glb ? opt.out : "";
    if (glb) opt.out.clear();
    const clients::SubscribeResult r = clients::Subscribe(opt);
    std::printf(
        "frames %zu, gaps %lld, duplicates %lld, latency (t_publish - t_capture) p50 %.1f us, p99 %.1f us, "
        "max %.1f us; delivery p50 %.1f us, p99 %.1f us\n",
        r.frames.size(), static_cast<long long>(r.gaps), static_cast<long long>(r.duplicates),
        r.latency_p50_us, r.latency_p99_us, r.latency_max_us, r.transit_p50_us, r.transit_p99_us);
    if (glb) {
      if (r.frames.empty()) throw Error("sub: no frames arrived: nothing to write to '" + glb_path + "'");
      const FaceModel m = LoadModel(*model);
      Tracks y(static_cast<Eigen::Index>(r.frames.size()), m.pca.dim());
      for (std::size_t i = 0; i < r.frames.size(); ++i) {
        if (static_cast<int>(r.frames[i].coeffs.size()) != m.pca.dim()) {
          throw Error("sub: the frames have " + std::to_string(r.frames[i].coeffs.size()) +
                      " coefficients, the model '" + *model + "' " + std::to_string(m.pca.dim()));
        }
        for (int d = 0; d < m.pca.dim(); ++d)
          y(static_cast<Eigen::Index>(i), d) = r.frames[i].coeffs[static_cast<std::size_t>(d)];
      }
      WriteGlb(glb_path, m, y, m.visual_fps);
      std::printf("wrote %s (%zu frames)\n", glb_path.c_str(), r.frames.size());
    }
  };
}

Runner AddReplayCommand(CLI::App& app) {
  auto o = std::make_shared<clients::ReplayOptions>();
  CLI::App* cmd = app.add_subcommand(
      "replay", "Feed a recording to speechmeshd's network source, paced like live speech");
  cmd->add_option("--audio", o->audio, "Audio file (WAV, FLAC, OGG; resampled to 16 kHz)")->required();
  cmd->add_option("--labels", o->labels, "Its phoneme labels (HTK, TextGrid, JSON, plain)");
  cmd->add_option("--to", o->to, "The daemon's ingest endpoint")->capture_default_str();
  cmd->add_option("--stream", o->stream, "Stream id")->capture_default_str();
  cmd->add_option("--speed", o->speed, "1 = real time, 2 = twice as fast, 0 = as fast as possible")
      ->capture_default_str();
  cmd->add_option("--label-lead-ms", o->label_lead_ms, "Send each phoneme event this long before its audio")
      ->capture_default_str();
  cmd->add_option("--chunk", o->chunk_samples, "Samples per audio message")->capture_default_str();
  cmd->add_option("--inventory", o->inventory, "Phoneme inventory TOML for reading the labels");
  cmd->add_option("--server-key", o->security.server_key,
                  "The daemon's CURVE public key (Z85), if CURVE is on");
  o->notices = "tcp://127.0.0.1:5570";
  cmd->add_option("--publish", o->notices,
                  "The daemon's (or proxy's) PUB endpoint, where a refusal of the stream (the daemon at "
                  "capacity, say) is heard: the replay then stops with the daemon's reason. \"\" = not "
                  "listened for")
      ->capture_default_str();
  return [cmd, o] {
    if (!cmd->parsed()) return;
    const clients::ReplayResult r = clients::Replay(*o);
    std::printf("sent %lld chunks (%.2f s of audio) and %lld phoneme events to %s as stream '%s' in %.2f s\n",
                static_cast<long long>(r.chunks), static_cast<double>(r.samples) / 16000.0,
                static_cast<long long>(r.events), o->to.c_str(), o->stream.c_str(), r.seconds);
  };
}

Runner AddSayCommand(CLI::App& app) {
  auto text = std::make_shared<std::string>();
  auto to = std::make_shared<std::string>("tcp://127.0.0.1:5572");
  auto voice = std::make_shared<std::string>();
  auto key = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand("say", "Ask speechmeshd (source tts) to speak a text");
  cmd->add_option("text", *text, "What to say")->required();
  cmd->add_option("--to", *to, "The daemon's control endpoint")->capture_default_str();
  cmd->add_option("--voice", *voice,
                  "espeak-ng voice or engine:voice, e.g. flite:slt (default: the daemon's tts.voice)");
  cmd->add_option("--server-key", *key, "The daemon's CURVE public key (Z85), if CURVE is on");
  return [cmd, text, to, voice, key] {
    if (!cmd->parsed()) return;
    const std::string reply = clients::Request(*to, protocol::EncodeSay(*text, *voice), 5.0, {*key});
    const protocol::ReplyHeader h = protocol::DecodeReplyHeader(protocol::Bytes(reply));
    if (h.type == "error") throw Error("say: the daemon refused: " + h.error);
    std::printf("queued\n");
  };
}

Runner AddStatusCommand(CLI::App& app) {
  auto to = std::make_shared<std::string>("tcp://127.0.0.1:5572");
  CLI::App* cmd = app.add_subcommand("status", "Print speechmeshd's counters and latency per stream");
  cmd->add_option("--to", *to, "The daemon's control endpoint")->capture_default_str();
  return [cmd, to] {
    if (!cmd->parsed()) return;
    // An error reply (a proxy with no daemon up) is said as such, not as a malformed reply.
    auto ask = [&](const std::string& request) {
      std::string reply = clients::Request(*to, request);
      const protocol::ReplyHeader h = protocol::DecodeReplyHeader(protocol::Bytes(reply));
      if (h.type == "error") throw Error("'" + *to + "' answered: " + h.error);
      return reply;
    };
    const protocol::DaemonStatus s =
        protocol::DecodeDaemonStatus(protocol::Bytes(ask(protocol::EncodeStatusRequest())));
    const protocol::ModelInfo m =
        protocol::DecodeModelReply(protocol::Bytes(ask(protocol::EncodeModelRequest())));
    std::printf("model: %s, D = %d, %d vertices, %.0f fps, look-ahead %.0f ms\n", m.feature_set.c_str(),
                m.dim, m.vertices, m.fps, m.lookahead_ms);
    if (s.live_latency_ms > 0.0) {
      std::printf(
          "live budget: mouth to face at most %.0f ms on recognised streams (the recogniser included)\n",
          s.live_latency_ms);
    }
    std::printf("speechmeshd %s, up %.1f s, model %s, protocol errors %lld, reloads %lld (%lld rejected)\n",
                s.version.c_str(), s.uptime_s, s.model_sha256.substr(0, 16).c_str(),
                static_cast<long long>(s.protocol_errors), static_cast<long long>(s.reloads),
                static_cast<long long>(s.reload_failures));
    std::printf(
        "capacity %lld streams (%s admission; load-time estimate %lld), one frame %.1f us, %lld refused, "
        "%lld shed, %lld spare streams built\n",
        static_cast<long long>(s.capacity), s.admission.c_str(), static_cast<long long>(s.capacity_estimate),
        s.frame_cost_us, static_cast<long long>(s.streams_refused), static_cast<long long>(s.streams_shed),
        static_cast<long long>(s.spare_streams));
    if (s.daemons > 0) {
      std::printf("a proxy: %lld of %lld daemons answered\n", static_cast<long long>(s.daemons_up),
                  static_cast<long long>(s.daemons));
    }
    for (const auto& st : s.streams) {
      std::printf(
          "  %-16s %-8s %s labels %s frames %lld t %.2f s degraded %lld overruns %lld dropped %lld errors "
          "%lld "
          "device errors %lld voice dropped %lld latency p50 %.0f us p99 %.0f us max %.0f us; audio to face "
          "p50 %.0f "
          "ms p99 %.0f ms\n",
          st.stream.c_str(), st.source.c_str(), st.active ? "active" : "ended ", st.labels.c_str(),
          static_cast<long long>(st.frames), st.t_media, static_cast<long long>(st.degraded),
          static_cast<long long>(st.overruns), static_cast<long long>(st.dropped),
          static_cast<long long>(st.protocol_errors), static_cast<long long>(st.device_errors),
          static_cast<long long>(st.voice_dropped), st.latency_p50_us, st.latency_p99_us, st.latency_max_us,
          st.e2e_p50_ms, st.e2e_p99_ms);
      if (st.labels == "recognized") {
        std::printf(
            "  %-16s recognizer: labels behind the audio p50 %.0f ms p99 %.0f ms, real-time factor %.3f, "
            "audio dropped %lld samples\n",
            "", st.recognizer_lag_p50_ms, st.recognizer_lag_p99_ms, st.recognizer_rtf,
            static_cast<long long>(st.recognizer_dropped));
      }
    }
  };
}

Runner AddWebCommand(CLI::App& app) {
  auto o = std::make_shared<clients::WebGatewayOptions>();
  CLI::App* cmd = app.add_subcommand(
      "web", "Serve the browser viewer: the daemon's model and frames over WebSocket, the page over HTTP");
  cmd->add_option("--listen", o->listen,
                  "host:port to serve on (loopback unless --allow-remote; port 0: any)")
      ->capture_default_str();
  cmd->add_option("--control", o->control, "The daemon's control endpoint")->capture_default_str();
  cmd->add_option("--publish", o->publish, "The daemon's PUB endpoint")->capture_default_str();
  cmd->add_option("--server-key", o->security.server_key,
                  "The daemon's CURVE public key (Z85), if CURVE is on");
  cmd->add_option("--viewer-dir", o->viewer_dir, "The viewer page and its npm packages")
      ->default_str(clients::DefaultViewerDir());
  cmd->add_option("--files", o->files_dir,
                  "A folder served read-only at /files/ (for ?glb=/files/NAME.glb&audio=/files/NAME.wav)");
  cmd->add_option("--allow-origin", o->allowed_origins,
                  "A further Origin allowed to open the WebSocket (e.g. https://viewer.example)");
  cmd->add_flag("--allow-remote", o->allow_remote, "Allow a --listen address that is not loopback");
  cmd->add_option("--max-clients", o->max_clients, "Pages connected at once")->capture_default_str();
  cmd->add_option("--client-queue", o->client_queue, "Messages queued per page before its frames are dropped")
      ->capture_default_str();
  return [cmd, o] {
    if (!cmd->parsed()) return;
    // SIGINT and SIGTERM end the gateway: blocked here, before its threads start, and taken by sigtimedwait.
    const sigset_t signals = BlockStopSignals();
    clients::WebGateway gateway(*o);
    gateway.Start();
    std::printf("speechmesh web: viewer at %s (daemon %s, frames %s); Ctrl-C stops\n", gateway.url().c_str(),
                o->control.c_str(), o->publish.c_str());
    std::fflush(stdout);
    auto report = [&gateway] {
      const clients::WebGatewayStats s = gateway.stats();
      std::printf(
          "speechmesh web: daemon %s, %lld pages, frames in %lld, sent %lld, dropped %lld (slow pages) %lld "
          "(server), published -> sent p50 %.0f us p99 %.0f us max %.0f us\n",
          s.daemon_reachable ? "reachable" : "NOT reachable", static_cast<long long>(s.ws_open),
          static_cast<long long>(s.frames_in), static_cast<long long>(s.frames_sent),
          static_cast<long long>(s.frames_dropped), static_cast<long long>(s.frames_dropped_server),
          s.send_latency_p50_us, s.send_latency_p99_us, s.send_latency_max_us);
      std::fflush(stdout);
    };
    ReportUntil(signals, report);
    gateway.Stop();
    report();
  };
}

Runner AddProxyCommand(CLI::App& app) {
  auto o = std::make_shared<daemon::ProxyOptions>();
  auto backends = std::make_shared<std::vector<std::string>>();
  auto secret_file = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand(
      "proxy",
      "One set of endpoints for several daemons: their frames on one PUB, producers' streams sharded over "
      "them by stream id (consistent hashing; a stream whose daemon goes down moves on its next message), "
      "their status merged");
  cmd->add_option(
         "--daemon", *backends,
         "A daemon behind the proxy: PUBLISH,INGEST,CONTROL[,SERVER_KEY] (its three endpoints, and its CURVE "
         "public key if it has its own); once per daemon")
      ->required();
  cmd->add_option("--publish", o->publish, "The proxy's PUB endpoint (for render clients)")
      ->capture_default_str();
  cmd->add_option("--ingest", o->ingest, "The proxy's PULL endpoint (for producers)")->capture_default_str();
  cmd->add_option("--control", o->control, "The proxy's control endpoint (status, model)")
      ->capture_default_str();
  cmd->add_option("--server-key", o->server_key,
                  "The daemons' CURVE public key (Z85), if they share one (a key in --daemon overrides it)");
  cmd->add_option("--curve-secret-file", *secret_file,
                  "A file holding the proxy's own CURVE secret key (Z85): its endpoints then need CURVE");
  cmd->add_flag("--allow-insecure-remote", o->allow_insecure_remote,
                "Allow a non-loopback endpoint without CURVE encryption");
  cmd->add_option("--max-streams", o->max_streams, "Live streams routed at once")->capture_default_str();
  cmd->add_option("--block-ms", o->block_ms, "How long a daemon's full queue may hold the proxy's ingest")
      ->capture_default_str();
  cmd->add_option("--status-timeout-ms", o->status_timeout_ms, "How long status waits for the daemons")
      ->capture_default_str();
  return [cmd, o, backends, secret_file] {
    if (!cmd->parsed()) return;
    for (const std::string& b : *backends) o->daemons.push_back(daemon::ParseBackend(b));
    if (!secret_file->empty()) {
      std::string key = ReadFileBytes(*secret_file, "CURVE secret key");
      while (!key.empty() && std::isspace(static_cast<unsigned char>(key.back()))) key.pop_back();
      o->curve_secret_key = key;
    }
    const sigset_t signals = BlockStopSignals();
    daemon::Proxy proxy(*o);
    proxy.Start();
    std::printf("speechmesh proxy: %zu daemons; frames on %s, ingest on %s, control on %s; Ctrl-C stops\n",
                o->daemons.size(), o->publish.c_str(), o->ingest.c_str(), o->control.c_str());
    std::fflush(stdout);
    auto report = [&proxy] {
      const daemon::ProxyStats s = proxy.stats();
      std::string up;
      for (bool u : s.up) up += u ? '+' : '-';
      std::printf(
          "speechmesh proxy: daemons up [%s], %lld streams, messages %lld, forwarded %lld, moves %lld, "
          "dropped %lld, protocol errors %lld, refused %lld\n",
          up.c_str(), static_cast<long long>(s.streams), static_cast<long long>(s.messages),
          static_cast<long long>(s.forwarded), static_cast<long long>(s.moves),
          static_cast<long long>(s.dropped), static_cast<long long>(s.protocol_errors),
          static_cast<long long>(s.refused));
      std::fflush(stdout);
    };
    ReportUntil(signals, report);
    proxy.Stop();
    report();
  };
}

Runner AddVmcCommand(CLI::App& app) {
  auto o = std::make_shared<clients::VmcOptions>();
  auto to = std::make_shared<std::string>("127.0.0.1:39539");
  auto channels = std::make_shared<std::string>("auto");
  CLI::App* cmd = app.add_subcommand(
      "vmc",
      "Drive a VMC avatar app (VSeeFace, VNyan, Warudo, ...): one stream's frames as blendshape weights "
      "(VRM's A I U E O, ARKit's names, or Meta's 15 visemes) over OSC/UDP, /VMC/Ext/Blend/Val and /Apply "
      "per frame");
  cmd->add_option("--stream", o->stream, "The stream that drives the avatar")->required();
  cmd->add_option("--to", *to, "host:port of the avatar app's VMC receiver")->capture_default_str();
  cmd->add_option("--channels", *channels,
                  "auto (the model's own kind: a blendshape model's arkit, else vrm), vrm (A, I, U, E, O), "
                  "arkit (jawOpen, mouthClose, ...; a blendshape model's own), or meta (sil, PP, FF, TH, DD, "
                  "kk, CH, SS, nn, RR, aa, E, ih, oh, ou: the face and the phoneme stream)")
      ->check(CLI::IsMember({"auto", "vrm", "arkit", "meta"}))
      ->capture_default_str();
  cmd->add_option("--endpoint", o->endpoint, "The daemon's (or proxy's) PUB endpoint")->capture_default_str();
  cmd->add_option("--control", o->control, "The daemon's (or proxy's) control endpoint, for the model")
      ->capture_default_str();
  cmd->add_option("--server-key", o->security.server_key,
                  "The daemon's CURVE public key (Z85), if CURVE is on");
  cmd->add_option("--count", o->count, "Stop after this many frames (0: never)")->capture_default_str();
  cmd->add_option("--timeout", o->timeout_s, "Stop after this many seconds (0: never)")
      ->capture_default_str();
  return [cmd, o, to, channels] {
    if (!cmd->parsed()) return;
    if (*channels != "auto") o->channels = ParseChannelSet(*channels);
    const std::size_t colon = to->rfind(':');
    if (colon == std::string::npos || colon == 0) throw Error("vmc --to '" + *to + "': host:port expected");
    o->host = to->substr(0, colon);
    try {
      o->port = std::stoi(to->substr(colon + 1));
    } catch (const std::exception&) {
      throw Error("vmc --to '" + *to + "': the port is not a number");
    }
    const clients::VmcResult r = clients::RunVmc(*o);
    std::printf("speechmesh vmc: %lld frames, %lld bundles sent to %s, %lld send errors\n",
                static_cast<long long>(r.frames), static_cast<long long>(r.bundles), to->c_str(),
                static_cast<long long>(r.send_errors));
  };
}

}  // namespace speechmesh::cli
