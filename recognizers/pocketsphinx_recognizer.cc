#include "recognizers/pocketsphinx_recognizer.h"

#include <pocketsphinx.h>
#include <sphinxbase/cmn.h>
#include <sphinxbase/err.h>
#include <sphinxbase/feat.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <sstream>

#include "core/base/error.h"

namespace speechmesh {
namespace {

double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

std::string Num(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

// sphinxbase's log and its command-line table are process-wide: set up and use them under one lock.
std::mutex& InitMutex() {
  static std::mutex m;
  return m;
}

static_assert(std::is_same_v<mfcc_t, float>, "sphinxbase built with fixed-point MFCCs");

}  // namespace

PocketSphinxRecognizer::PocketSphinxRecognizer(const RecognizerConfig& config) : config_(config) {
  config_.Validate();
  namespace fs = std::filesystem;
  if (!fs::is_directory(config_.hmm) || !fs::exists(fs::path(config_.hmm) / "mdef")) {
    throw Error(
        "recognizer.hmm '" + config_.hmm +
        "': not a PocketSphinx acoustic model directory (no mdef; Debian's is in pocketsphinx-en-us)");
  }
  if (!fs::is_regular_file(config_.phone_lm)) {
    throw Error("recognizer.phone_lm '" + config_.phone_lm +
                "': no such file (Debian's is in pocketsphinx-en-us)");
  }
  block_samples_ = std::max<std::int64_t>(160, std::llround(config_.block_ms * 16.0));
  stability_samples_ = std::llround(config_.stability_ms * 16.0);
  hold_samples_ = std::llround(config_.hold_change_ms * 16.0);
  max_utterance_samples_ = std::llround(config_.max_utterance_ms * 16.0);
  const std::string beam = Num(config_.beam), pbeam = Num(config_.pbeam), lw = Num(config_.language_weight);
  std::lock_guard<std::mutex> lock(InitMutex());
  err_set_logfp(nullptr);
  cmd_ln_t* cl = cmd_ln_init(nullptr, ps_args(), TRUE, "-hmm", config_.hmm.c_str(), "-allphone",
                             config_.phone_lm.c_str(), "-beam", beam.c_str(), "-pbeam", pbeam.c_str(), "-lw",
                             lw.c_str(), "-cmn", "live", "-samprate", "16000",
                             // No voice activity detection: it drops frames (times would shift) and, past
                             // ~10 s in one utterance, shifts every segment's frames.
                             "-remove_silence", "no", nullptr);
  if (cl == nullptr) throw Error("recognizer: PocketSphinx refused its configuration");
  ps_ = ps_init(cl);
  cmd_ln_free_r(cl);  // the decoder keeps its own reference
  if (ps_ == nullptr) {
    throw Error("recognizer: PocketSphinx could not load the model '" + config_.hmm + "' with '" +
                config_.phone_lm + "'");
  }
  pending_.reserve(static_cast<std::size_t>(block_samples_));
  // The live CMN's starting estimate (the model's -cmninit), restored by Reset().
  cmn_t* cmn = ps_get_feat(ps_)->cmn_struct;
  cmn_init_.resize(static_cast<std::size_t>(cmn->veclen));
  cmn_live_get(cmn, cmn_init_.data());
}

PocketSphinxRecognizer::~PocketSphinxRecognizer() {
  if (ps_ != nullptr) {
    if (in_utterance_) ps_end_utt(ps_);
    ps_free(ps_);
  }
}

void PocketSphinxRecognizer::Reset() {
  if (in_utterance_) ps_end_utt(ps_);
  in_utterance_ = false;
  finished_ = false;
  pending_.clear();
  utterance_.clear();
  final_.clear();
  last_symbol_.clear();
  utterance_start_ = total_samples_ = decoded_samples_ = final_until_ = 0;
  cpu_seconds_ = 0.0;
  // As a new decoder: the prior mean, and no frames counted (cmn_live_set would count a full window).
  cmn_t* cmn = ps_get_feat(ps_)->cmn_struct;
  std::copy(cmn_init_.begin(), cmn_init_.end(), cmn->cmn_mean);
  std::fill(cmn->sum, cmn->sum + cmn->veclen, 0.0f);
  cmn->nframe = 0;
}

void PocketSphinxRecognizer::AcceptWaveform(std::span<const float> samples) {
  if (finished_) throw Error("recognizer: audio after InputFinished()");
  for (const float x : samples) {
    const float c = std::clamp(x, -1.0f, 1.0f);
    pending_.push_back(static_cast<std::int16_t>(std::lrint(c * 32767.0f)));
    if (static_cast<std::int64_t>(pending_.size()) == block_samples_) {
      DecodeBlock(pending_);
      pending_.clear();
    }
  }
  total_samples_ += static_cast<std::int64_t>(samples.size());
}

void PocketSphinxRecognizer::StartUtterance(std::int64_t at_sample) {
  // A new stream restarts PocketSphinx's frame count (segment times are stream-wide); the CMN estimate
  // carries over, as it does between utterances.
  if (ps_start_stream(ps_) < 0 || ps_start_utt(ps_) < 0)
    throw Error("recognizer: PocketSphinx could not start an utterance");
  in_utterance_ = true;
  utterance_start_ = at_sample;
}

void PocketSphinxRecognizer::DecodeBlock(std::span<const std::int16_t> block) {
  const double t0 = ThreadCpuSeconds();
  if (!in_utterance_) {
    StartUtterance(decoded_samples_);
    utterance_.clear();
  }
  if (ps_process_raw(ps_, block.data(), block.size(), FALSE, FALSE) < 0) {
    throw Error("recognizer: PocketSphinx failed to decode a block");
  }
  utterance_.insert(utterance_.end(), block.begin(), block.end());
  decoded_samples_ += static_cast<std::int64_t>(block.size());
  Harvest(false);
  if (decoded_samples_ - utterance_start_ >= max_utterance_samples_ && final_until_ > utterance_start_) {
    // A new utterance from the last final boundary: the audio since is decoded again.
    ps_end_utt(ps_);
    const auto keep_from = static_cast<std::size_t>(final_until_ - utterance_start_);
    std::vector<std::int16_t> tail(utterance_.begin() + static_cast<std::ptrdiff_t>(keep_from),
                                   utterance_.end());
    StartUtterance(final_until_);
    utterance_ = std::move(tail);
    if (!utterance_.empty() && ps_process_raw(ps_, utterance_.data(), utterance_.size(), FALSE, FALSE) < 0) {
      throw Error("recognizer: PocketSphinx failed to decode a block");
    }
  }
  cpu_seconds_ += ThreadCpuSeconds() - t0;
}

void PocketSphinxRecognizer::Harvest(bool all) {
  const std::int64_t final_limit =
      all ? std::numeric_limits<std::int64_t>::max() : decoded_samples_ - stability_samples_;
  for (ps_seg_t* seg = ps_seg_iter(ps_); seg != nullptr; seg = ps_seg_next(seg)) {
    int sf = 0, ef = 0;
    ps_seg_frames(seg, &sf, &ef);
    const std::int64_t end = utterance_start_ + static_cast<std::int64_t>(ef + 1) * 160;
    if (end <= final_until_) continue;  // final already (final_until_ never passes final_limit)
    const std::int64_t start = utterance_start_ + static_cast<std::int64_t>(sf) * 160;
    const std::string word = ps_seg_word(seg);
    const bool pause = word == "SIL" || (!word.empty() && word.front() == '+');
    if (end > final_limit) {
      // A pause in progress (silence or noise) is final up to the stability limit: sent on in pieces of at
      // least 100 ms, so that a long pause does not hold back every frame in it.
      const std::int64_t upto = utterance_start_ + (final_limit - utterance_start_) / 160 * 160;
      if (pause && start <= final_until_ && upto - final_until_ >= 1600) {
        final_.push_back({SamplesToMicros(final_until_), SamplesToMicros(upto), "SIL"});
        final_until_ = upto;
        last_symbol_ = "SIL";
      }
      ps_seg_free(seg);
      break;
    }
    const std::string symbol = pause ? std::string("SIL") : word;
    if (!all && hold_samples_ > 0 && symbol != last_symbol_ &&
        decoded_samples_ - std::max(start, final_until_) < hold_samples_) {
      // A new phone not yet held for long enough: later paths decide it (they may still relabel it).
      ps_seg_free(seg);
      break;
    }
    final_.push_back({SamplesToMicros(final_until_), SamplesToMicros(end), word});
    final_until_ = end;
    last_symbol_ = symbol;
  }
}

void PocketSphinxRecognizer::InputFinished() {
  if (finished_) return;
  const double t0 = ThreadCpuSeconds();
  if (!in_utterance_) {
    StartUtterance(decoded_samples_);
    utterance_.clear();
  }
  if (!pending_.empty()) {
    if (ps_process_raw(ps_, pending_.data(), pending_.size(), FALSE, FALSE) < 0) {
      throw Error("recognizer: PocketSphinx failed to decode a block");
    }
    decoded_samples_ += static_cast<std::int64_t>(pending_.size());
    pending_.clear();
  }
  ps_end_utt(ps_);
  Harvest(true);
  in_utterance_ = false;
  finished_ = true;
  // The segments tile the audio to its end.
  if (final_until_ < total_samples_) {
    if (!final_.empty() && final_.back().end == SamplesToMicros(final_until_) &&
        total_samples_ - final_until_ < 480) {
      final_.back().end = SamplesToMicros(total_samples_);
    } else {
      final_.push_back({SamplesToMicros(final_until_), SamplesToMicros(total_samples_), "SIL"});
    }
    final_until_ = total_samples_;
  }
  cpu_seconds_ += ThreadCpuSeconds() - t0;
}

std::size_t PocketSphinxRecognizer::TakeFinal(std::vector<RecognizedPhone>* out) {
  const std::size_t n = final_.size();
  out->insert(out->end(), std::make_move_iterator(final_.begin()), std::make_move_iterator(final_.end()));
  final_.clear();
  return n;
}

}  // namespace speechmesh
