// The engine's model: loading the serving model, the capacity it allows, and swapping it (engine.h).
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <bit>
#include <thread>

#include "core/base/error.h"
#include "core/base/random.h"
#include "core/model/model_io.h"
#include "daemon/engine.h"
#include "platform/config_paths.h"
#include "platform/thread_name.h"
#include "recognizers/live_synthesis.h"

namespace speechmesh::daemon {

std::shared_ptr<const LoadedModel> LoadServingModel(const DaemonConfig& config) {
  if (config.model.empty()) throw Error("no model: set daemon.model in the config or pass --model PATH");
  auto m = std::make_shared<LoadedModel>(LoadInventory(config.inventory));
  m->path = config.model;
  m->model = LoadModel(config.model);
  CheckInventory(m->model, m->inventory);
  m->sha256 = ModelChecksum(config.model);
  m->options.post = config.post;
  m->options.smoother_frames = config.smoother_frames;
  m->options.max_label_wait_ms = config.max_label_wait_ms;
  m->options.label_capacity = static_cast<std::size_t>(config.label_capacity);
  m->options.Validate();
  // A recognised stream waits longer for its labels; a live-budget model's waits on its recogniser's
  // heard time as well (recognizers/live_synthesis.h).
  m->recognized_options = RecognizedStreamOptions(m->model, m->options, config.recognizer_label_wait_ms);
  if (m->model.features.mfcc.sample_rate != 16000) {
    throw Error("model '" + config.model + "': the daemon runs 16 kHz models, this one is " +
                std::to_string(m->model.features.mfcc.sample_rate) + " Hz");
  }
  m->fresh = std::make_unique<FrameSynthesizer>(m->model, m->inventory, m->options);
  m->fresh_recognized = std::make_unique<FrameSynthesizer>(m->model, m->inventory, m->recognized_options);
  // The look-ahead follows from the model and the options: ask a synthesizer.
  m->lookahead_ms = static_cast<double>(m->fresh->lookahead_us()) / 1000.0;
  m->live_latency_ms = LiveLatencyMs(m->model, m->options);
  {
    // What one frame costs here (features, regressor, post-processing), as it does among many streams:
    // 16 probe synthesizers take turns hop by hop over 1.5 s of noise each, without labels, so that each
    // frame finds the caches as cold as a loaded daemon leaves them (one synthesizer alone runs warm, and
    // would under-count). The median of three passes.
    constexpr int kProbes = 16;
    std::vector<float> noise(24000);
    Rng rng(12345);
    for (float& v : noise) v = static_cast<float>(rng.Uniform(-0.1, 0.1));
    const auto hop = static_cast<std::size_t>(m->model.features.mfcc.hop_samples());
    std::vector<double> passes;
    for (int pass = 0; pass < 3; ++pass) {
      std::vector<std::unique_ptr<FrameSynthesizer>> probes;
      for (int i = 0; i < kProbes; ++i) {
        probes.push_back(std::make_unique<FrameSynthesizer>(m->model, m->inventory, m->options));
        probes.back()->LabelsFinished();
      }
      SynthFrame f;
      std::int64_t frames = 0;
      const std::int64_t t0 = MonotonicNs();
      for (std::size_t at = 0; at < noise.size(); at += hop) {
        const auto chunk = std::span<const float>(noise).subspan(at, std::min(hop, noise.size() - at));
        for (auto& p : probes) {
          p->AcceptWaveform(chunk);
          while (p->Next(&f)) ++frames;
        }
      }
      for (auto& p : probes) {
        p->InputFinished();
        while (p->Next(&f)) ++frames;
      }
      passes.push_back(static_cast<double>(MonotonicNs() - t0) / 1e3 /
                       static_cast<double>(std::max<std::int64_t>(1, frames)));
    }
    std::sort(passes.begin(), passes.end());
    m->frame_cost_us = passes[1];
  }
  protocol::ModelInfo info;
  const PcaModel& pca = m->model.pca;
  info.dim = pca.dim();
  info.fps = m->model.visual_fps;
  info.vertices = pca.size() / 3;
  info.mean.assign(pca.mean().data(), pca.mean().data() + pca.mean().size());
  info.basis.resize(static_cast<std::size_t>(pca.size()) * static_cast<std::size_t>(pca.dim()));
  for (int r = 0; r < pca.size(); ++r) {
    for (int c = 0; c < pca.dim(); ++c) {
      info.basis[static_cast<std::size_t>(r) * static_cast<std::size_t>(pca.dim()) +
                 static_cast<std::size_t>(c)] = pca.basis()(r, c);
    }
  }
  info.faces = m->model.faces;
  const Landmarks& l = m->model.landmarks;
  for (const auto& [name, v] : {std::pair<std::string, int>{"upper_lip", l.upper_lip},
                                {"lower_lip", l.lower_lip},
                                {"mouth_left", l.mouth_left},
                                {"mouth_right", l.mouth_right},
                                {"chin", l.chin}}) {
    if (v >= 0) info.landmarks.emplace_back(name, v);
  }
  for (const auto& [name, v] : l.extra) info.landmarks.emplace_back(name, v);
  info.sha256 = m->sha256;
  info.feature_set = m->model.feature_set;
  info.lookahead_ms = m->lookahead_ms;
  info.live_latency_ms = m->live_latency_ms;
  info.neutral.assign(m->model.neutral.data(), m->model.neutral.data() + m->model.neutral.size());
  info.channels = m->model.channels;
  m->model_reply = protocol::EncodeModelReply(info);
  return m;
}

std::int64_t Engine::CapacityFor(const LoadedModel& m) const {
  std::int64_t c = config_.capacity;
  if (c <= 0) {
    const double budget_us =
        config_.max_load * static_cast<double>(workers_.size()) * static_cast<double>(hop_us_);
    c = static_cast<std::int64_t>(budget_us / std::max(1e-3, m.frame_cost_us * cost_factor_.load()));
  }
  return std::clamp<std::int64_t>(c, 1, config_.max_streams);
}

void Engine::SetModel(std::shared_ptr<const LoadedModel> model) {
  const std::shared_ptr<const LoadedModel> next = model;
  {
    std::lock_guard<std::mutex> lock(mu_);
    latest_ = std::move(model);
    estimate_.store(CapacityFor(*latest_));
    // Measured admission goes on from its measurements (the next decision sees the new model's cost).
    if (!measured_admission()) capacity_.store(estimate_.load());
    model_generation_.fetch_add(1, std::memory_order_release);
  }
  {
    // The spares of the old model go; new ones are built with this one.
    std::lock_guard<std::mutex> lock(spares_mu_);
    spare_model_ = next;
    spares_.clear();
  }
  spares_cv_.notify_all();
  Wake();
}

std::shared_ptr<const LoadedModel> Engine::model() const {
  std::lock_guard<std::mutex> lock(mu_);
  return latest_;
}

}  // namespace speechmesh::daemon
