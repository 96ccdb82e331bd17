#include "daemon/recognition.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>

#include "core/base/error.h"
#include "daemon/stream.h"
#include "platform/thread_name.h"

namespace speechmesh::daemon {
namespace {

std::int64_t PosToUs(std::int64_t pos) { return pos * 125 / 2; }  // 16 kHz samples to microseconds
constexpr std::size_t kLagWindow = 128;

}  // namespace

RecognizerFeed::RecognizerFeed(Stream* stream, std::unique_ptr<PhoneRecognizer> rec,
                               const PhonemeInventory& inventory, std::size_t ring_samples)
    : stream_(stream), rec_(std::move(rec)), inventory_(&inventory), samples_(ring_samples), chunks_(4096) {
  scratch_.resize(ring_samples);
  lags_.assign(kLagWindow, -1);
}

void RecognizerFeed::Push(std::span<const float> samples, std::int64_t pos) {
  if (samples.empty() || detached_.load(std::memory_order_relaxed)) return;
  if (chunks_.free_space() == 0 || !samples_.Push(samples)) {
    dropped_samples.fetch_add(static_cast<std::int64_t>(samples.size()), std::memory_order_relaxed);
    return;
  }
  chunks_.Push(Chunk{pos, static_cast<std::int32_t>(samples.size()), false});
  pool_->Wake();
}

bool RecognizerFeed::Flush(double timeout_ms) {
  if (detached_.load()) return true;
  const std::int64_t want = flush_requested_.load() + 1;
  const auto until = std::chrono::steady_clock::now() +
                     std::chrono::microseconds(static_cast<std::int64_t>(timeout_ms * 1000));
  while (!chunks_.Push(Chunk{want, 0, true})) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  flush_requested_.store(want);
  pool_->Wake();
  // The limit counts from the recogniser's last progress: a burst of audio may take it a while, a
  // recogniser that stopped does not hold the source for longer than timeout_ms.
  std::int64_t seen = decoded_.load(std::memory_order_relaxed);
  auto deadline = until;
  while (flush_done_.load(std::memory_order_acquire) < want) {
    const std::int64_t now_decoded = decoded_.load(std::memory_order_relaxed);
    if (now_decoded != seen) {
      seen = now_decoded;
      deadline = std::chrono::steady_clock::now() +
                 std::chrono::microseconds(static_cast<std::int64_t>(timeout_ms * 1000));
    }
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  return true;
}

void RecognizerFeed::Detach() {
  detached_.store(true);
  pool_->Wake();
}

bool RecognizerFeed::Serve() {
  bool did = false;
  auto emit = [this] {
    phones_.clear();
    rec_->TakeFinal(&phones_);
    const std::int64_t base = PosToUs(origin_);
    for (const RecognizedPhone& p : phones_) {
      PhoneId id = inventory_->silence();
      // A few dozen distinct symbols: a linear cache saves the inventory's string lookups.
      auto it = std::find(symbol_cache_.begin(), symbol_cache_.end(), p.symbol);
      if (it != symbol_cache_.end()) {
        id = symbol_cache_ids_[static_cast<std::size_t>(it - symbol_cache_.begin())];
      } else {
        id = MapRecognizedSymbol(*inventory_, rec_->symbol_set(), p.symbol).value_or(inventory_->silence());
        symbol_cache_.push_back(p.symbol);
        symbol_cache_ids_.push_back(id);
      }
      Command c;
      c.kind = CommandKind::kLabel;
      c.a = base + p.start;
      c.b = base + p.end;
      c.phone = id;
      if (!stream_->recognized_ring().Push(c)) stream_->counters().labels_rejected.fetch_add(1);
    }
    // The watermark and the heard time (b) after every decision, so that a frame waiting on the heard
    // time (a live-budget model) is forced at the block the offline path forces it (live_synthesis.h).
    if (!phones_.empty() || rec_->decided_until() != last_decided_) {
      last_decided_ = rec_->decided_until();
      Command w;
      w.kind = CommandKind::kWatermark;
      w.a = base + rec_->watermark();
      w.b = base + last_decided_;
      if (!stream_->recognized_ring().Push(w)) stream_->counters().labels_rejected.fetch_add(1);
    }
    stream_->MarkReady();
  };
  auto restart = [&] {
    if (origin_ < 0) return;
    rec_->InputFinished();
    emit();
    cpu_before_ += rec_->cpu_seconds();
    rec_->Reset();
    last_decided_ = 0;
    origin_ = -1;
  };
  if (!rec_ && !detached_.load(std::memory_order_relaxed)) {
    rec_ = pool_->TakeRecognizer();  // loads one when no spare is ready: on this thread, never the producer's
  }
  if (detached_.load(std::memory_order_relaxed)) {
    Chunk c;
    while (chunks_.Pop(&c)) {
      if (c.flush)
        flush_done_.store(c.pos, std::memory_order_release);
      else
        samples_.Pop(std::span<float>(scratch_.data(), static_cast<std::size_t>(c.count)));
    }
    return false;
  }
  for (int step = 0; step < 64; ++step) {
    Chunk c;
    if (!chunks_.Pop(&c)) break;
    did = true;
    if (c.flush) {
      restart();
      pool_->wake_engine_();
      flush_done_.store(c.pos, std::memory_order_release);
      continue;
    }
    const std::span<float> in(scratch_.data(), static_cast<std::size_t>(c.count));
    samples_.Pop(in);
    if (origin_ >= 0 && c.pos != next_pos_) restart();  // samples were dropped: start again after the gap
    if (origin_ < 0) origin_ = c.pos;
    // A block at a time, each decision sent on before the next block's: the labels a frame is forced
    // with do not depend on how the source cut its audio.
    const auto block = std::max<std::int64_t>(1, std::llround(rec_->block_ms() * 16.0));
    for (std::size_t at = 0; at < in.size();) {
      const auto accepted = rec_->audio_time() * 16 / 1000;
      const auto n =
          std::min<std::size_t>(in.size() - at, static_cast<std::size_t>(block - accepted % block));
      rec_->AcceptWaveform(in.subspan(at, n));
      at += n;
      emit();
    }
    next_pos_ = c.pos + c.count;
    decoded_.fetch_add(c.count, std::memory_order_relaxed);
    audio_s_ += static_cast<double>(c.count) / 16000.0;
    // How far the final labels are behind the audio received, over the last few seconds.
    lags_[lag_head_] = PosToUs(next_pos_) - (PosToUs(origin_) + rec_->watermark());
    lag_head_ = (lag_head_ + 1) % lags_.size();
    if (next_pos_ - last_lag_publish_ >= 16000) {
      last_lag_publish_ = next_pos_;
      std::vector<std::int64_t> v;
      for (const std::int64_t l : lags_) {
        if (l >= 0) v.push_back(l);
      }
      std::sort(v.begin(), v.end());
      if (!v.empty()) {
        lag_p50_us.store(v[v.size() / 2], std::memory_order_relaxed);
        lag_p99_us.store(v[std::min(v.size() - 1, v.size() * 99 / 100)], std::memory_order_relaxed);
      }
      rtf_milli.store(static_cast<std::int64_t>(1000.0 * (cpu_before_ + rec_->cpu_seconds()) / audio_s_),
                      std::memory_order_relaxed);
    }
  }
  if (did) pool_->wake_engine_();
  return did;
}

RecognizerPool::RecognizerPool(const RecognizerConfig& config, const PhonemeInventory& inventory,
                               std::function<void()> wake_engine)
    : wake_engine_(std::move(wake_engine)), config_(config), inventory_(inventory) {
  config_.Validate();
  // One decoder now: a missing or refused model is an error at start, and the first stream finds it ready.
  if (config_.max_streams > 0) spare_ = MakePhoneRecognizer(config_);
  feeds_.resize(static_cast<std::size_t>(config_.max_streams));
  for (int i = 0; i < config_.threads; ++i)
    threads_.emplace_back([this, i] { Run(static_cast<std::size_t>(i)); });
}

RecognizerPool::~RecognizerPool() { Stop(); }

RecognizerFeed* RecognizerPool::Attach(Stream* stream) {
  std::lock_guard<std::mutex> lock(mu_);
  const std::size_t n = count_.load(std::memory_order_relaxed);
  if (n >= feeds_.size()) {
    refused.fetch_add(1);
    return nullptr;
  }
  // The decoder is loaded by the recogniser thread (RecognizerFeed::Serve): the caller does not wait; the
  // feed's ring holds the audio meanwhile.
  std::unique_ptr<RecognizerFeed> f(new RecognizerFeed(stream, nullptr, inventory_, 4 * 16000));
  f->pool_ = this;
  feeds_[n] = std::move(f);
  count_.store(n + 1, std::memory_order_release);
  return feeds_[n].get();
}

std::unique_ptr<PhoneRecognizer> RecognizerPool::TakeRecognizer() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (spare_) return std::move(spare_);
  }
  return MakePhoneRecognizer(config_);
}

void RecognizerPool::Wake() { wake_.Notify(/*all=*/true); }

void RecognizerPool::Stop() {
  stop_.store(true);
  Wake();
  for (auto& t : threads_) {
    if (t.joinable()) t.join();
  }
}

void RecognizerPool::Run(std::size_t worker) {
  NameThisThread("sm-recog-" + std::to_string(worker));
  const auto nthreads = static_cast<std::size_t>(config_.threads);
  for (;;) {
    const std::uint32_t seen = wake_.count();
    if (stop_.load(std::memory_order_acquire)) return;
    bool did = false;
    const std::size_t n = count_.load(std::memory_order_acquire);
    for (std::size_t i = worker; i < n; i += nthreads) {
      RecognizerFeed& f = *feeds_[i];
      try {
        did |= f.Serve();
      } catch (const std::exception& e) {
        // A decoder that fails is not used again; the stream's frames go on without labels (degraded).
        f.failed.store(true);
        f.Detach();
        spdlog::error("recogniser: {}: its stream goes on without recognised labels", e.what());
      }
    }
    if (!did) wake_.Wait(seen);
  }
}

}  // namespace speechmesh::daemon
