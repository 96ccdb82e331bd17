#include "core/speech/audio.h"

#include <samplerate.h>
#include <sndfile.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/base/text.h"

namespace speechmesh {
namespace {

int SrcConverter(ResampleQuality q) {
  switch (q) {
    case ResampleQuality::kBest:
      return SRC_SINC_BEST_QUALITY;
    case ResampleQuality::kMedium:
      return SRC_SINC_MEDIUM_QUALITY;
    case ResampleQuality::kFastest:
      return SRC_SINC_FASTEST;
  }
  return SRC_SINC_MEDIUM_QUALITY;
}

[[noreturn]] void Fail(const std::string& path, const std::string& what) {
  throw Error("audio file '" + path + "': " + what);
}

bool HasRawExtension(const std::string& path) {
  const std::string ext = AsciiLower(std::filesystem::path(path).extension().string());
  return ext == ".raw" || ext == ".pcm" || ext == ".s16";
}

void CheckReadable(const std::string& path) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) Fail(path, "no such file");
  if (std::filesystem::is_directory(status)) Fail(path, "is a directory, not an audio file");
  if (::access(path.c_str(), R_OK) != 0) Fail(path, std::string("cannot be read: ") + std::strerror(errno));
}

std::string FormatName(int format) {
  SF_FORMAT_INFO major{};
  major.format = format & SF_FORMAT_TYPEMASK;
  std::string name = "unknown";
  if (sf_command(nullptr, SFC_GET_FORMAT_INFO, &major, sizeof(major)) == 0 && major.name) name = major.name;
  SF_FORMAT_INFO sub{};
  sub.format = format & SF_FORMAT_SUBMASK;
  if (sf_command(nullptr, SFC_GET_FORMAT_INFO, &sub, sizeof(sub)) == 0 && sub.name) {
    name += std::string(" ") + sub.name;
  }
  return name;
}

Audio ReadWithSndfile(const std::string& path) {
  SF_INFO info{};
  SNDFILE* sf = sf_open(path.c_str(), SFM_READ, &info);
  if (sf == nullptr) {
    const std::string why = sf_strerror(nullptr);
    Fail(path, "unsupported or unreadable audio format (" + why + ")");
  }
  Audio audio;
  audio.source_rate = info.samplerate;
  audio.source_channels = info.channels;
  audio.source_format = FormatName(info.format);
  if (info.channels <= 0 || info.samplerate <= 0) {
    sf_close(sf);
    Fail(path, "invalid header (channels " + std::to_string(info.channels) + ", rate " +
                   std::to_string(info.samplerate) + ")");
  }
  const std::size_t channels = static_cast<std::size_t>(info.channels);
  std::vector<float> block(4096 * channels);
  audio.samples.reserve(info.frames > 0 ? static_cast<std::size_t>(info.frames) : 0);
  for (;;) {
    const sf_count_t got = sf_readf_float(sf, block.data(), 4096);
    if (got <= 0) break;
    for (sf_count_t i = 0; i < got; ++i) {
      float sum = 0.0f;
      for (std::size_t c = 0; c < channels; ++c) sum += block[static_cast<std::size_t>(i) * channels + c];
      audio.samples.push_back(sum / static_cast<float>(channels));
    }
  }
  const int err = sf_error(sf);
  std::string why = err != 0 ? sf_strerror(sf) : "";
  sf_close(sf);
  if (err != 0) Fail(path, "decoding failed (" + why + ")");
  audio.sample_rate = audio.source_rate;
  return audio;
}

Audio ReadRaw(const std::string& path, const AudioReadOptions& options) {
  if (options.raw_rate <= 0) Fail(path, "headerless PCM needs its sample rate (raw rate not given)");
  if (options.raw_channels <= 0) Fail(path, "headerless PCM needs a positive channel count");
  const std::string bytes = ReadFileBytes(path, "audio file");
  Audio audio;
  audio.source_rate = options.raw_rate;
  audio.sample_rate = options.raw_rate;
  audio.source_channels = options.raw_channels;
  audio.source_format = "raw s16le";
  audio.samples = DecodeS16le(std::as_bytes(std::span(bytes)), options.raw_channels, path);
  return audio;
}

}  // namespace

std::vector<float> DecodeS16le(std::span<const std::byte> bytes, int channels, const std::string& name) {
  if (channels <= 0) throw Error("PCM '" + name + "': channel count must be positive");
  const std::size_t frame_bytes = 2 * static_cast<std::size_t>(channels);
  if (bytes.size() % frame_bytes != 0) {
    throw Error("PCM '" + name + "': " + std::to_string(bytes.size()) + " bytes is not a whole number of " +
                std::to_string(channels) + "-channel 16-bit frames");
  }
  const std::size_t frames = bytes.size() / frame_bytes;
  std::vector<float> out(frames);
  for (std::size_t i = 0; i < frames; ++i) {
    float sum = 0.0f;
    for (int c = 0; c < channels; ++c) {
      const std::size_t at = i * frame_bytes + 2 * static_cast<std::size_t>(c);
      const auto lo = static_cast<std::uint16_t>(bytes[at]);
      const auto hi = static_cast<std::uint16_t>(bytes[at + 1]);
      const auto v = static_cast<std::int16_t>(static_cast<std::uint16_t>(lo | (hi << 8)));
      sum += static_cast<float>(v) / 32768.0f;
    }
    out[i] = sum / static_cast<float>(channels);
  }
  return out;
}

Audio ReadAudioFile(const std::string& path, const AudioReadOptions& options) {
  CheckReadable(path);
  const bool raw = options.container == AudioContainer::kRawS16le ||
                   (options.container == AudioContainer::kAuto && HasRawExtension(path));
  Audio audio = raw ? ReadRaw(path, options) : ReadWithSndfile(path);
  if (audio.samples.empty()) Fail(path, "contains no audio samples");
  if (options.target_rate > 0 && options.target_rate != audio.sample_rate) {
    audio.samples = Resample(audio.samples, audio.sample_rate, options.target_rate, options.quality);
    audio.sample_rate = options.target_rate;
  }
  if (audio.samples.size() < options.min_samples) {
    Fail(path, "too short: " + std::to_string(audio.samples.size()) + " samples at " +
                   std::to_string(audio.sample_rate) + " Hz, shorter than one analysis window of " +
                   std::to_string(options.min_samples));
  }
  return audio;
}

struct Resampler::State {
  SRC_STATE* src = nullptr;
};

Resampler::Resampler(int from_rate, int to_rate, ResampleQuality quality)
    : state_(std::make_unique<State>()), ratio_(static_cast<double>(to_rate) / from_rate) {
  if (from_rate <= 0 || to_rate <= 0) {
    throw Error("resampler: rates must be positive (from " + std::to_string(from_rate) + " Hz to " +
                std::to_string(to_rate) + " Hz)");
  }
  if (src_is_valid_ratio(ratio_) == 0) {
    throw Error("resampler: ratio " + std::to_string(ratio_) + " is outside what libsamplerate supports");
  }
  int err = 0;
  state_->src = src_new(SrcConverter(quality), 1, &err);
  if (state_->src == nullptr) throw Error(std::string("resampler: ") + src_strerror(err));
}

Resampler::~Resampler() {
  if (state_ && state_->src) src_delete(state_->src);
}

Resampler::Result Resampler::Process(std::span<const float> input, std::span<float> output,
                                     bool end_of_input) {
  SRC_DATA data{};
  // libsamplerate does not flush its tail when handed a null input pointer, even with zero frames.
  static const float kNoInput = 0.0f;
  data.data_in = input.empty() ? &kNoInput : input.data();
  data.input_frames = static_cast<long>(input.size());
  data.data_out = output.data();
  data.output_frames = static_cast<long>(output.size());
  data.end_of_input = end_of_input ? 1 : 0;
  data.src_ratio = ratio_;
  const int err = src_process(state_->src, &data);
  if (err != 0) throw Error(std::string("resampler: ") + src_strerror(err));
  return {static_cast<std::size_t>(data.input_frames_used), static_cast<std::size_t>(data.output_frames_gen)};
}

void Resampler::Reset() { src_reset(state_->src); }

std::vector<float> Resample(std::span<const float> input, int from_rate, int to_rate,
                            ResampleQuality quality) {
  if (from_rate == to_rate) return {input.begin(), input.end()};
  Resampler r(from_rate, to_rate, quality);
  std::vector<float> out;
  out.reserve(static_cast<std::size_t>(static_cast<double>(input.size()) * r.ratio()) + 64);
  std::vector<float> block(8192);
  std::size_t at = 0;
  for (;;) {
    const bool end = true;  // the whole signal is given at once
    const auto res = r.Process(input.subspan(at), block, end);
    at += res.consumed;
    out.insert(out.end(), block.begin(), block.begin() + static_cast<std::ptrdiff_t>(res.produced));
    if (res.produced == 0 && at >= input.size()) break;
  }
  // libsamplerate's output length can differ from round(n * ratio) by a sample; make it exact.
  out.resize(static_cast<std::size_t>(std::llround(static_cast<double>(input.size()) * r.ratio())), 0.0f);
  return out;
}

void WriteWavFile(const std::string& path, std::span<const float> samples, int sample_rate) {
  ReplaceFileAtomically(path, [&](const std::string& tmp) {
    SF_INFO info{};
    info.samplerate = sample_rate;
    info.channels = 1;
    info.format = SF_FORMAT_WAV | SF_FORMAT_PCM_16;
    SNDFILE* sf = sf_open(tmp.c_str(), SFM_WRITE, &info);
    if (sf == nullptr) throw Error("cannot write '" + path + "': " + sf_strerror(nullptr));
    sf_command(sf, SFC_SET_CLIPPING, nullptr, SF_TRUE);
    const sf_count_t n = static_cast<sf_count_t>(samples.size());
    const sf_count_t wrote = sf_writef_float(sf, samples.data(), n);
    std::string why = sf_strerror(sf);
    const int closed = sf_close(sf);
    if (wrote != n || closed != 0) throw Error("cannot write '" + path + "': " + why);
  });
}

}  // namespace speechmesh
