#include "core/model/model_io.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <msgpack.hpp>
#include <sstream>

#include "core/base/atomic_file.h"
#include "core/base/error.h"
#include "core/base/msgpack_map.h"
#include "core/base/sha256.h"
#include "core/face/mesh.h"
#include "core/speech/feature_config.h"

namespace speechmesh {
namespace {

using Packer = msgpack::packer<msgpack::sbuffer>;

using msgpack_map::Bin;
using msgpack_map::Key;
using Reader = msgpack_map::Reader;

std::string PackPayload(const FaceModel& m) {
  msgpack::sbuffer buf;
  Packer p(buf);
  const bool prior = !m.features.norm.prior_mean.empty();
  p.pack_map((prior ? 18 : 17) + (m.is_channels() ? 1 : 0) + (m.mouth_scale_learned ? 1 : 0) +
             (m.live.enabled() ? 1 : 0));
  Key(p, "kind");
  p.pack(m.regressor->kind());
  Key(p, "feature_set");
  p.pack(m.feature_set);
  Key(p, "features_toml");
  p.pack(FeatureConfigToToml(m.features));
  Key(p, "inventory_name");
  p.pack(m.inventory_name);
  Key(p, "inventory");
  p.pack(m.inventory);
  Key(p, "visual_fps");
  p.pack(m.visual_fps);
  Key(p, "pca");
  p.pack_map(6);
  Key(p, "size");
  p.pack(m.pca.size());
  Key(p, "dim");
  p.pack(m.pca.dim());
  Key(p, "mean");
  Bin(p, m.pca.mean().data(), static_cast<std::size_t>(m.pca.mean().size()));
  Key(p, "basis");
  Bin(p, m.pca.basis().data(), static_cast<std::size_t>(m.pca.basis().size()));
  Key(p, "variances");
  Bin(p, m.pca.variances().data(), static_cast<std::size_t>(m.pca.variances().size()));
  Key(p, "total_variance");
  p.pack(m.pca.total_variance());
  Key(p, "regressor");
  if (const auto* f = dynamic_cast<const RandomForest*>(m.regressor.get())) {
    p.pack_map(5);
    Key(p, "input_dim");
    p.pack(f->input_dim());
    Key(p, "output_dim");
    p.pack(f->output_dim());
    Key(p, "nodes");
    Bin(p, f->nodes().data(), f->nodes().size());
    Key(p, "roots");
    Bin(p, f->roots().data(), f->roots().size());
    Key(p, "leaves");
    Bin(p, f->leaf_values().data(), f->leaf_values().size());
  } else if (const auto* r = dynamic_cast<const RidgeRegression*>(m.regressor.get())) {
    p.pack_map(6);
    Key(p, "input_dim");
    p.pack(r->input_dim());
    Key(p, "output_dim");
    p.pack(r->output_dim());
    Key(p, "x_mean");
    Bin(p, r->x_mean().data(), static_cast<std::size_t>(r->x_mean().size()));
    Key(p, "x_scale");
    Bin(p, r->x_scale().data(), static_cast<std::size_t>(r->x_scale().size()));
    Key(p, "weights");
    Bin(p, r->weights().data(), static_cast<std::size_t>(r->weights().size()));
    Key(p, "bias");
    Bin(p, r->bias().data(), static_cast<std::size_t>(r->bias().size()));
  } else {
    throw Error("model: unknown regressor kind '" + m.regressor->kind() + "'");
  }
  Key(p, "lowpass_hz");
  p.pack(m.lowpass.cutoff_hz());
  Key(p, "landmarks");
  std::map<std::string, int> lm = m.landmarks.extra;
  lm["upper_lip"] = m.landmarks.upper_lip;
  lm["lower_lip"] = m.landmarks.lower_lip;
  lm["mouth_left"] = m.landmarks.mouth_left;
  lm["mouth_right"] = m.landmarks.mouth_right;
  lm["chin"] = m.landmarks.chin;
  p.pack(lm);
  Key(p, "faces");
  Bin(p, m.faces.data(), m.faces.size());
  Key(p, "neutral");
  Bin(p, m.neutral.data(), static_cast<std::size_t>(m.neutral.size()));
  Key(p, "lips");
  p.pack(std::vector<double>{m.closed_lip, m.rest_lip});
  Key(p, "bilabial");
  p.pack(std::vector<double>{static_cast<double>(m.bilabial.search_frames),
                             static_cast<double>(m.bilabial.spread_frames), m.bilabial.tolerance,
                             m.bilabial.max_alpha});
  Key(p, "smoother_frames");
  p.pack(m.smoother_frames);
  Key(p, "label_source");
  p.pack(m.label_source);
  if (m.live.enabled()) {
    Key(p, "live");  // [label_wait_ms, recognizer stability_ms, recognizer block_ms]
    p.pack(std::vector<double>{m.live.label_wait_ms, m.live.stability_ms, m.live.block_ms});
  }
  if (prior) {
    // The normalisation's prior (learned speech statistics); its settings are in features_toml.
    Key(p, "norm_prior");
    p.pack_map(2);
    Key(p, "mean");
    Bin(p, m.features.norm.prior_mean.data(), m.features.norm.prior_mean.size());
    Key(p, "var");
    Bin(p, m.features.norm.prior_var.data(), m.features.norm.prior_var.size());
  }
  if (m.is_channels()) {
    Key(p, "channels");
    p.pack(m.channels);
  }
  if (m.mouth_scale_learned) {
    Key(p, "mouth_scale");
    p.pack(std::vector<double>{m.mouth_scale.lips_full, m.mouth_scale.jaw_full, m.mouth_scale.round_full,
                               m.mouth_scale.stretch_full, m.mouth_scale.smile_full});
  }
  Key(p, "summary");
  const TrainingSummary& s = m.summary;
  p.pack_map(9);
  Key(p, "corpus_name");
  p.pack(s.corpus_name);
  Key(p, "corpus_hash");
  p.pack(s.corpus_hash);
  Key(p, "sentences");
  p.pack(s.sentences);
  Key(p, "frames");
  p.pack(s.frames);
  Key(p, "features");
  p.pack(s.features);
  Key(p, "train_mse");
  p.pack(s.train_mse);
  Key(p, "seconds");
  p.pack(s.seconds);
  Key(p, "explained");
  p.pack(s.explained);
  Key(p, "prep_bilabial");
  p.pack(std::vector<int>{s.prep_bilabial.bilabials, s.prep_bilabial.already_closed, s.prep_bilabial.closed,
                          s.prep_bilabial.closed_by_gradient, s.prep_bilabial.not_reached});
  return std::string(buf.data(), buf.size());
}

FaceModel UnpackPayload(std::string_view payload, const std::string& name) {
  msgpack::object_handle oh;
  try {
    // As in Open(): no container may claim more elements than there are bytes (found by fuzzing: the
    // checksum does not stop a hostile file, which can carry a matching one).
    const auto n = static_cast<std::size_t>(std::min<std::size_t>(payload.size(), 0xffffffffu));
    oh = msgpack::unpack(payload.data(), payload.size(), nullptr, nullptr,
                         msgpack::unpack_limit(n, n, n, n, n, 64));
  } catch (const std::exception& e) {
    throw Error("model '" + name + "': corrupt payload (" + e.what() + ")");
  }
  const Reader r(oh.get(), "model '" + name + "'");
  FaceModel m;
  m.feature_set = r.Str("feature_set");
  try {
    m.features.set = ParseFeatureSet(m.feature_set);
    ApplyFeatureToml(r.Str("features_toml"), name + ":features", &m.features);
  } catch (const Error& e) {
    r.Fail(e.what());
  }
  m.inventory_name = r.Str("inventory_name");
  m.inventory = r.Convert<std::vector<std::string>>("inventory");
  m.visual_fps = r.Num("visual_fps");
  const Reader pr = r.Sub("pca");
  const auto size = static_cast<std::size_t>(pr.Int("size"));
  const auto dim = static_cast<std::size_t>(pr.Int("dim"));
  if (size == 0 || dim == 0 || size > (1u << 28) || dim > 4096) pr.Fail("implausible sizes");
  const auto mean = pr.BinVec<float>("mean", size);
  const auto basis = pr.BinVec<float>("basis", size * dim);
  const auto var = pr.BinVec<double>("variances", dim);
  m.pca = PcaModel(Eigen::Map<const Eigen::VectorXf>(mean.data(), static_cast<Eigen::Index>(size)),
                   Eigen::Map<const Eigen::MatrixXf>(basis.data(), static_cast<Eigen::Index>(size),
                                                     static_cast<Eigen::Index>(dim)),
                   Eigen::Map<const Eigen::VectorXd>(var.data(), static_cast<Eigen::Index>(dim)),
                   pr.Num("total_variance"));
  const std::string kind = r.Str("kind");
  const Reader rr = r.Sub("regressor");
  const int in = static_cast<int>(rr.Int("input_dim")), out = static_cast<int>(rr.Int("output_dim"));
  if (out != static_cast<int>(dim))
    rr.Fail("outputs " + std::to_string(out) + " parameters, the PCA has " + std::to_string(dim));
  const int expected_in = FeatureDim(m.features, static_cast<int>(m.inventory.size()));
  if (in != expected_in) {
    rr.Fail("takes " + std::to_string(in) + " features, its settings give " + std::to_string(expected_in));
  }
  try {
    if (kind == "forest") {
      m.regressor =
          std::make_unique<RandomForest>(in, out, rr.BinVec<RandomForest::Node>("nodes"),
                                         rr.BinVec<std::int32_t>("roots"), rr.BinVec<float>("leaves"));
    } else if (kind == "ridge") {
      const auto xm = rr.BinVec<float>("x_mean", static_cast<std::size_t>(in));
      const auto xs = rr.BinVec<float>("x_scale", static_cast<std::size_t>(in));
      const auto w = rr.BinVec<float>("weights", static_cast<std::size_t>(in) * out);
      const auto b = rr.BinVec<float>("bias", static_cast<std::size_t>(out));
      m.regressor = std::make_unique<RidgeRegression>(Eigen::Map<const Eigen::VectorXf>(xm.data(), in),
                                                      Eigen::Map<const Eigen::VectorXf>(xs.data(), in),
                                                      Eigen::Map<const Eigen::MatrixXf>(w.data(), in, out),
                                                      Eigen::Map<const Eigen::VectorXf>(b.data(), out));
    } else {
      r.Fail("unknown regressor kind '" + kind + "'");
    }
    m.lowpass = LowPassBank(r.Convert<std::vector<double>>("lowpass_hz"), m.visual_fps);
  } catch (const Error& e) {
    if (std::string(e.what()).rfind("model '", 0) == 0) throw;
    r.Fail(e.what());
  }
  if (m.lowpass.dim() != static_cast<int>(dim)) r.Fail("the low-pass has the wrong number of parameters");
  const auto lm = r.Convert<std::map<std::string, int>>("landmarks");
  for (const auto& [k, v] : lm) {
    if (k == "upper_lip")
      m.landmarks.upper_lip = v;
    else if (k == "lower_lip")
      m.landmarks.lower_lip = v;
    else if (k == "mouth_left")
      m.landmarks.mouth_left = v;
    else if (k == "mouth_right")
      m.landmarks.mouth_right = v;
    else if (k == "chin")
      m.landmarks.chin = v;
    else
      m.landmarks.extra[k] = v;
  }
  if (r.Has("channels")) {  // a blendshape model
    m.channels = r.Convert<std::vector<std::string>>("channels");
    if (m.channels.empty() || m.channels.size() * 3 != size)
      r.Fail("'channels' names " + std::to_string(m.channels.size()) + " weights, the PCA has " +
             std::to_string(size / 3) + " points");
  }
  m.landmarks.Validate(static_cast<int>(size / 3), "model '" + name + "'", m.is_channels());
  const auto faces = r.BinVec<std::array<int, 3>>("faces");
  for (const auto& f : faces) {
    for (int v : f) {
      if (v < 0 || v >= static_cast<int>(size / 3)) r.Fail("a face refers to a vertex out of range");
    }
  }
  m.faces = faces;
  const auto neutral = r.BinVec<float>("neutral", dim);
  m.neutral = Eigen::Map<const Eigen::VectorXf>(neutral.data(), static_cast<Eigen::Index>(dim));
  const auto lips = r.Convert<std::vector<double>>("lips");
  if (lips.size() != 2) r.Fail("'lips' must hold two values");
  m.closed_lip = lips[0];
  m.rest_lip = lips[1];
  const auto bl = r.Convert<std::vector<double>>("bilabial");
  if (bl.size() != 4) r.Fail("'bilabial' must hold four values");
  m.bilabial = {static_cast<int>(bl[0]), static_cast<int>(bl[1]), bl[2], bl[3]};
  // Absent from models written before latency profiles: the default.
  if (r.Has("smoother_frames")) {
    const std::int64_t l = r.Int("smoother_frames");
    if (l < 0 || l > 50) r.Fail("'smoother_frames' must be within 0..50");
    m.smoother_frames = static_cast<int>(l);
  }
  if (r.Has("label_source")) {  // absent before recognised labels: the corpus's
    m.label_source = r.Str("label_source");
    if (m.label_source != "reference" && m.label_source != "recognized") {
      r.Fail("'label_source' must be \"reference\" or \"recognized\", not '" + m.label_source.substr(0, 32) +
             "'");
    }
  }
  if (r.Has("live")) {  // absent: not a live-budget model
    const auto v = r.Convert<std::vector<double>>("live");
    if (v.size() != 3) r.Fail("'live' must hold three values");
    m.live = {v[0], v[1], v[2]};
    if (!m.live.enabled()) r.Fail("'live': the label wait must be at least 0");
    try {
      m.live.Validate();
    } catch (const Error& e) {
      r.Fail(e.what());
    }
  }
  if (r.Has("mouth_scale")) {  // absent: the demo face's defaults
    const auto k = r.Convert<std::vector<double>>("mouth_scale");
    if (k.size() != 5 || std::any_of(k.begin(), k.end(), [](double v) { return !(v > 0.0 && v < 100.0); }))
      r.Fail("'mouth_scale' must hold five positive values");
    m.mouth_scale = {k[0], k[1], k[2], k[3], k[4]};
    m.mouth_scale_learned = true;
  }
  if (r.Has("norm_prior")) {
    const Reader np = r.Sub("norm_prior");
    const auto n = static_cast<std::size_t>(m.features.mfcc.num_ceps);
    m.features.norm.prior_mean = np.BinVec<float>("mean", n);
    m.features.norm.prior_var = np.BinVec<float>("var", n);
  }
  try {
    m.features.Validate();
  } catch (const Error& e) {
    r.Fail(e.what());
  }
  const Reader s = r.Sub("summary");
  m.summary.corpus_name = s.Str("corpus_name");
  m.summary.corpus_hash = s.Str("corpus_hash");
  m.summary.sentences = static_cast<int>(s.Int("sentences"));
  m.summary.frames = static_cast<int>(s.Int("frames"));
  m.summary.features = static_cast<int>(s.Int("features"));
  m.summary.train_mse = s.Num("train_mse");
  m.summary.seconds = s.Num("seconds");
  m.summary.explained = s.Convert<std::vector<double>>("explained");
  const auto pb = s.Convert<std::vector<int>>("prep_bilabial");
  if (pb.size() != 5) s.Fail("'prep_bilabial' must hold five counts");
  m.summary.prep_bilabial = {pb[0], pb[1], pb[2], pb[3], pb[4]};
  return m;
}

struct Envelope {
  std::string checksum;
  std::string_view payload;
  msgpack::object_handle handle;
};

Envelope Open(std::string_view bytes, const std::string& name) {
  Envelope env;
  try {
    // No container may claim more elements than there are bytes left: a corrupt length must not make
    // the reader allocate for it.
    const auto n = static_cast<std::size_t>(std::min<std::size_t>(bytes.size(), 0xffffffffu));
    env.handle = msgpack::unpack(bytes.data(), bytes.size(), nullptr, nullptr,
                                 msgpack::unpack_limit(n, n, n, n, n, 64));
  } catch (const std::exception& e) {
    throw Error("model '" + name + "': not a speechmesh model, or truncated (" + e.what() + ")");
  }
  const msgpack::object& o = env.handle.get();
  if (o.type != msgpack::type::ARRAY || o.via.array.size != 2 ||
      o.via.array.ptr[1].type != msgpack::type::BIN) {
    throw Error("model '" + name + "': not a speechmesh model (unexpected layout)");
  }
  const Reader h(o.via.array.ptr[0], "model '" + name + "' header");
  if (h.Str("format") != "speechmesh-model") {
    throw Error("model '" + name + "': not a speechmesh model (format '" + h.Str("format") + "')");
  }
  const std::int64_t version = h.Int("version");
  if (version != kModelVersion) {
    throw Error("model '" + name + "': version " + std::to_string(version) + ", this build reads version " +
                std::to_string(kModelVersion) + " (retrain or upgrade)");
  }
  env.checksum = h.Str("sha256");
  const auto& bin = o.via.array.ptr[1].via.bin;
  env.payload = std::string_view(bin.ptr, bin.size);
  return env;
}

}  // namespace

std::string SerializeModel(const FaceModel& model) {
  const std::string payload = PackPayload(model);
  msgpack::sbuffer buf;
  Packer p(buf);
  p.pack_array(2);
  p.pack_map(3);
  Key(p, "format");
  p.pack(std::string("speechmesh-model"));
  Key(p, "version");
  p.pack(kModelVersion);
  Key(p, "sha256");
  p.pack(Sha256Hex(payload));
  p.pack_bin(static_cast<std::uint32_t>(payload.size()));
  p.pack_bin_body(payload.data(), static_cast<std::uint32_t>(payload.size()));
  return std::string(buf.data(), buf.size());
}

FaceModel DeserializeModel(std::string_view bytes, const std::string& name) {
  const Envelope env = Open(bytes, name);
  const std::string actual = Sha256Hex(env.payload);
  if (actual != env.checksum) {
    throw Error("model '" + name + "': checksum mismatch (recorded " + env.checksum.substr(0, 16) +
                "..., content " + actual.substr(0, 16) + "...): the file is corrupt");
  }
  return UnpackPayload(env.payload, name);
}

void SaveModel(const std::string& path, const FaceModel& model) {
  WriteFileAtomically(path, SerializeModel(model));
}

FaceModel LoadModel(const std::string& path) { return DeserializeModel(ReadFileBytes(path, "model"), path); }

std::string ModelChecksum(const std::string& path) {
  const std::string bytes = ReadFileBytes(path, "model");
  return Open(bytes, path).checksum;
}

}  // namespace speechmesh
