#include "core/face/visual.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>

#include "core/base/error.h"
#include "core/speech/label_stream.h"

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

Tracks UpsampleCubicAt(const Tracks& y, std::span<const double> times, double to_fps, int out_frames) {
  const Eigen::Index n = y.rows(), d = y.cols();
  if (n == 0) throw Error("upsampling: no frames");
  if (static_cast<Eigen::Index>(times.size()) != n)
    throw Error("upsampling: " + std::to_string(times.size()) + " times for " + std::to_string(n) +
                " frames");
  for (Eigen::Index i = 1; i < n; ++i) {
    if (!(times[static_cast<std::size_t>(i)] > times[static_cast<std::size_t>(i - 1)]))
      throw Error("upsampling: the frame times do not increase at frame " + std::to_string(i));
  }
  Tracks out(out_frames, d);
  if (n == 1) {
    for (int k = 0; k < out_frames; ++k) out.row(k) = y.row(0);
    return out;
  }
  auto h = [&](Eigen::Index i) {
    return times[static_cast<std::size_t>(i + 1)] - times[static_cast<std::size_t>(i)];
  };
  // Natural spline: h[i-1] M[i-1] + 2 (h[i-1] + h[i]) M[i] + h[i] M[i+1] = 6 (slope[i] - slope[i-1]).
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n, d);
  if (n > 2) {
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n, d);
    std::vector<double> diag(static_cast<std::size_t>(n), 0.0), upper(static_cast<std::size_t>(n), 0.0);
    for (Eigen::Index i = 1; i + 1 < n; ++i) {
      rhs.row(i) = 6.0 * ((y.row(i + 1).cast<double>() - y.row(i).cast<double>()) / h(i) -
                          (y.row(i).cast<double>() - y.row(i - 1).cast<double>()) / h(i - 1));
      diag[static_cast<std::size_t>(i)] = 2.0 * (h(i - 1) + h(i));
      upper[static_cast<std::size_t>(i)] = h(i);
    }
    for (Eigen::Index i = 2; i + 1 < n; ++i) {
      const double w = h(i - 1) / diag[static_cast<std::size_t>(i - 1)];
      diag[static_cast<std::size_t>(i)] -= w * upper[static_cast<std::size_t>(i - 1)];
      rhs.row(i) -= w * rhs.row(i - 1);
    }
    for (Eigen::Index i = n - 2; i >= 1; --i) {
      Eigen::RowVectorXd v = rhs.row(i);
      if (i + 1 < n - 1) v -= upper[static_cast<std::size_t>(i)] * m.row(i + 1);
      m.row(i) = v / diag[static_cast<std::size_t>(i)];
    }
  }
  Eigen::Index i = 0;
  for (int k = 0; k < out_frames; ++k) {
    const double x = k / to_fps;
    if (x <= times.front()) {
      out.row(k) = y.row(0);
      continue;
    }
    if (x >= times.back()) {
      out.row(k) = y.row(n - 1);
      continue;
    }
    while (times[static_cast<std::size_t>(i + 1)] < x) ++i;
    const double hi = h(i);
    const double a = (times[static_cast<std::size_t>(i + 1)] - x) / hi, b = 1.0 - a;
    const Eigen::RowVectorXd v =
        a * y.row(i).cast<double>() + b * y.row(i + 1).cast<double>() +
        ((a * a * a - a) * m.row(i) + (b * b * b - b) * m.row(i + 1)) * hi * hi / 6.0;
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

const char* ClosureRuleName(ClosureRule rule) { return rule == ClosureRule::kHold ? "hold" : "paper"; }

ClosureRule ParseClosureRule(const std::string& name) {
  if (name == "hold") return ClosureRule::kHold;
  if (name == "paper") return ClosureRule::kPaper;
  throw Error("closure rule '" + name + "': use hold or paper");
}

bool IsBilabialStop(const PhonemeInventory& inventory, PhoneId id) {
  if (!inventory.IsBilabial(id)) return false;
  const std::string& n = inventory.Name(id);
  return n == "p" || n == "b";
}

namespace {

// floor(a / b) and ceil(a / b) for b > 0, without overflow near kForever.
std::int64_t FloorDiv(std::int64_t a, std::int64_t b) { return a / b - ((a % b != 0) && (a < 0)); }
std::int64_t CeilDiv(std::int64_t a, std::int64_t b) { return a / b + ((a % b != 0) && (a > 0)); }

}  // namespace

ClosureSpan HoldSpan(Micros start, Micros end, bool stop, Micros hop_us, const BilabialOptions& o) {
  ClosureSpan s;
  if (end == kUnknownEnd || end >= kForever) {
    s.first = CeilDiv(start, hop_us);
    s.last = kForever / hop_us;
    return s;
  }
  Micros close_end = end;
  if (stop) close_end = end - std::min(MillisToMicros(o.stop_release_ms), (end - start) / 2);
  // Frames with start <= t_k < close_end.
  s.first = CeilDiv(start, hop_us);
  s.last = CeilDiv(close_end, hop_us) - 1;
  if (s.first > s.last) {
    const Micros mid = start + (close_end - start) / 2;
    s.first = s.last = std::max<std::int64_t>(0, FloorDiv(mid + hop_us / 2, hop_us));
  }
  // Always the frame nearest the label's centre (a short stop's centre can fall in its release).
  const std::int64_t centre =
      std::max<std::int64_t>(0, FloorDiv(start + (end - start) / 2 + hop_us / 2, hop_us));
  s.first = std::min(s.first, centre);
  s.last = std::max(s.last, centre);
  return s;
}

float HoldWeight(std::int64_t k, const ClosureSpan& s, int ramp) {
  if (k >= s.first && k <= s.last) return 1.0f;
  const std::int64_t j = k < s.first ? s.first - k : k - s.last;
  if (j > ramp) return 0.0f;
  return static_cast<float>(0.5 + 0.5 * std::cos(std::numbers::pi * static_cast<double>(j) / (ramp + 1)));
}

BilabialOutcome LipCloser::CloseFrame(const Eigen::Ref<const Eigen::VectorXf>& prev,
                                      const Eigen::Ref<const Eigen::VectorXf>& cur,
                                      const Eigen::Ref<const Eigen::VectorXf>& next, float w,
                                      Eigen::Ref<Eigen::VectorXf> out) {
  out = cur;
  if (!(w > 0.0f)) return BilabialOutcome::kSkipped;
  if (Distance(cur) <= target_) return BilabialOutcome::kAlreadyClosed;
  base_ = cur;
  g_ = cur - 0.5f * (prev + next);
  const bool by_gradient = FindDelta(base_, g_);
  out.noalias() += w * delta_;
  cand_ = cur + delta_;
  if (Distance(cand_) > target_) return BilabialOutcome::kNotReached;
  return by_gradient ? BilabialOutcome::kClosedByGradient : BilabialOutcome::kClosed;
}

namespace {

BilabialReport ApplyHold(Tracks* y, const LabelSequence& labels, const PhonemeInventory& inventory,
                         LipCloser& closer, double fps, const BilabialOptions& o) {
  BilabialReport rep;
  Tracks& Y = *y;
  const std::int64_t n = Y.rows();
  const Micros hop = static_cast<Micros>(std::llround(1e6 / fps));
  std::vector<ClosureSpan> spans;
  for (const auto& l : labels.labels) {
    if (!inventory.IsBilabial(l.phone)) continue;
    spans.push_back(HoldSpan(l.start, l.end, IsBilabialStop(inventory, l.phone), hop, o));
  }
  rep.bilabials = static_cast<int>(spans.size());
  if (n == 0 || spans.empty()) return rep;
  const Eigen::MatrixXf base = Y.transpose();  // frames as columns
  Eigen::MatrixXf out = base;
  std::vector<BilabialOutcome> outcome(static_cast<std::size_t>(n), BilabialOutcome::kSkipped);
  for (std::int64_t k = 0; k < n; ++k) {
    float w = 0.0f;
    for (const ClosureSpan& s : spans) w = std::max(w, HoldWeight(k, s, o.spread_frames));
    if (w == 0.0f) continue;
    const auto prev = base.col(std::max<std::int64_t>(k - 1, 0));
    const auto next = base.col(std::min<std::int64_t>(k + 1, n - 1));
    outcome[static_cast<std::size_t>(k)] = closer.CloseFrame(prev, base.col(k), next, w, out.col(k));
  }
  for (const ClosureSpan& s : spans) {
    bool all_closed_before = true, reached = true, gradient = false;
    const std::int64_t lo = std::max<std::int64_t>(0, s.first), hi = std::min<std::int64_t>(n - 1, s.last);
    for (std::int64_t k = lo; k <= hi; ++k) {
      const BilabialOutcome oc = outcome[static_cast<std::size_t>(k)];
      if (oc != BilabialOutcome::kAlreadyClosed) all_closed_before = false;
      if (oc == BilabialOutcome::kNotReached) reached = false;
      if (oc == BilabialOutcome::kClosedByGradient) gradient = true;
    }
    if (lo > hi) continue;
    if (all_closed_before) {
      ++rep.already_closed;
    } else if (!reached) {
      ++rep.not_reached;
    } else if (gradient) {
      ++rep.closed_by_gradient;
    } else {
      ++rep.closed;
    }
  }
  Y = out.transpose();
  return rep;
}

}  // namespace

BilabialReport ApplyBilabialConstraint(Tracks* y, const LabelSequence& labels,
                                       const PhonemeInventory& inventory, const PcaModel& pca,
                                       LipVertices lips, double closed, double rest, double fps,
                                       const BilabialOptions& o) {
  LipCloser closer(pca, lips, closed, rest, o);
  if (o.rule == ClosureRule::kHold) return ApplyHold(y, labels, inventory, closer, fps, o);
  BilabialReport rep;
  Tracks& Y = *y;
  const int n = static_cast<int>(Y.rows());
  const int d = static_cast<int>(Y.cols());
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

FirSmoother::FirSmoother(const std::vector<double>& cutoff_hz, double fps, int half_frames)
    : dim_(static_cast<int>(cutoff_hz.size())), half_(half_frames) {
  if (half_frames < 0 || half_frames > 100)
    throw Error("smoother: half-length " + std::to_string(half_frames) + " frames is outside 0..100");
  if (!(fps > 0.0)) throw Error("smoother: the frame rate must be positive");
  const int width = 2 * half_ + 1;
  taps_.assign(static_cast<std::size_t>(dim_ * width), 0.0);
  for (int d = 0; d < dim_; ++d) {
    const double fc = cutoff_hz[static_cast<std::size_t>(d)];
    if (!(fc > 0.0 && fc < fps / 2.0))
      throw Error("smoother: cut-off " + std::to_string(fc) + " Hz is outside (0, fps/2)");
    const double wc = 2.0 * fc / fps;  // the cut-off as a share of Nyquist
    double sum = 0.0;
    for (int n = -half_; n <= half_; ++n) {
      const double x = std::numbers::pi * wc * n;
      const double sinc = n == 0 ? 1.0 : std::sin(x) / x;
      const double hann = 0.5 + 0.5 * std::cos(std::numbers::pi * n / (half_ + 1));
      const double h = wc * sinc * hann;
      taps_[static_cast<std::size_t>(d * width + n + half_)] = h;
      sum += h;
    }
    for (int n = 0; n < width; ++n) taps_[static_cast<std::size_t>(d * width + n)] /= sum;
  }
}

Tracks FirSmoother::Smooth(const Tracks& y) const {
  if (y.cols() != dim_)
    throw Error("smoother: " + std::to_string(y.cols()) + " parameters, the filters have " +
                std::to_string(dim_));
  const Eigen::Index n = y.rows();
  const Eigen::MatrixXf cols = y.transpose();
  Eigen::MatrixXf out(dim_, n);
  auto row = [&](std::int64_t j) { return cols.col(std::clamp<std::int64_t>(j, 0, n - 1)).data(); };
  for (Eigen::Index k = 0; k < n; ++k) Apply(k, row, out.col(k).data());
  return out.transpose();
}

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

}  // namespace speechmesh
