#include "recognizers/phone_recognizer.h"

#include <cctype>

#include "core/base/error.h"
#include "recognizers/pocketsphinx_recognizer.h"

namespace speechmesh {

void RecognizerConfig::Validate() const {
  if (engine != "pocketsphinx")
    throw Error("recognizer.engine '" + engine + "': unknown (known: pocketsphinx)");
  if (!(beam > 0.0 && beam < 1.0)) throw Error("recognizer.beam must be in (0, 1)");
  if (!(pbeam > 0.0 && pbeam < 1.0)) throw Error("recognizer.pbeam must be in (0, 1)");
  if (!(language_weight > 0.0)) throw Error("recognizer.language_weight must be positive");
  if (stability_ms < 0.0) throw Error("recognizer.stability_ms must be >= 0");
  if (block_ms < 10.0) throw Error("recognizer.block_ms must be >= 10");
  if (max_utterance_ms < 1000.0 || max_utterance_ms < 2.0 * (stability_ms + block_ms)) {
    throw Error("recognizer.max_utterance_ms must be >= 1000 and at least twice stability_ms + block_ms");
  }
  if (threads < 1) throw Error("recognizer.threads must be >= 1");
  if (max_streams < 0) throw Error("recognizer.max_streams must be >= 0");
}

const ConfigSchema<RecognizerConfig>& RecognizerConfigSchema() {
  static const ConfigSchema<RecognizerConfig> kSchema = [] {
    ConfigSchema<RecognizerConfig> s({"recognizer"}, [](const RecognizerConfig& c) { c.Validate(); });
    AddRecognizerKeys(s, [](RecognizerConfig& c) -> RecognizerConfig& { return c; });
    return s;
  }();
  return kSchema;
}

std::unique_ptr<PhoneRecognizer> MakePhoneRecognizer(const RecognizerConfig& config) {
  config.Validate();
  return std::make_unique<PocketSphinxRecognizer>(config);
}

std::optional<PhoneId> MapRecognizedSymbol(const PhonemeInventory& inventory, const std::string& symbol_set,
                                           const std::string& symbol) {
  std::string lower;
  for (const char c : symbol) lower.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  if (lower.empty() || lower == "sil" || lower.front() == '+' || lower == "<s>" || lower == "</s>" ||
      lower == "<sil>") {
    return inventory.silence();
  }
  return inventory.Map(symbol, inventory.FindSet(symbol_set));
}

LabelSequence ToLabelSequence(std::span<const RecognizedPhone> phones, const PhonemeInventory& inventory,
                              const std::string& symbol_set, const std::string& source) {
  LabelSequence out;
  out.source = source;
  out.format = LabelFormat::kPlain;
  out.symbol_set = symbol_set;
  for (const RecognizedPhone& p : phones) {
    if (p.end <= p.start) continue;
    PhoneLabel l;
    l.start = p.start;
    l.end = p.end;
    l.symbol = p.symbol;
    if (auto id = MapRecognizedSymbol(inventory, symbol_set, p.symbol)) {
      l.phone = *id;
    } else {
      l.phone = inventory.silence();
      out.warnings.push_back(source + ": recognised symbol '" + p.symbol +
                             "' is not in the inventory: silence");
    }
    out.labels.push_back(std::move(l));
  }
  return out;
}

LabelSequence RecognizeLabels(PhoneRecognizer& recognizer, std::span<const float> audio_16k,
                              const PhonemeInventory& inventory, const std::string& source) {
  recognizer.AcceptWaveform(audio_16k);
  recognizer.InputFinished();
  std::vector<RecognizedPhone> phones;
  recognizer.TakeFinal(&phones);
  return ToLabelSequence(phones, inventory, recognizer.symbol_set(), source);
}

}  // namespace speechmesh
