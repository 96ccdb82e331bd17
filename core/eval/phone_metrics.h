// How recognised phoneme labels compare with reference labels: the phone error rate (Levenshtein
// alignment of the two phone sequences, silence left out and runs of one phone merged, as phone
// recognisers are scored), the boundary error of the phones the alignment matches, and how the p/b/m of
// the reference are found (what the bilabial constraint needs): a reference bilabial is found when a
// recognised bilabial overlaps it in time, and its onset error is the distance of the two starts.
//
// Pure computation; allocates.
#pragma once

#include <vector>

#include "core/speech/labels.h"

namespace speechmesh {

struct PhoneComparison {
  int reference_phones = 0;  // after silence is removed and runs merged
  int recognized_phones = 0;
  int substitutions = 0, deletions = 0, insertions = 0;
  double per = 0.0;    // (S + D + I) / reference_phones
  int boundaries = 0;  // start and end times of matched phones compared
  double boundary_mean_ms = 0.0, boundary_median_ms = 0.0;
  int bilabials = 0;                    // reference p/b/m
  int bilabials_found = 0;              // overlapped by a recognised p/b/m
  double bilabial_onset_mean_ms = 0.0;  // |start difference| of the found ones
  double bilabial_precision = 0.0;      // recognised p/b/m overlapping a reference one, share
  // Adds another recording's counts (the rates are recomputed over all of them).
  void Add(const PhoneComparison& other);

 private:
  std::vector<double> boundary_ms_;
  std::vector<double> onset_ms_;
  int recognized_bilabials_ = 0, recognized_bilabials_hit_ = 0;
  void Finish();
  friend PhoneComparison ComparePhones(const LabelSequence&, const LabelSequence&, const PhonemeInventory&);
};

PhoneComparison ComparePhones(const LabelSequence& recognized, const LabelSequence& reference,
                              const PhonemeInventory& inventory);

}  // namespace speechmesh
