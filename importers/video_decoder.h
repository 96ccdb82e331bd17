// Decoding a video file with its audio (FFmpeg's libavformat, libavcodec, libswscale, libswresample): every
// video frame as an 8-bit grey image with its presentation time, and the first audio stream mixed down to
// mono float at its own rate. The only translation unit that includes FFmpeg's headers.
//
// Times are on the audio's clock: a frame's time is its presentation timestamp minus the audio stream's
// first sample's, in seconds, so time 0 is the first audio sample (docs/corpus-format.md, "Frame times").
//
// Allocates and blocks on file I/O; not thread-safe (one decoder, one thread). Every error names the file.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

namespace speechmesh {

struct GreyFrame {
  int width = 0;
  int height = 0;
  std::span<const std::uint8_t> pixels;  // row-major, width bytes a row
  double time_s = 0.0;
  int index = 0;  // 0, 1, ... in decoding (presentation) order
};

struct DecodedVideo {
  std::string video_codec, audio_codec;
  int width = 0, height = 0;
  double nominal_fps = 0.0;  // the stream's average frame rate
  int frames = 0;
  double duration_s = 0.0;  // of the video frames: last frame time - first + one nominal period
  std::vector<double> frame_times;
  std::vector<float> audio;  // mono, from the audio's first sample
  int audio_rate = 0;
  int audio_channels = 0;
};

// Decodes `path`, calling `on_frame` for each video frame in presentation order (the view is valid during
// the call only). Throws speechmesh::Error naming the file when it cannot be opened, is not a video, has
// no audio, uses a codec this FFmpeg cannot decode, or lasts less than min_seconds.
DecodedVideo DecodeVideo(const std::string& path, const std::function<void(const GreyFrame&)>& on_frame,
                         double min_seconds = 1.0);

}  // namespace speechmesh
