#include "core/eval/phone_metrics.h"

#include <algorithm>
#include <cmath>

namespace speechmesh {
namespace {

// The phones without silence, runs of the same phone merged into one interval.
std::vector<PhoneLabel> Tokens(const LabelSequence& s, const PhonemeInventory& inv) {
  std::vector<PhoneLabel> out;
  PhoneId prev = -1;
  for (const PhoneLabel& l : s.labels) {
    if (l.phone == inv.silence() || l.end <= l.start) {
      prev = -1;
      continue;
    }
    if (l.phone == prev && !out.empty() && out.back().end == l.start) {
      out.back().end = l.end;
      continue;
    }
    out.push_back(l);
    prev = l.phone;
  }
  return out;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double Mean(const std::vector<double>& v) {
  if (v.empty()) return 0.0;
  double s = 0.0;
  for (const double x : v) s += x;
  return s / static_cast<double>(v.size());
}

}  // namespace

void PhoneComparison::Finish() {
  per = reference_phones > 0 ? static_cast<double>(substitutions + deletions + insertions) /
                                   static_cast<double>(reference_phones)
                             : 0.0;
  boundaries = static_cast<int>(boundary_ms_.size());
  boundary_mean_ms = Mean(boundary_ms_);
  boundary_median_ms = Median(boundary_ms_);
  bilabial_onset_mean_ms = Mean(onset_ms_);
  bilabial_precision = recognized_bilabials_ > 0 ? static_cast<double>(recognized_bilabials_hit_) /
                                                       static_cast<double>(recognized_bilabials_)
                                                 : 0.0;
}

void PhoneComparison::Add(const PhoneComparison& o) {
  reference_phones += o.reference_phones;
  recognized_phones += o.recognized_phones;
  substitutions += o.substitutions;
  deletions += o.deletions;
  insertions += o.insertions;
  bilabials += o.bilabials;
  bilabials_found += o.bilabials_found;
  boundary_ms_.insert(boundary_ms_.end(), o.boundary_ms_.begin(), o.boundary_ms_.end());
  onset_ms_.insert(onset_ms_.end(), o.onset_ms_.begin(), o.onset_ms_.end());
  recognized_bilabials_ += o.recognized_bilabials_;
  recognized_bilabials_hit_ += o.recognized_bilabials_hit_;
  Finish();
}

PhoneComparison ComparePhones(const LabelSequence& recognized, const LabelSequence& reference,
                              const PhonemeInventory& inventory) {
  const std::vector<PhoneLabel> h = Tokens(recognized, inventory);
  const std::vector<PhoneLabel> r = Tokens(reference, inventory);
  const std::size_t n = r.size(), m = h.size();
  // Levenshtein with unit costs; ties prefer a match/substitution, then deletion.
  std::vector<int> d((n + 1) * (m + 1));
  auto D = [&](std::size_t i, std::size_t j) -> int& { return d[i * (m + 1) + j]; };
  for (std::size_t i = 0; i <= n; ++i) D(i, 0) = static_cast<int>(i);
  for (std::size_t j = 0; j <= m; ++j) D(0, j) = static_cast<int>(j);
  for (std::size_t i = 1; i <= n; ++i) {
    for (std::size_t j = 1; j <= m; ++j) {
      const int sub = D(i - 1, j - 1) + (r[i - 1].phone == h[j - 1].phone ? 0 : 1);
      D(i, j) = std::min({sub, D(i - 1, j) + 1, D(i, j - 1) + 1});
    }
  }
  PhoneComparison c;
  c.reference_phones = static_cast<int>(n);
  c.recognized_phones = static_cast<int>(m);
  std::size_t i = n, j = m;
  while (i > 0 || j > 0) {
    if (i > 0 && j > 0 && D(i, j) == D(i - 1, j - 1) + (r[i - 1].phone == h[j - 1].phone ? 0 : 1)) {
      if (r[i - 1].phone == h[j - 1].phone) {
        c.boundary_ms_.push_back(std::abs(static_cast<double>(r[i - 1].start - h[j - 1].start)) / 1000.0);
        c.boundary_ms_.push_back(std::abs(static_cast<double>(r[i - 1].end - h[j - 1].end)) / 1000.0);
      } else {
        ++c.substitutions;
      }
      --i;
      --j;
    } else if (i > 0 && D(i, j) == D(i - 1, j) + 1) {
      ++c.deletions;
      --i;
    } else {
      ++c.insertions;
      --j;
    }
  }
  // Bilabials by time overlap, on the labels as given (silence cannot be a bilabial).
  for (const PhoneLabel& ref : reference.labels) {
    if (!inventory.IsBilabial(ref.phone)) continue;
    ++c.bilabials;
    double best = -1.0;
    for (const PhoneLabel& rec : recognized.labels) {
      if (!inventory.IsBilabial(rec.phone) || rec.end <= ref.start || rec.start >= ref.end) continue;
      const double e = std::abs(static_cast<double>(rec.start - ref.start)) / 1000.0;
      if (best < 0.0 || e < best) best = e;
    }
    if (best >= 0.0) {
      ++c.bilabials_found;
      c.onset_ms_.push_back(best);
    }
  }
  for (const PhoneLabel& rec : recognized.labels) {
    if (!inventory.IsBilabial(rec.phone)) continue;
    ++c.recognized_bilabials_;
    for (const PhoneLabel& ref : reference.labels) {
      if (inventory.IsBilabial(ref.phone) && rec.end > ref.start && rec.start < ref.end) {
        ++c.recognized_bilabials_hit_;
        break;
      }
    }
  }
  c.Finish();
  return c;
}

}  // namespace speechmesh
