// Writers of phoneme labels, each read back by core/speech/labels.h: HTK .lab ("start end phone", times in
// 100 ns), Praat TextGrid (long text format, one interval tier "phones"), and pocketsphinx-style JSON
// ({"b","d","t","w": [one word "(phones)" {"b","d","w": [phones {"b","d","t"}]}]}). Symbols are the
// inventory's names.
#pragma once

#include <string>

#include "core/speech/labels.h"

namespace speechmesh {

std::string FormatHtkLabels(const LabelSequence& labels, const PhonemeInventory& inventory);
std::string FormatTextGrid(const LabelSequence& labels, const PhonemeInventory& inventory);
std::string FormatJsonLabels(const LabelSequence& labels, const PhonemeInventory& inventory);

// By the extension of `path`: .lab (HTK), .TextGrid, .json, anything else plain text. Written atomically.
// Throws speechmesh::Error naming the file when it cannot be written.
void WriteLabelFile(const std::string& path, const LabelSequence& labels, const PhonemeInventory& inventory);

}  // namespace speechmesh
