#include "clients/vmc.h"

#include <lo/lo.h>

#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "core/base/error.h"

namespace speechmesh::clients {
namespace {

// The rows of mean + basis * coeffs for the lip landmarks only: five points per frame, not the mesh.
class LipProjector {
 public:
  explicit LipProjector(const protocol::ModelInfo& m) : dim_(m.dim) {
    const char* names[] = {"upper_lip", "lower_lip", "mouth_left", "mouth_right", "chin"};
    for (const char* name : names) {
      int v = -1;
      for (const auto& [n, i] : m.landmarks)
        if (n == name) v = i;
      if (v < 0 || v >= m.vertices) {
        throw Error("vmc: the model has no '" + std::string(name) +
                    "' landmark: the mouth cannot be measured (corpus landmarks, docs/corpus-format.md)");
      }
      for (int c = 0; c < 3; ++c) {
        const auto row = static_cast<std::size_t>(3 * v + c);
        mean_.push_back(m.mean[row]);
        basis_.insert(basis_.end(), m.basis.begin() + static_cast<std::ptrdiff_t>(row * dim_),
                      m.basis.begin() + static_cast<std::ptrdiff_t>((row + 1) * dim_));
      }
    }
  }
  MouthPoints Points(std::span<const float> coeffs) const {
    Eigen::Vector3f p[5];
    for (std::size_t k = 0; k < 15; ++k) {
      float x = mean_[k];
      for (std::size_t d = 0; d < dim_ && d < coeffs.size(); ++d) x += basis_[k * dim_ + d] * coeffs[d];
      p[k / 3](static_cast<Eigen::Index>(k % 3)) = x;
    }
    return {p[0], p[1], p[2], p[3], p[4]};
  }

 private:
  std::size_t dim_;
  std::vector<float> mean_, basis_;  // 15 rows
};

}  // namespace

VmcResult RunVmc(const VmcOptions& o) {
  if (o.stream.empty()) throw Error("vmc: --stream is required (one stream drives one avatar)");
  if (o.port <= 0 || o.port > 65535) throw Error("vmc: port " + std::to_string(o.port) + " is not 1..65535");
  const protocol::ModelInfo model = protocol::DecodeModelReply(
      protocol::Bytes(Request(o.control, protocol::EncodeModelRequest(), 5.0, o.security)));
  const std::unique_ptr<std::remove_pointer_t<lo_address>, void (*)(lo_address)> addr(
      lo_address_new(o.host.c_str(), std::to_string(o.port).c_str()), lo_address_free);
  if (!addr) throw Error("vmc: cannot address '" + o.host + ":" + std::to_string(o.port) + "'");
  const ChannelSet set = o.channels.value_or(DefaultAvatarChannels(model.channels));
  const std::vector<std::string> name_strings = AvatarChannels(model.channels, set);
  std::vector<float> weights(name_strings.size());
  // A frame's weights into `weights`: a blendshape model's own (point k's x is weight k), or a mesh
  // model's measured on its lips against the neutral face.
  std::function<void(const protocol::FrameMsg&)> weigh;
  std::optional<LipProjector> lips;
  MouthPoints rest;
  std::vector<float> model_weights(model.channels.size());
  if (!model.channels.empty()) {
    const auto dim = static_cast<std::size_t>(model.dim);
    weigh = [&, dim](const protocol::FrameMsg& f) {
      const std::span<const float> c = f.coeffs;
      for (std::size_t k = 0; k < model_weights.size(); ++k) {
        float x = model.mean[3 * k];
        const float* row = model.basis.data() + 3 * k * dim;
        for (std::size_t d = 0; d < dim && d < c.size(); ++d) x += row[d] * c[d];
        model_weights[k] = x;
      }
      BlendshapeAvatarWeights(set, model.channels, model_weights, weights, f.phone, f.closure);
    };
  } else {
    lips.emplace(model);
    // The neutral face (an older daemon sends none: then the PCA mean stands in for it).
    std::vector<float> neutral = model.neutral;
    neutral.resize(static_cast<std::size_t>(model.dim), 0.0f);
    rest = lips->Points(neutral);
    weigh = [&](const protocol::FrameMsg& f) {
      MouthWeights(set, lips->Points(f.coeffs), rest, weights, o.scale, f.phone, f.closure);
    };
  }
  VmcResult result;
  SubscribeOptions so;
  so.endpoint = o.endpoint;
  so.stream = o.stream;
  so.count = o.count;
  so.timeout_s = o.timeout_s;
  so.idle_timeout_s = o.idle_timeout_s;
  so.quiet = o.quiet;
  so.security = o.security;
  so.on_subscribed = o.on_subscribed;
  so.stop = o.stop;
  so.keep_frames = false;
  so.on_frame = [&](const protocol::FrameMsg& f) {
    weigh(f);
    lo_bundle b = lo_bundle_new(LO_TT_IMMEDIATE);
    for (std::size_t i = 0; i < weights.size(); ++i) {
      lo_message m = lo_message_new();
      lo_message_add_string(m, name_strings[i].c_str());
      lo_message_add_float(m, weights[i]);
      lo_bundle_add_message(b, "/VMC/Ext/Blend/Val", m);
    }
    lo_bundle_add_message(b, "/VMC/Ext/Blend/Apply", lo_message_new());
    if (lo_send_bundle(addr.get(), b) < 0) {
      ++result.send_errors;
    } else {
      ++result.bundles;
    }
    lo_bundle_free_recursive(b);
  };
  result.frames = Subscribe(so).received;
  return result;
}

}  // namespace speechmesh::clients
