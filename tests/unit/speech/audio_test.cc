#include "core/speech/audio.h"

#include <gtest/gtest.h>
#include <sndfile.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <numbers>

#include "core/base/error.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

// Writes interleaved float samples through libsndfile in the given format.
void WriteWithSndfile(const std::string& path, const std::vector<float>& interleaved, int channels, int rate,
                      int format) {
  SF_INFO info{};
  info.samplerate = rate;
  info.channels = channels;
  info.format = format;
  SNDFILE* sf = sf_open(path.c_str(), SFM_WRITE, &info);
  ASSERT_NE(sf, nullptr) << sf_strerror(nullptr);
  sf_writef_float(sf, interleaved.data(), static_cast<sf_count_t>(interleaved.size() / channels));
  sf_close(sf);
}

std::vector<float> StereoTones(std::size_t frames, int rate) {
  std::vector<float> x(2 * frames);
  for (std::size_t i = 0; i < frames; ++i) {
    x[2 * i] = static_cast<float>(0.5 * std::sin(2 * std::numbers::pi * 440.0 * i / rate));
    x[2 * i + 1] = static_cast<float>(0.25 * std::sin(2 * std::numbers::pi * 1000.0 * i / rate));
  }
  return x;
}

// Dominant frequency by a direct DFT scan in 5 Hz steps.
double DominantHz(const std::vector<float>& x, int rate, double lo, double hi) {
  double best = 0.0, best_hz = 0.0;
  for (double hz = lo; hz <= hi; hz += 5.0) {
    double re = 0.0, im = 0.0;
    for (std::size_t n = 0; n < x.size(); ++n) {
      re += x[n] * std::cos(2 * std::numbers::pi * hz * n / rate);
      im += x[n] * std::sin(2 * std::numbers::pi * hz * n / rate);
    }
    if (re * re + im * im > best) {
      best = re * re + im * im;
      best_hz = hz;
    }
  }
  return best_hz;
}

void ExpectErrorMentions(const std::function<void()>& f, const std::vector<std::string>& parts) {
  try {
    f();
    ADD_FAILURE() << "no error thrown";
  } catch (const Error& e) {
    for (const auto& p : parts) EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
  }
}

TEST(Audio, WavStereoIsMixedDownToTheMeanOfItsChannels) {
  test::TempDir dir;
  const auto x = StereoTones(8000, 16000);
  const std::string path = dir / "stereo.wav";
  WriteWithSndfile(path, x, 2, 16000, SF_FORMAT_WAV | SF_FORMAT_FLOAT);
  const Audio a = ReadAudioFile(path);
  EXPECT_EQ(a.sample_rate, 16000);
  EXPECT_EQ(a.source_channels, 2);
  ASSERT_EQ(a.samples.size(), 8000u);
  for (std::size_t i = 0; i < 8000; i += 97)
    EXPECT_NEAR(a.samples[i], 0.5f * (x[2 * i] + x[2 * i + 1]), 1e-6f);
}

TEST(Audio, FlacAndOggReadLikeTheWav) {
  test::TempDir dir;
  const auto x = StereoTones(16000, 16000);
  WriteWithSndfile(dir / "a.wav", x, 2, 16000, SF_FORMAT_WAV | SF_FORMAT_PCM_16);
  WriteWithSndfile(dir / "a.flac", x, 2, 16000, SF_FORMAT_FLAC | SF_FORMAT_PCM_16);
  WriteWithSndfile(dir / "a.ogg", x, 2, 16000, SF_FORMAT_OGG | SF_FORMAT_VORBIS);
  const Audio wav = ReadAudioFile(dir / "a.wav");
  const Audio flac = ReadAudioFile(dir / "a.flac");
  const Audio ogg = ReadAudioFile(dir / "a.ogg");
  ASSERT_EQ(wav.samples.size(), flac.samples.size());
  for (std::size_t i = 0; i < wav.samples.size(); ++i)
    ASSERT_EQ(wav.samples[i], flac.samples[i]) << i;  // lossless
  EXPECT_NE(flac.source_format.find("FLAC"), std::string::npos) << flac.source_format;
  EXPECT_NE(ogg.source_format.find("OGG"), std::string::npos) << ogg.source_format;
  // Vorbis is lossy: the same tones, not the same samples.
  ASSERT_NEAR(static_cast<double>(ogg.samples.size()), 16000.0, 2.0);
  double err = 0.0, energy = 0.0;
  for (std::size_t i = 1000; i < 15000; ++i) {
    err += std::pow(ogg.samples[i] - wav.samples[i], 2);
    energy += std::pow(wav.samples[i], 2);
  }
  EXPECT_LT(err / energy, 0.05);
}

TEST(Audio, ResamplesTo16kKeepingFrequencyAndDuration) {
  test::TempDir dir;
  std::vector<float> x(44100);
  for (std::size_t i = 0; i < x.size(); ++i)
    x[i] = static_cast<float>(0.5 * std::sin(2 * std::numbers::pi * 1000.0 * i / 44100.0));
  WriteWithSndfile(dir / "t.wav", x, 1, 44100, SF_FORMAT_WAV | SF_FORMAT_PCM_16);
  const Audio a = ReadAudioFile(dir / "t.wav");
  EXPECT_EQ(a.source_rate, 44100);
  EXPECT_EQ(a.sample_rate, 16000);
  EXPECT_EQ(a.samples.size(), 16000u);
  std::vector<float> mid(a.samples.begin() + 2000, a.samples.begin() + 6000);
  EXPECT_NEAR(DominantHz(mid, 16000, 500.0, 2000.0), 1000.0, 5.0);
  // Amplitude kept: RMS of a 0.5 sine is 0.354.
  double rms = 0.0;
  for (float v : mid) rms += v * v;
  EXPECT_NEAR(std::sqrt(rms / mid.size()), 0.5 / std::sqrt(2.0), 0.01);
}

TEST(Audio, KeepsNativeRateWhenAsked) {
  test::TempDir dir;
  WriteWithSndfile(dir / "t.wav", std::vector<float>(4410, 0.1f), 1, 44100, SF_FORMAT_WAV | SF_FORMAT_PCM_16);
  AudioReadOptions o;
  o.target_rate = 0;
  const Audio a = ReadAudioFile(dir / "t.wav", o);
  EXPECT_EQ(a.sample_rate, 44100);
  EXPECT_EQ(a.samples.size(), 4410u);
}

TEST(Audio, RealRecordingsFromSharedData) {
  const std::string arctic = test::SharedData("cmu-arctic/arctic_a0009.wav");
  const std::string bobby = test::SharedData("praat-textgrids/bobby.wav");
  SPEECHMESH_REQUIRE_DATA(arctic);
  const Audio a = ReadAudioFile(arctic);
  EXPECT_EQ(a.source_rate, 16000);
  EXPECT_EQ(a.samples.size(), (99084u - 44u) / 2u);  // 16-bit mono after a 44-byte header
  const Audio b = ReadAudioFile(bobby);
  EXPECT_EQ(b.source_rate, 48000);
  // bobby.wav is 1.195 s at 48 kHz.
  EXPECT_NEAR(static_cast<double>(b.samples.size()) / 16000.0, 1.195, 0.002);
}

TEST(Audio, HeaderlessS16lePcm) {
  const std::string raw = test::SharedData("librivox-alignments/goforward.raw");
  SPEECHMESH_REQUIRE_DATA(raw);
  AudioReadOptions o;
  o.raw_rate = 16000;
  const Audio a = ReadAudioFile(raw, o);
  EXPECT_EQ(a.samples.size(), 89160u / 2u);
  EXPECT_EQ(a.source_format, "raw s16le");
  // Decode by hand: the bytes are little-endian int16.
  std::ifstream in(raw, std::ios::binary);
  unsigned char b[2];
  in.seekg(2 * 20000);
  in.read(reinterpret_cast<char*>(b), 2);
  const auto v = static_cast<std::int16_t>(b[0] | (b[1] << 8));
  EXPECT_FLOAT_EQ(a.samples[20000], v / 32768.0f);
}

TEST(Audio, DecodeS16leMixesChannels) {
  const std::vector<std::byte> bytes = {std::byte{0x00}, std::byte{0x40}, std::byte{0x00}, std::byte{0xC0},
                                        std::byte{0xFF}, std::byte{0x7F}, std::byte{0xFF}, std::byte{0x7F}};
  const auto x = DecodeS16le(bytes, 2, "test");
  ASSERT_EQ(x.size(), 2u);
  EXPECT_FLOAT_EQ(x[0], 0.0f);  // 0x4000 and 0xC000 = +16384 and -16384
  EXPECT_FLOAT_EQ(x[1], 32767.0f / 32768.0f);
  EXPECT_THROW(DecodeS16le(std::span(bytes).first(3), 1, "odd"), Error);
}

TEST(Audio, ErrorsNameTheFileAndTheProblem) {
  test::TempDir dir;
  ExpectErrorMentions([&] { ReadAudioFile(dir / "missing.wav"); }, {"missing.wav", "no such file"});
  ExpectErrorMentions([&] { ReadAudioFile(dir.path().string()); }, {"is a directory"});
  test::WriteText(dir / "notes.wav", "this is not audio at all, just some text in a file\n");
  ExpectErrorMentions([&] { ReadAudioFile(dir / "notes.wav"); }, {"notes.wav", "unsupported"});
  WriteWithSndfile(dir / "empty.wav", {}, 1, 16000, SF_FORMAT_WAV | SF_FORMAT_PCM_16);
  ExpectErrorMentions([&] { ReadAudioFile(dir / "empty.wav"); }, {"empty.wav", "no audio samples"});
  WriteWithSndfile(dir / "short.wav", std::vector<float>(100, 0.1f), 1, 16000,
                   SF_FORMAT_WAV | SF_FORMAT_PCM_16);
  AudioReadOptions o;
  o.min_samples = 640;
  ExpectErrorMentions([&] { ReadAudioFile(dir / "short.wav", o); }, {"short.wav", "too short", "640"});
  test::WriteText(dir / "x.raw", "abcd");
  ExpectErrorMentions([&] { ReadAudioFile(dir / "x.raw"); }, {"x.raw", "sample rate"});
  o = {};
  o.raw_rate = 16000;
  test::WriteText(dir / "odd.raw", "abc");
  ExpectErrorMentions([&] { ReadAudioFile(dir / "odd.raw", o); }, {"odd.raw", "whole number"});
  if (::geteuid() != 0) {  // root reads everything
    WriteWithSndfile(dir / "locked.wav", std::vector<float>(1000, 0.1f), 1, 16000,
                     SF_FORMAT_WAV | SF_FORMAT_PCM_16);
    ::chmod((dir / "locked.wav").c_str(), 0);
    ExpectErrorMentions([&] { ReadAudioFile(dir / "locked.wav"); }, {"locked.wav", "cannot be read"});
  }
}

TEST(Audio, WriteWavRoundTripsAndLeavesNoTemporaryFile) {
  test::TempDir dir;
  std::vector<float> x = {0.0f, 0.5f, -0.5f, 0.25f};
  WriteWavFile(dir / "out.wav", x, 16000);
  AudioReadOptions o;
  o.target_rate = 0;
  const Audio a = ReadAudioFile(dir / "out.wav", o);
  ASSERT_EQ(a.samples.size(), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(a.samples[i], x[i], 1.0 / 32768);
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) files += e.is_regular_file() ? 1 : 0;
  EXPECT_EQ(files, 1);
}

TEST(Resampler, StreamingInSmallChunksMatchesWholeSignal) {
  std::vector<float> x(4800);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = static_cast<float>(std::sin(0.05 * i));
  const auto whole = Resample(x, 48000, 16000);
  Resampler r(48000, 16000);
  std::vector<float> out;
  std::vector<float> buf(256);
  for (std::size_t at = 0; at < x.size();) {
    const std::size_t n = std::min<std::size_t>(100, x.size() - at);
    const auto res = r.Process(std::span<const float>(x).subspan(at, n), buf, false);
    at += res.consumed;
    out.insert(out.end(), buf.begin(), buf.begin() + res.produced);
  }
  for (;;) {
    const auto res = r.Process({}, buf, true);
    if (res.produced == 0) break;
    out.insert(out.end(), buf.begin(), buf.begin() + res.produced);
  }
  ASSERT_GE(out.size(), 1590u);
  for (std::size_t i = 0; i < 1590; ++i) ASSERT_NEAR(out[i], whole[i], 1e-5f) << i;
  EXPECT_THROW(Resampler(0, 16000), Error);
}

}  // namespace
}  // namespace speechmesh
