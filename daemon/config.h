// speechmeshd's configuration: every key declared once (core/base/config_schema.h) with its default, range
// and meaning; config/speechmeshd.toml is generated from this table (`speechmeshd --print-config`).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/base/config_schema.h"
#include "recognizers/phone_recognizer.h"

namespace speechmesh::daemon {

struct DaemonConfig {
  // [daemon]
  std::string model;      // path of the model file
  std::string inventory;  // phoneme inventory TOML; "" = the installed config/phonemes.toml
  std::string log_level = "info";
  double status_interval_ms = 1000.0;
  int max_streams = 256;
  int inference_threads = 0;       // 0 = one per core
  int capacity = 0;                // streams admitted at once; 0 = by measured load (daemon/admission.h)
  double max_load = 0.25;          // share of the inference threads' time the load-time estimate may fill
  double max_busy = 0.7;           // measured admission: the busy share admitted streams may fill
  double max_machine_busy = 0.75;  // measured admission: the machine's cores' share, with its neighbours
  double late_ms = 5.0;            // measured admission: a frame later than this after its input is late
  double cost_factor = 1.0;        // rehearsal: each frame costs this many times its load-time cost
  int spare_streams = 64;          // streams kept built ahead (Engine::RunSpares)
  // [source]
  std::string source = "network";  // mic | file | network | tts
  std::string stream = "default";  // the stream id of the mic, file and tts sources
  // [stream]
  bool post = true;
  int smoother_frames = -1;
  double max_label_wait_ms = 200.0;
  double ring_seconds = 4.0;
  int label_capacity = 1024;
  int realtime_priority = 0;  // SCHED_FIFO priority of the inference threads; 0 = normal scheduling
  // [publish] [ingest] [control]
  std::string publish = "tcp://127.0.0.1:5570";
  int publish_hwm = 1000;
  std::string ingest = "tcp://127.0.0.1:5571";
  int ingest_max_message_bytes = 1 << 18;
  int ingest_max_chunk_samples = 48000;
  double ingest_block_ms = 2000.0;
  std::string control = "tcp://127.0.0.1:5572";
  int control_max_message_bytes = 1 << 16;
  int linger_ms = 100;
  // [security]
  bool allow_insecure_remote = false;
  std::string curve_secret_key;  // Z85, 40 characters: the server's secret key; turns CURVE on
  // [mic]
  std::string mic_device;  // a device name (substring match), "" = the default input
  int mic_sample_rate = 16000;
  int mic_block_frames = 320;
  double mic_retry_initial_ms = 250.0;
  double mic_retry_max_ms = 5000.0;
  double mic_stall_ms = 500.0;
  std::string mic_capture_command;  // the capture helper; "" = this speechmeshd with --capture-helper
  // [file]
  std::string file_audio;
  std::string file_labels;
  double file_speed = 1.0;  // 1 = real time, 2 = twice as fast, 0 = as fast as possible
  double file_label_lead_ms = 500.0;
  bool file_loop = false;
  // [tts]
  std::string tts_voice = "en-us";
  std::string tts_output_device = "none";  // "none", "default" or a device name: where the voice is played
  double tts_idle_fps = 50.0;              // neutral frames per second between utterances (0: hold)
  double tts_output_delay_ms = -1.0;       // the voice's delay; -1 = the model's look-ahead
  double tts_output_stall_ms = 500.0;      // the device took no audio for this long: it is gone
  double tts_output_retry_initial_ms = 250.0;  // first wait before a new playback helper after a failure
  double tts_output_retry_max_ms = 5000.0;     // the wait doubles up to this while no device opens
  std::string tts_playback_command;            // the playback helper; "" = this speechmeshd --playback-helper
  // [vmc]: the daemon's own VMC output (daemon/vmc_output.h)
  bool vmc_enabled = false;
  std::string vmc_to = "127.0.0.1:39539";
  std::string vmc_stream = "default";
  std::string vmc_channels = "auto";
  // [recognizer]
  RecognizerConfig recognizer;
  std::string recognizer_mode = "auto";  // auto | always | off
  double recognizer_label_wait_ms = 600.0;
  double recognizer_flush_ms = 2000.0;
};

const ConfigSchema<DaemonConfig>& DaemonConfigSchema();

// Whether an endpoint is local (tcp on a loopback address, ipc or inproc).
bool IsLoopbackEndpoint(std::string_view endpoint);
// Refuses a non-loopback bind without CURVE keys unless allow_insecure_remote; checks the endpoints'
// syntax and the key's form. Throws speechmesh::Error naming the key.
void CheckSecurity(const DaemonConfig& c);

}  // namespace speechmesh::daemon
