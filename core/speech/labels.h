// Phoneme labels: readers for HTK/HTS .lab, plain "start end phone" text, Praat TextGrid (long and short
// text formats), pocketsphinx JSON phone alignments; format detection from the content; mapping of every
// symbol into the phoneme inventory; validation.
//
// A label sequence is sorted, non-overlapping and gap-free: gaps between labelled intervals are filled
// with silence. Times are integer microseconds.
//
// Reading functions allocate and (ReadLabelFile) block on file I/O; they are for the offline path. The
// streaming path receives PhonemeEvents (core/spv.h).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/base/time.h"
#include "core/speech/phonemes.h"

namespace speechmesh {

enum class LabelFormat { kAuto, kHtk, kPlain, kTextGrid, kJson };

// "auto", "htk", "plain", "textgrid", "json"; throws speechmesh::Error for other names.
LabelFormat ParseLabelFormat(std::string_view name);
std::string_view LabelFormatName(LabelFormat format);

struct LabelReadOptions {
  LabelFormat format = LabelFormat::kAuto;
  // TextGrid tier; empty picks the first interval tier whose name contains "phon" (any case).
  std::string tier;
  // Symbol set name (see PhonemeInventory); empty detects the set that maps the file's symbols.
  std::string symbol_set;
  // Map unknown symbols to silence with a warning instead of failing.
  bool lenient = false;
};

struct PhoneLabel {
  Micros start = 0;
  Micros end = 0;
  PhoneId phone = 0;
  std::string symbol;  // as written in the file ("" for filled gaps)
  int line = 0;        // line in the file, 0 if none (filled gaps, JSON)
};

struct LabelSequence {
  std::vector<PhoneLabel> labels;
  std::string source;  // file name
  LabelFormat format = LabelFormat::kAuto;
  std::string symbol_set;  // the set the symbols were mapped through
  std::vector<std::string> warnings;

  Micros end_time() const { return labels.empty() ? 0 : labels.back().end; }
  // The phoneme at time t (start <= t < end); silence outside the labels.
  PhoneId PhoneAt(Micros t, PhoneId silence) const;
};

// Detects the format of label text: TextGrid ("ooTextFile"), JSON ('{'), HTK (integer times) or plain.
LabelFormat DetectLabelFormat(std::string_view text);

// Parses label text; `source` names it in errors ("labels 'a.lab', line 3: unknown phoneme 'qx'").
LabelSequence ParseLabels(std::string_view text, const std::string& source, const PhonemeInventory& inventory,
                          const LabelReadOptions& options = {});

// Reads and parses a label file. Throws speechmesh::Error naming the file when it is missing or malformed.
LabelSequence ReadLabelFile(const std::string& path, const PhonemeInventory& inventory,
                            const LabelReadOptions& options = {});

// Writes labels as plain "start end phone" text (seconds, inventory names).
std::string FormatPlainLabels(const LabelSequence& labels, const PhonemeInventory& inventory);

}  // namespace speechmesh
