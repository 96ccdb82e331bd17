#include "daemon/config.h"

#include "core/base/error.h"

namespace speechmesh::daemon {
namespace {

void Validate(const DaemonConfig& c) {
  c.recognizer.Validate();
  if (c.mic_retry_max_ms < c.mic_retry_initial_ms) {
    throw Error("'mic.retry_max_ms' must be at least 'mic.retry_initial_ms'");
  }
  const std::size_t colon = c.vmc_to.rfind(':');
  int port = 0;
  if (colon != std::string::npos && colon > 0) {
    try {
      port = std::stoi(c.vmc_to.substr(colon + 1));
    } catch (const std::exception&) {
      port = 0;
    }
  }
  if (port <= 0 || port > 65535)
    throw Error("'vmc.to' is '" + c.vmc_to + "': host:port expected (port 1..65535)");
  if (c.vmc_stream.empty()) throw Error("'vmc.stream' must name a stream");
  for (const std::string* e : {&c.publish, &c.ingest, &c.control}) {
    if (e->rfind("tcp://", 0) != 0 && e->rfind("ipc://", 0) != 0 && e->rfind("inproc://", 0) != 0) {
      throw Error("endpoint '" + *e + "' must start with tcp://, ipc:// or inproc://");
    }
  }
}

}  // namespace

const ConfigSchema<DaemonConfig>& DaemonConfigSchema() {
  using C = DaemonConfig;
  static const ConfigSchema<C> kSchema = [] {
    ConfigSchema<C> s({"daemon", "source", "stream", "publish", "ingest", "control", "security", "mic",
                       "file", "tts", "vmc", "recognizer"},
                      Validate);
    s.String(
        "daemon.model", "model file (from 'speechmesh train'); --model overrides", {},
        [](C & c) -> auto& { return c.model; });
    s.String(
        "daemon.inventory", "phoneme inventory TOML; empty = the installed config/phonemes.toml", {},
        [](C & c) -> auto& { return c.inventory; });
    s.String(
        "daemon.log_level", "log level", {"trace", "debug", "info", "warn", "error", "off"},
        [](C & c) -> auto& { return c.log_level; });
    s.Number(
        "daemon.status_interval_ms", "period of the status.<stream> messages", 50, 60000,
        [](C & c) -> auto& { return c.status_interval_ms; });
    s.Number(
        "daemon.max_streams", "most streams served at once (network streams beyond it are refused)", 1, 4096,
        [](C & c) -> auto& { return c.max_streams; });
    s.Number(
        "daemon.inference_threads",
        "inference threads; the streams are shared among them, each stream's frames stay on one; 0 = one per "
        "core",
        0, 64, [](C & c) -> auto& { return c.inference_threads; });
    s.Number(
        "daemon.capacity",
        "streams served at once; a new stream beyond it is refused and counted (streams_refused). 0 = "
        "admission by measured load: a first step from the load-time estimate (max_load x threads x 20 ms "
        "/ the model's cost per frame), then once a second from what the inference threads measured (their "
        "busy share, their frames, how many were late), and the newest streams shed when they fall behind "
        "(docs/architecture.md, \"Admission\")",
        0, 4096, [](C & c) -> auto& { return c.capacity; });
    s.Number(
        "daemon.max_load",
        "share of the inference threads' time the load-time estimate may fill with the synthesis it "
        "measures at load (on noise, with warm caches: a frame among a thousand streams costs more)",
        0.05, 1.0, [](C & c) -> auto& { return c.max_load; });
    s.Number(
        "daemon.max_busy",
        "with measured admission: the busy share of an inference thread, as it measures it, that admitted "
        "streams may fill, and the share of its cores the daemon may use; a thread whose frames are late "
        "while it, the daemon or the machine is busier than this sheds its newest streams",
        0.1, 1.0, [](C & c) -> auto& { return c.max_busy; });
    s.Number(
        "daemon.max_machine_busy",
        "with measured admission: the share of the machine's cores (the daemon's use and every other "
        "process's, from /proc/stat) that the admitted streams may bring it to: latency worsens before the "
        "cores are full, and a neighbour's use comes off the room",
        0.1, 1.0, [](C & c) -> auto& { return c.max_machine_busy; });
    s.Number(
        "daemon.late_ms",
        "with measured admission: a frame published more than this after its input arrived is late; while "
        "a thread has more than 0.5 % of its frames late in a second, no new stream is admitted (above 1 %, "
        "and saturated, it sheds)",
        0.5, 1000.0, [](C & c) -> auto& { return c.late_ms; });
    s.Number(
        "daemon.cost_factor",
        "a rehearsal knob: each frame is made to cost this many times the frame cost measured at load (a "
        "busy wait), as on a slower machine or beside a noisy neighbour, to see admission refuse and shed; "
        "applied on reload too",
        1.0, 10000.0, [](C & c) -> auto& { return c.cost_factor; });
    s.Number(
        "daemon.spare_streams",
        "streams kept built ahead (their buffers mapped and their synthesizer made, about 0.55 MiB each), "
        "by a thread at the lowest priority, so that a new stream is only named: a new stream's buffers "
        "cost about 0.5 ms of page faults on a 2-core VM, which many talkers joining at once (a restart) "
        "would put on the ingest thread ahead of every stream's audio. Set it to how many may join at once. "
        "With measured admission it also builds for the producers waiting for room, if they are more; it "
        "builds no more than daemon.max_streams and the capacity leave room for",
        0, 4096, [](C & c) -> auto& { return c.spare_streams; });
    s.String(
        "source.type", "where speech comes from", {"mic", "file", "network", "tts"},
        [](C & c) -> auto& { return c.source; });
    s.String(
        "source.stream", "stream id of the mic, file or tts source (network streams name themselves)", {},
        [](C & c) -> auto& { return c.stream; });
    s.Bool(
        "stream.post", "post-processing: the linear-phase low-pass and the bilabial constraint",
        [](C & c) -> auto& { return c.post; });
    s.Number(
        "stream.smoother_frames",
        "half-length L of the linear-phase low-pass: frames of look-ahead it takes (the bilabial constraint "
        "one more); -1: the model's",
        -1, 50, [](C & c) -> auto& { return c.smoother_frames; });
    s.Number(
        "stream.max_label_wait_ms",
        "media time the audio may run ahead of the phoneme labels before a frame is computed without them "
        "(counted as degraded); < 0 waits forever",
        -1, 60000, [](C & c) -> auto& { return c.max_label_wait_ms; });
    s.Number(
        "stream.ring_seconds", "audio each stream can buffer between its source and the inference thread",
        0.1, 60, [](C & c) -> auto& { return c.ring_seconds; });
    s.Number(
        "stream.label_capacity", "phoneme events each stream can hold ahead of the audio", 16, 65536,
        [](C & c) -> auto& { return c.label_capacity; });
    s.Number(
        "stream.realtime_priority",
        "SCHED_FIFO priority (1-99) of the inference threads, so that other processes cannot delay frames; "
        "0 = normal scheduling. Needs CAP_SYS_NICE (or an rtprio limit); refused, it warns and runs normally",
        0, 99, [](C & c) -> auto& { return c.realtime_priority; });
    s.String(
        "publish.endpoint", "ZeroMQ PUB endpoint for frame.<stream> and status.<stream>", {},
        [](C & c) -> auto& { return c.publish; });
    s.Number(
        "publish.hwm", "messages queued per subscriber before it is dropped (ZMQ_SNDHWM)", 1, 1000000,
        [](C & c) -> auto& { return c.publish_hwm; });
    s.String(
        "ingest.endpoint", "ZeroMQ PULL endpoint for audio, phonemes and end messages", {},
        [](C & c) -> auto& { return c.ingest; });
    s.Number(
        "ingest.max_message_bytes", "ZMQ_MAXMSGSIZE of the ingest socket", 1024, 1 << 26,
        [](C & c) -> auto& { return c.ingest_max_message_bytes; });
    s.Number(
        "ingest.max_chunk_samples", "most samples in one audio message", 1, 1 << 22,
        [](C & c) -> auto& { return c.ingest_max_chunk_samples; });
    s.Number(
        "ingest.block_ms",
        "a network stream whose queue is full holds the ingest socket this long (back-pressure to the "
        "sender) before its audio is dropped and counted as an overrun",
        0, 60000, [](C & c) -> auto& { return c.ingest_block_ms; });
    s.String(
        "control.endpoint", "ZeroMQ ROUTER endpoint (clients: REQ) for model, status and say requests", {},
        [](C & c) -> auto& { return c.control; });
    s.Number(
        "control.max_message_bytes", "ZMQ_MAXMSGSIZE of the control socket", 256, 1 << 24,
        [](C & c) -> auto& { return c.control_max_message_bytes; });
    s.Number(
        "control.linger_ms", "ZMQ_LINGER of every socket: how long shutdown waits for unsent messages", 0,
        10000, [](C & c) -> auto& { return c.linger_ms; });
    s.Bool(
        "security.allow_insecure_remote", "allow a non-loopback bind without CURVE encryption",
        [](C & c) -> auto& { return c.allow_insecure_remote; });
    s.String(
        "security.curve_secret_key",
        "the server's CURVE secret key (Z85, 40 characters; 'speechmeshd --curve-keypair' makes one); "
        "set, every socket requires CURVE",
        {}, [](C & c) -> auto& { return c.curve_secret_key; });
    s.String(
        "mic.device", "input device: a name or part of one; empty = the default input", {},
        [](C & c) -> auto& { return c.mic_device; });
    s.Number(
        "mic.sample_rate", "capture sample rate in Hz (resampled to the model's rate)", 8000, 192000,
        [](C & c) -> auto& { return c.mic_sample_rate; });
    s.Number(
        "mic.block_frames", "samples per PortAudio callback", 16, 16384,
        [](C & c) -> auto& { return c.mic_block_frames; });
    s.Number(
        "mic.retry_initial_ms", "first wait before reopening a vanished device (doubles each time)", 10,
        60000, [](C & c) -> auto& { return c.mic_retry_initial_ms; });
    s.Number(
        "mic.retry_max_ms", "longest wait between reopening attempts", 10, 600000,
        [](C & c) -> auto& { return c.mic_retry_max_ms; });
    s.Number(
        "mic.stall_ms", "no audio for this long means the device is gone", 50, 60000,
        [](C & c) -> auto& { return c.mic_stall_ms; });
    s.String(
        "mic.capture_command",
        "the program that captures (PortAudio runs in it, a child process the daemon can always kill); "
        "empty = this speechmeshd with --capture-helper",
        {}, [](C & c) -> auto& { return c.mic_capture_command; });
    s.String(
        "file.audio", "audio file to replay (WAV, FLAC, OGG)", {},
        [](C & c) -> auto& { return c.file_audio; });
    s.String(
        "file.labels", "its phoneme labels (HTK, TextGrid, JSON, plain); empty for a c model", {},
        [](C & c) -> auto& { return c.file_labels; });
    s.Number(
        "file.speed", "replay speed: 1 = real time, 2 = twice as fast, 0 = as fast as possible", 0, 1000,
        [](C & c) -> auto& { return c.file_speed; });
    s.Number(
        "file.label_lead_ms", "each phoneme event is sent this long before the audio reaches it", 0, 60000,
        [](C & c) -> auto& { return c.file_label_lead_ms; });
    s.Bool(
        "file.loop", "replay the file again and again", [](C & c) -> auto& { return c.file_loop; });
    s.String(
        "tts.voice",
        "voice of the say requests: espeak-ng's name (en-us) or engine:voice (espeak:en+m3, flite:slt)", {},
        [](C & c) -> auto& { return c.tts_voice; });
    s.String(
        "tts.output_device",
        "where the voice is played (by a child process, see playback_command): none, default, or an output "
        "device name (or part of one; speechmeshd --list-devices)",
        {}, [](C & c) -> auto& { return c.tts_output_device; });
    s.Number(
        "tts.output_delay_ms",
        "after a pause the voice starts this long after its audio went into the analysis, when its first "
        "frame is published; -1 = the model's look-ahead (what `speechmesh status` prints)",
        -1, 1000, [](C & c) -> auto& { return c.tts_output_delay_ms; });
    s.Number(
        "tts.output_stall_ms", "the output device took no audio for this long: it is gone", 50, 60000,
        [](C & c) -> auto& { return c.tts_output_stall_ms; });
    s.Number(
        "tts.output_retry_initial_ms", "first wait before reopening the output device after a failure", 10,
        600000, [](C & c) -> auto& { return c.tts_output_retry_initial_ms; });
    s.Number(
        "tts.output_retry_max_ms", "longest wait between reopening attempts", 10, 600000,
        [](C & c) -> auto& { return c.tts_output_retry_max_ms; });
    s.String(
        "tts.playback_command",
        "the program that plays the voice (PortAudio runs in it, a child process the daemon can always "
        "kill); empty = this speechmeshd with --playback-helper",
        {}, [](C & c) -> auto& { return c.tts_playback_command; });
    s.Number(
        "tts.idle_fps", "neutral frames per second published between utterances (0: the stream holds)", 0, 50,
        [](C & c) -> auto& { return c.tts_idle_fps; });
    s.Bool(
        "vmc.enabled",
        "send one stream's frames to an avatar app as blendshape weights over VMC (OSC/UDP), from a thread "
        "of the daemon (what `speechmesh vmc` does)",
        [](C & c) -> auto& { return c.vmc_enabled; });
    s.String(
        "vmc.to", "host:port of the avatar app's VMC receiver (VSeeFace, VNyan, Warudo: 39539)", {},
        [](C & c) -> auto& { return c.vmc_to; });
    s.String(
        "vmc.stream", "the stream that drives the avatar", {}, [](C & c) -> auto& { return c.vmc_stream; });
    s.String(
        "vmc.channels",
        "auto (the model's own kind: a blendshape model's arkit, else vrm), vrm (A I U E O), arkit "
        "(jawOpen, mouthClose, ...; a blendshape model's own) or meta (Meta's 15 visemes, from the face and "
        "the phoneme stream)",
        {"auto", "vrm", "arkit", "meta"}, [](C & c) -> auto& { return c.vmc_channels; });
    s.String(
        "recognizer.mode",
        "auto: streams whose source brings no labels (mic, a file without labels, network audio without "
        "phoneme messages) get recognised labels, and every stream does when the model was trained on "
        "recognised labels; always: every stream but tts; off: none (an x or p model then computes such "
        "frames without labels, degraded). Read at start: with a c model no recogniser is loaded",
        {"auto", "always", "off"}, [](C & c) -> auto& { return c.recognizer_mode; });
    s.Number(
        "recognizer.label_wait_ms",
        "stream.max_label_wait_ms for recognised streams: the recogniser's final labels are 150-400 ms "
        "behind "
        "the audio",
        -1, 60000, [](C & c) -> auto& { return c.recognizer_label_wait_ms; });
    s.Number(
        "recognizer.flush_ms",
        "at the end of a recognised input its source waits for the last labels; it gives up (and ends the "
        "input "
        "without them) when the recogniser has made no progress for this long",
        0, 60000, [](C & c) -> auto& { return c.recognizer_flush_ms; });
    AddRecognizerKeys(s, [](C& c) -> RecognizerConfig& { return c.recognizer; });
    return s;
  }();
  return kSchema;
}

bool IsLoopbackEndpoint(std::string_view e) {
  if (e.rfind("ipc://", 0) == 0 || e.rfind("inproc://", 0) == 0) return true;
  if (e.rfind("tcp://", 0) != 0) return false;
  std::string_view host = e.substr(6);
  if (!host.empty() && host.front() == '[') {
    const std::size_t close = host.find(']');
    if (close == std::string_view::npos) return false;
    host = host.substr(1, close - 1);
    return host == "::1";
  }
  host = host.substr(0, host.rfind(':'));
  if (host == "localhost") return true;
  // 127.0.0.0/8
  if (host.rfind("127.", 0) != 0) return false;
  int dots = 0;
  for (char c : host) {
    if (c == '.') {
      ++dots;
    } else if (c < '0' || c > '9') {
      return false;
    }
  }
  return dots == 3;
}

void CheckSecurity(const DaemonConfig& c) {
  if (!c.curve_secret_key.empty() && c.curve_secret_key.size() != 40) {
    throw Error("config 'security.curve_secret_key': a Z85 CURVE key has 40 characters, this one " +
                std::to_string(c.curve_secret_key.size()));
  }
  const std::pair<const char*, const std::string*> endpoints[] = {
      {"publish.endpoint", &c.publish}, {"ingest.endpoint", &c.ingest}, {"control.endpoint", &c.control}};
  for (const auto& [key, e] : endpoints) {
    if (IsLoopbackEndpoint(*e) || !c.curve_secret_key.empty() || c.allow_insecure_remote) continue;
    throw Error("config '" + std::string(key) + "' = '" + *e +
                "' is not a loopback address: set security.curve_secret_key (CURVE encryption) or "
                "security.allow_insecure_remote = true");
  }
}

}  // namespace speechmesh::daemon
