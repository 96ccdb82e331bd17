// Audio input: WAV, FLAC and OGG through libsndfile, headerless s16le PCM, mono mixdown, conversion to
// float in [-1, 1], and resampling to the model rate through libsamplerate.
//
// Functions here allocate and block on file I/O; they are for the offline path and for sources that load
// a file before streaming it. `Resampler` is the streaming form (no allocation after construction).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace speechmesh {

enum class AudioContainer {
  kAuto,      // by content through libsndfile; `.raw`/`.pcm`/`.s16` extensions mean headerless s16le
  kSndfile,   // anything libsndfile reads (WAV, FLAC, OGG/Vorbis, ...)
  kRawS16le,  // headerless signed 16-bit little-endian PCM, `raw_rate` and `raw_channels` required
};

enum class ResampleQuality { kBest, kMedium, kFastest };

struct AudioReadOptions {
  int target_rate = 16000;  // 0 keeps the file's own rate
  AudioContainer container = AudioContainer::kAuto;
  int raw_rate = 0;      // sample rate of headerless PCM
  int raw_channels = 1;  // interleaved channels of headerless PCM
  // A file with fewer samples than this after resampling is rejected (one analysis window).
  std::size_t min_samples = 0;
  ResampleQuality quality = ResampleQuality::kMedium;
};

struct Audio {
  std::vector<float> samples;  // mono, at `sample_rate`
  int sample_rate = 0;
  int source_rate = 0;
  int source_channels = 0;
  std::string source_format;  // e.g. "WAV (Microsoft) Signed 16 bit PCM", "raw s16le"
};

// Reads `path`, mixes down to mono, resamples to `options.target_rate`. Throws speechmesh::Error naming
// the file when it is missing, unreadable, of an unsupported format, empty or too short.
Audio ReadAudioFile(const std::string& path, const AudioReadOptions& options = {});

// Decodes headerless interleaved s16le PCM and mixes it down to mono floats. `name` is used in errors.
std::vector<float> DecodeS16le(std::span<const std::byte> bytes, int channels, const std::string& name);

// Resamples a whole signal. Returns the input unchanged when the rates agree.
std::vector<float> Resample(std::span<const float> input, int from_rate, int to_rate,
                            ResampleQuality quality = ResampleQuality::kMedium);

// Streaming sample-rate conversion over libsamplerate's full API. Not thread-safe; one object per
// stream. Process() does not allocate.
class Resampler {
 public:
  Resampler(int from_rate, int to_rate, ResampleQuality quality = ResampleQuality::kMedium);
  ~Resampler();
  Resampler(const Resampler&) = delete;
  Resampler& operator=(const Resampler&) = delete;

  struct Result {
    std::size_t consumed = 0;  // input samples used
    std::size_t produced = 0;  // output samples written
  };
  // Converts as much of `input` as fits in `output`. `end_of_input` flushes the filter's tail.
  Result Process(std::span<const float> input, std::span<float> output, bool end_of_input);
  void Reset();
  double ratio() const { return ratio_; }

 private:
  struct State;
  std::unique_ptr<State> state_;
  double ratio_;
};

// Writes mono float samples as 16-bit PCM WAV, atomically. Throws speechmesh::Error on failure.
void WriteWavFile(const std::string& path, std::span<const float> samples, int sample_rate);

}  // namespace speechmesh
