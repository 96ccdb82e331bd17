#include "core/face/visual.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>

#include "core/base/error.h"

namespace speechmesh {

Tracks UpsampleCubic(const Tracks& y, double from_fps, double to_fps, int out_frames) {
  const Eigen::Index n = y.rows(), d = y.cols();
  Tracks out(out_frames, d);
  if (n == 0) throw Error("upsampling: no frames");
  if (n == 1) {
    for (int k = 0; k < out_frames; ++k) out.row(k) = y.row(0);
    return out;
  }
  // Natural cubic spline with unit knot spacing: solve for the second derivatives M (tridiagonal).
  const double h = 1.0;
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n, d);
  if (n > 2) {
    std::vector<double> c(static_cast<std::size_t>(n), 0.0);
    Eigen::MatrixXd rhs(n, d);
    rhs.setZero();
    for (Eigen::Index i = 1; i + 1 < n; ++i) {
      rhs.row(i) =
          6.0 / (h * h) *
          (y.row(i + 1).cast<double>() - 2.0 * y.row(i).cast<double>() + y.row(i - 1).cast<double>());
    }
    // Thomas algorithm on rows 1..n-2: 1 M[i-1] + 4 M[i] + 1 M[i+1] = rhs[i], M[0] = M[n-1] = 0.
    std::vector<double> diag(static_cast<std::size_t>(n), 4.0);
    for (Eigen::Index i = 2; i + 1 < n; ++i) {
      const double w = 1.0 / diag[static_cast<std::size_t>(i - 1)];
      diag[static_cast<std::size_t>(i)] -= w;
      rhs.row(i) -= w * rhs.row(i - 1);
    }
    for (Eigen::Index i = n - 2; i >= 1; --i) {
      Eigen::RowVectorXd v = rhs.row(i);
      if (i + 1 < n - 1) v -= m.row(i + 1);
      m.row(i) = v / diag[static_cast<std::size_t>(i)];
    }
  }
  for (int k = 0; k < out_frames; ++k) {
    const double x = k * from_fps / to_fps;
    if (x >= static_cast<double>(n - 1)) {
      out.row(k) = y.row(n - 1);
      continue;
    }
    const auto i = static_cast<Eigen::Index>(std::floor(x));
    const double t = x - static_cast<double>(i);
    const Eigen::RowVectorXd y0 = y.row(i).cast<double>(), y1 = y.row(i + 1).cast<double>();
    const Eigen::RowVectorXd m0 = m.row(i), m1 = m.row(i + 1);
    const Eigen::RowVectorXd v = (1 - t) * y0 + t * y1 + ((1 - t) * (1 - t) * (1 - t) - (1 - t)) / 6.0 * m0 +
                                 (t * t * t - t) / 6.0 * m1;
    out.row(k) = v.cast<float>();
  }
  return out;
}

double LipDistance(const PcaModel& pca, std::span<const float> y, LipVertices lips) {
  return (pca.Vertex(y, lips.upper) - pca.Vertex(y, lips.lower)).norm();
}

double ClosedLipDistance(const PcaModel& pca, const std::vector<Tracks>& tracks, LipVertices lips) {
  std::vector<double> d;
  for (const Tracks& t : tracks) {
    for (Eigen::Index r = 0; r < t.rows(); ++r) {
      const Eigen::VectorXf row = t.row(r).transpose();
      d.push_back(LipDistance(pca, {row.data(), static_cast<std::size_t>(row.size())}, lips));
    }
  }
  if (d.empty()) throw Error("closed-lip distance: no frames");
  std::sort(d.begin(), d.end());
  const std::size_t k = std::max<std::size_t>(1, d.size() / 100);
  double s = 0.0;
  for (std::size_t i = 0; i < k; ++i) s += d[i];
  return s / static_cast<double>(k);
}

LipCloser::LipCloser(const PcaModel& pca, LipVertices lips, double closed, double rest,
                     const BilabialOptions& options)
    : o_(options),
      closed_(closed),
      target_(closed + options.tolerance * std::max(0.0, rest - closed)),
      offset0_(pca.mean().segment<3>(3 * lips.upper) - pca.mean().segment<3>(3 * lips.lower)),
      jacobian_(pca.basis().middleRows<3>(3 * lips.upper) - pca.basis().middleRows<3>(3 * lips.lower)),
      base_(pca.dim()),
      g_(pca.dim()),
      cand_(pca.dim()),
      delta_(pca.dim()),
      step_(pca.dim()) {
  jacobian_t_ = jacobian_.cast<double>().transpose();
  Eigen::Matrix3d jj = jacobian_t_.transpose() * jacobian_t_;
  jj.diagonal().array() += 1e-9 * std::max(1.0, jj.trace());
  jjt_.compute(jj);
}

bool LipCloser::FindDelta(const Eigen::VectorXf& base, const Eigen::VectorXf& g) {
  // 1-D search for alpha: a coarse scan of |dist - closed|, refined by golden section around the best.
  auto cost = [&](double a) {
    cand_ = base + static_cast<float>(a) * g;
    return std::abs(Distance(cand_) - closed_);
  };
  double a_best = 0.0, c_best = cost(0.0);
  const int steps = 64;
  for (int i = 1; i <= steps; ++i) {
    const double a = o_.max_alpha * i / steps;
    const double c = cost(a);
    if (c < c_best) {
      c_best = c;
      a_best = a;
    }
  }
  double lo = std::max(0.0, a_best - o_.max_alpha / steps),
         hi = std::min(o_.max_alpha, a_best + o_.max_alpha / steps);
  const double phi = (std::sqrt(5.0) - 1.0) / 2.0;
  for (int it = 0; it < 40; ++it) {
    const double a = hi - phi * (hi - lo), b = lo + phi * (hi - lo);
    if (cost(a) < cost(b)) {
      hi = b;
    } else {
      lo = a;
    }
  }
  const double alpha = 0.5 * (lo + hi);
  if (cost(alpha) < c_best) a_best = alpha;
  delta_ = static_cast<float>(a_best) * g;
  cand_ = base + delta_;
  const double along_g = Distance(cand_);
  if (along_g <= target_) return false;
  // The lip-centre offset u - w is affine in the parameters (J = B_upper - B_lower): the smallest change that
  // makes it `closed` long (in its current direction) solves J delta = r in the least-norm sense.
  const Eigen::Vector3f off = offset0_ + jacobian_ * base;
  const Eigen::Vector3f dir =
      off.norm() > 0.0f ? Eigen::Vector3f(off / off.norm()) : Eigen::Vector3f(0, 1, 0);
  const Eigen::Vector3d r = (static_cast<float>(closed_) * dir - off).cast<double>();
  const Eigen::Vector3d s = jjt_.solve(r);
  step_.noalias() = jacobian_t_ * s;
  cand_ = base + step_.cast<float>();
  if (Distance(cand_) < along_g) {
    delta_ = cand_ - base;
    return true;
  }
  return false;
}

BilabialReport ApplyBilabialConstraint(Tracks* y, const LabelSequence& labels,
                                       const PhonemeInventory& inventory, const PcaModel& pca,
                                       LipVertices lips, double closed, double rest, double fps,
                                       const BilabialOptions& o) {
  BilabialReport rep;
  Tracks& Y = *y;
  const int n = static_cast<int>(Y.rows());
  const int d = static_cast<int>(Y.cols());
  LipCloser closer(pca, lips, closed, rest, o);
  // Frames as columns, so that a frame is contiguous.
  Eigen::MatrixXf cols = Y.transpose();
  auto row = [&](int t) { return Eigen::Map<Eigen::VectorXf>(cols.col(t).data(), d); };
  auto add = [&](int t, float w, const Eigen::VectorXf& delta) {
    if (t >= 0 && t < n) cols.col(t) += w * delta;
  };
  for (const auto& l : labels.labels) {
    if (!inventory.IsBilabial(l.phone)) continue;
    ++rep.bilabials;
    const int first =
        std::max(1, static_cast<int>(std::floor(MicrosToSeconds(l.start) * fps)) - o.search_frames);
    const int last =
        std::min(n - 2, static_cast<int>(std::ceil(MicrosToSeconds(l.end) * fps)) + o.search_frames);
    switch (closer.Close(first, last, row, add)) {
      case BilabialOutcome::kAlreadyClosed:
        ++rep.already_closed;
        break;
      case BilabialOutcome::kClosed:
        ++rep.closed;
        break;
      case BilabialOutcome::kClosedByGradient:
        ++rep.closed_by_gradient;
        break;
      case BilabialOutcome::kNotReached:
        ++rep.not_reached;
        break;
      case BilabialOutcome::kSkipped:
        break;
    }
  }
  Y = cols.transpose();
  return rep;
}

std::vector<bool> LongSilenceFrames(const LabelSequence& labels, const PhonemeInventory& inventory,
                                    double fps, int frames, const SilenceOptions& o) {
  std::vector<bool> out(static_cast<std::size_t>(std::max(frames, 0)), false);
  const auto& L = labels.labels;
  for (std::size_t i = 0; i < L.size(); ++i) {
    if (L[i].phone != inventory.silence()) continue;
    // Merge runs of consecutive silence labels.
    std::size_t j = i;
    while (j + 1 < L.size() && L[j + 1].phone == inventory.silence()) ++j;
    // In integer microseconds, so that frame times on the edges compare exactly.
    const Micros margin = MillisToMicros(o.margin_ms);
    const Micros b = L[i].start + (i > 0 ? margin : 0);
    const Micros e = L[j].end - (j + 1 < L.size() ? margin : 0);
    if (e - b >= MillisToMicros(o.min_ms)) {
      for (int k = 0; k < frames; ++k) {
        const Micros t = static_cast<Micros>(std::llround(k * 1e6 / fps));
        if (t >= b && t <= e) out[static_cast<std::size_t>(k)] = true;
      }
    }
    i = j;
  }
  return out;
}

void ReplaceSilence(Tracks* y, const LabelSequence& labels, const PhonemeInventory& inventory,
                    const Eigen::VectorXf& neutral, double fps, const SilenceOptions& o) {
  Tracks& Y = *y;
  const int n = static_cast<int>(Y.rows());
  const auto mask = LongSilenceFrames(labels, inventory, fps, n, o);
  const int fade = std::max(1, static_cast<int>(std::lround(o.fade_ms / 1000.0 * fps)));
  for (int k = 0; k < n; ++k) {
    if (!mask[static_cast<std::size_t>(k)]) continue;
    // Distance to the nearest frame outside the stretch sets the cross-fade weight.
    int dist = fade;
    for (int j = 1; j <= fade; ++j) {
      if ((k - j >= 0 && !mask[static_cast<std::size_t>(k - j)]) ||
          (k + j < n && !mask[static_cast<std::size_t>(k + j)])) {
        dist = j;
        break;
      }
    }
    const float w = static_cast<float>(0.5 - 0.5 * std::cos(std::numbers::pi * std::min(dist, fade) / fade));
    Y.row(k) = (1.0f - w) * Y.row(k) + w * neutral.transpose();
  }
}

namespace {

LowPassBank::Biquad Butterworth2(double cutoff_hz, double fps) {
  const double k = std::tan(std::numbers::pi * cutoff_hz / fps);
  const double norm = 1.0 / (1.0 + std::sqrt(2.0) * k + k * k);
  LowPassBank::Biquad f;
  f.b0 = k * k * norm;
  f.b1 = 2.0 * f.b0;
  f.b2 = f.b0;
  f.a1 = 2.0 * (k * k - 1.0) * norm;
  f.a2 = (1.0 - std::sqrt(2.0) * k + k * k) * norm;
  return f;
}

// Direct form II transposed over one column.
void FilterColumn(const LowPassBank::Biquad& f, std::vector<double>& x) {
  if (x.empty()) return;
  // Start from the steady state of the first value.
  const double x0 = x[0];
  double z1 = x0 * (1.0 - f.b0), z2 = x0 * (f.b2 - f.a2);
  for (double& v : x) {
    const double in = v;
    const double out = f.b0 * in + z1;
    z1 = f.b1 * in - f.a1 * out + z2;
    z2 = f.b2 * in - f.a2 * out;
    v = out;
  }
}

}  // namespace

LowPassBank::LowPassBank(std::vector<double> cutoff_hz, double fps)
    : cutoff_hz_(std::move(cutoff_hz)), fps_(fps) {
  if (!(fps > 0.0)) throw Error("low-pass: the frame rate must be positive");
  for (double c : cutoff_hz_) {
    if (!(c > 0.0 && c < fps / 2.0))
      throw Error("low-pass: cut-off " + std::to_string(c) + " Hz is outside (0, fps/2)");
    filters_.push_back(Butterworth2(c, fps));
  }
}

LowPassBank LowPassBank::Learn(const std::vector<Tracks>& tracks, double fps, double share, double min_hz) {
  if (tracks.empty()) throw Error("low-pass: no training tracks");
  if (!(share > 0.0 && share < 1.0)) throw Error("low-pass: the energy share must be in (0, 1)");
  const int d = static_cast<int>(tracks.front().cols());
  const double step = 0.1;
  const int bins = static_cast<int>(std::floor(fps / 2.0 / step));
  std::vector<std::vector<double>> energy(static_cast<std::size_t>(d),
                                          std::vector<double>(static_cast<std::size_t>(bins), 0.0));
  for (const Tracks& t : tracks) {
    const Eigen::Index n = t.rows();
    if (n < 4) continue;
    const Eigen::RowVectorXd mean = t.cast<double>().colwise().mean();
    // The periodogram of each mean-removed parameter, evaluated on a fixed frequency grid.
    for (int b = 1; b < bins; ++b) {
      const double w = 2.0 * std::numbers::pi * (b * step) / fps;
      for (int p = 0; p < d; ++p) {
        std::complex<double> acc = 0.0;
        for (Eigen::Index i = 0; i < n; ++i)
          acc += (t(i, p) - mean(p)) * std::polar(1.0, -w * static_cast<double>(i));
        energy[static_cast<std::size_t>(p)][static_cast<std::size_t>(b)] +=
            std::norm(acc) / static_cast<double>(n);
      }
    }
  }
  std::vector<double> cut(static_cast<std::size_t>(d));
  for (int p = 0; p < d; ++p) {
    const auto& e = energy[static_cast<std::size_t>(p)];
    double total = 0.0;
    for (double v : e) total += v;
    double acc = 0.0;
    double c = fps * 0.45;
    for (int b = 1; b < bins; ++b) {
      acc += e[static_cast<std::size_t>(b)];
      if (total > 0.0 && acc >= share * total) {
        c = b * step;
        break;
      }
    }
    cut[static_cast<std::size_t>(p)] = std::clamp(c, min_hz, 0.45 * fps);
  }
  return LowPassBank(std::move(cut), fps);
}

Tracks LowPassBank::ZeroPhase(const Tracks& y) const {
  if (y.cols() != dim())
    throw Error("low-pass: " + std::to_string(y.cols()) + " parameters, the filters have " +
                std::to_string(dim()));
  const Eigen::Index n = y.rows();
  Tracks out(n, y.cols());
  if (n == 0) return out;
  const Eigen::Index pad = std::min<Eigen::Index>(n - 1, 12);
  std::vector<double> col;
  for (int p = 0; p < dim(); ++p) {
    col.clear();
    // Odd reflection about the end values, as scipy's filtfilt does.
    for (Eigen::Index i = pad; i >= 1; --i) col.push_back(2.0 * y(0, p) - y(i, p));
    for (Eigen::Index i = 0; i < n; ++i) col.push_back(y(i, p));
    for (Eigen::Index i = 1; i <= pad; ++i) col.push_back(2.0 * y(n - 1, p) - y(n - 1 - i, p));
    FilterColumn(filters_[static_cast<std::size_t>(p)], col);
    std::reverse(col.begin(), col.end());
    FilterColumn(filters_[static_cast<std::size_t>(p)], col);
    std::reverse(col.begin(), col.end());
    for (Eigen::Index i = 0; i < n; ++i)
      out(i, p) = static_cast<float>(col[static_cast<std::size_t>(pad + i)]);
  }
  return out;
}

double LowPassBank::GroupDelayFrames(int d) const {
  const Biquad& f = filters_.at(static_cast<std::size_t>(d));
  auto phase = [&](double w) {
    const std::complex<double> z1 = std::polar(1.0, -w), z2 = std::polar(1.0, -2.0 * w);
    return std::arg((f.b0 + f.b1 * z1 + f.b2 * z2) / (1.0 + f.a1 * z1 + f.a2 * z2));
  };
  const double w = 1e-4;
  return -(phase(w) - phase(-w)) / (2.0 * w);
}

double LowPassBank::MaxGroupDelayMs() const {
  double m = 0.0;
  for (int d = 0; d < dim(); ++d) m = std::max(m, GroupDelayFrames(d));
  return m * 1000.0 / fps_;
}

LowPassBank::Causal::Causal(const LowPassBank& bank)
    : bank_(&bank),
      z1_(static_cast<std::size_t>(bank.dim()), 0.0),
      z2_(static_cast<std::size_t>(bank.dim()), 0.0) {}

void LowPassBank::Causal::Reset(std::span<const float> first) {
  for (int p = 0; p < bank_->dim(); ++p) {
    const Biquad& f = bank_->filters_[static_cast<std::size_t>(p)];
    const double x0 = first[static_cast<std::size_t>(p)];
    z1_[static_cast<std::size_t>(p)] = x0 * (1.0 - f.b0);
    z2_[static_cast<std::size_t>(p)] = x0 * (f.b2 - f.a2);
  }
  primed_ = true;
}

void LowPassBank::Causal::Process(std::span<float> y) {
  if (!primed_) Reset(y);
  for (int p = 0; p < bank_->dim(); ++p) {
    const Biquad& f = bank_->filters_[static_cast<std::size_t>(p)];
    const double in = y[static_cast<std::size_t>(p)];
    const double out = f.b0 * in + z1_[static_cast<std::size_t>(p)];
    z1_[static_cast<std::size_t>(p)] = f.b1 * in - f.a1 * out + z2_[static_cast<std::size_t>(p)];
    z2_[static_cast<std::size_t>(p)] = f.b2 * in - f.a2 * out;
    y[static_cast<std::size_t>(p)] = static_cast<float>(out);
  }
}

Tracks LowPassBank::CausalFilter(const Tracks& y) const {
  Tracks out = y;
  Causal c(*this);
  std::vector<float> row(static_cast<std::size_t>(y.cols()));
  for (Eigen::Index i = 0; i < y.rows(); ++i) {
    for (Eigen::Index p = 0; p < y.cols(); ++p) row[static_cast<std::size_t>(p)] = y(i, p);
    c.Process(row);
    for (Eigen::Index p = 0; p < y.cols(); ++p) out(i, p) = row[static_cast<std::size_t>(p)];
  }
  return out;
}

}  // namespace speechmesh
