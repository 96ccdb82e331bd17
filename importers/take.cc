#include "importers/take.h"

namespace speechmesh {

Take ReadTake(const TakeFiles& f, const PhonemeInventory& inventory) {
  Take t;
  AudioReadOptions ao;
  ao.target_rate = 0;
  t.audio = ReadAudioFile(f.audio, ao);
  if (!f.labels.empty()) t.labels = ReadTakeLabels(f, inventory);
  return t;
}

LabelSequence ReadTakeLabels(const TakeFiles& f, const PhonemeInventory& inventory) {
  LabelReadOptions lo;
  lo.format = ParseLabelFormat(f.label_format);
  lo.symbol_set = f.symbol_set;
  lo.lenient = f.lenient;
  return ReadLabelFile(f.labels, inventory, lo);
}

}  // namespace speechmesh
