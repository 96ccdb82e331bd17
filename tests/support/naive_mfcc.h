// A deliberately naive MFCC reference, written from the definition and sharing no code with core/speech/mfcc:
// double precision, a direct O(N^2) DFT, the filterbank evaluated per bin from the mel formula.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

namespace speechmesh::test {

struct NaiveMfccParams {
  int rate = 16000;
  double a = 0.97;
  int window = 640;
  int hop = 320;
  int nfft = 1024;
  int filters = 26;
  double lo = 0.0;
  double hi = 8000.0;
  double floor = 1e-10;
  int ceps = 13;
};

inline double NaiveMel(double f) { return 2595.0 * std::log10(1.0 + f / 700.0); }

// Pre-emphasis of the whole signal: y[0] = x[0], y[n] = x[n] - a x[n-1].
inline std::vector<double> NaivePreemphasis(const std::vector<float>& x, double a) {
  std::vector<double> y(x.size());
  for (std::size_t n = 0; n < x.size(); ++n) y[n] = x[n] - (n > 0 ? a * x[n - 1] : 0.0);
  return y;
}

// The frame centred at sample `centre` of the pre-emphasised signal y (zero outside [0, y.size())).
// Returns the log mel energies in `log_mel` if given.
inline std::vector<double> NaiveMfccAt(const std::vector<double>& y, std::int64_t centre,
                                       const NaiveMfccParams& p, std::vector<double>* log_mel = nullptr) {
  const double pi = std::numbers::pi;
  std::vector<double> frame(static_cast<std::size_t>(p.nfft), 0.0);
  for (int i = 0; i < p.window; ++i) {
    const std::int64_t n = centre - p.window / 2 + i;
    const double v =
        (n >= 0 && n < static_cast<std::int64_t>(y.size())) ? y[static_cast<std::size_t>(n)] : 0.0;
    frame[static_cast<std::size_t>(i)] = v * (0.54 - 0.46 * std::cos(2.0 * pi * i / (p.window - 1)));
  }
  const int bins = p.nfft / 2 + 1;
  std::vector<double> power(static_cast<std::size_t>(bins));
  for (int k = 0; k < bins; ++k) {
    double re = 0.0, im = 0.0;
    for (int n = 0; n < p.nfft; ++n) {
      re += frame[static_cast<std::size_t>(n)] * std::cos(2.0 * pi * k * n / p.nfft);
      im -= frame[static_cast<std::size_t>(n)] * std::sin(2.0 * pi * k * n / p.nfft);
    }
    power[static_cast<std::size_t>(k)] = re * re + im * im;
  }
  std::vector<double> lm(static_cast<std::size_t>(p.filters));
  const double mlo = NaiveMel(p.lo), mhi = NaiveMel(p.hi);
  for (int f = 0; f < p.filters; ++f) {
    const double l = mlo + (mhi - mlo) * f / (p.filters + 1);
    const double c = mlo + (mhi - mlo) * (f + 1) / (p.filters + 1);
    const double r = mlo + (mhi - mlo) * (f + 2) / (p.filters + 1);
    double e = 0.0;
    for (int k = 0; k < bins; ++k) {
      const double m = NaiveMel(static_cast<double>(k) * p.rate / p.nfft);
      double w = 0.0;
      if (m > l && m <= c) w = (m - l) / (c - l);
      if (m > c && m < r) w = (r - m) / (r - c);
      e += w * power[static_cast<std::size_t>(k)];
    }
    lm[static_cast<std::size_t>(f)] = std::log(std::max(e, p.floor));
  }
  std::vector<double> out(static_cast<std::size_t>(p.ceps));
  for (int i = 0; i < p.ceps; ++i) {
    double s = 0.0;
    for (int j = 0; j < p.filters; ++j)
      s += lm[static_cast<std::size_t>(j)] * std::cos(pi * i * (j + 0.5) / p.filters);
    out[static_cast<std::size_t>(i)] = s * std::sqrt((i == 0 ? 1.0 : 2.0) / p.filters);
  }
  if (log_mel) *log_mel = lm;
  return out;
}

}  // namespace speechmesh::test
