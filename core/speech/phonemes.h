// The phoneme inventory (the SPV's dimensions, the one-hot P's classes) and the tables that map other
// symbol sets into it.
//
// The default inventory (config/phonemes.toml) is the 39 ARPAbet phonemes of CMUdict plus silence.
// Symbol sets with a table in config/phone-maps/: arpabet (stress digits stripped, any case), timit,
// mrpa, ipa (UTF-8; stress and length marks ignored), sampa, espeak (espeak-ng's mnemonics), festival
// (flite's and CMU ARCTIC's phones).
//
// Immutable after construction: safe to share between threads.
#pragma once

#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/base/text.h"

namespace speechmesh {

using PhoneId = int;

// A mapping from one symbol set into the inventory.
struct SymbolSet {
  std::string name;
  bool case_sensitive = true;
  bool strip_stress_digits = false;                 // ARPAbet: AA1 -> AA
  bool strip_ipa_marks = false;                     // IPA: drop ˈ ˌ ː ˑ and tie bars before lookup
  std::map<std::string, std::string> to_inventory;  // symbol -> inventory phoneme name
};

class PhonemeInventory {
 public:
  // `names` are the inventory's phonemes; `silence` must be one of them; `bilabials` too.
  PhonemeInventory(std::string name, std::vector<std::string> names, std::string silence,
                   std::vector<std::string> silence_symbols, std::vector<std::string> bilabials,
                   std::vector<SymbolSet> sets);

  // Parses the inventory TOML (see config/phonemes.toml) and the symbol maps in `map_dir`; errors name
  // the file and the line. Reads files: the edge of core.
  static PhonemeInventory Load(const std::string& inventory_toml, const std::string& map_dir);
  // Parses a symbol table "symbol<TAB or spaces>phoneme", '#' comments; `source` names it in errors.
  static SymbolSet ParseSymbolTable(std::string_view text, const std::string& set_name,
                                    const std::string& source);

  const std::string& name() const { return name_; }
  int size() const { return static_cast<int>(names_.size()); }
  const std::string& Name(PhoneId id) const { return names_.at(static_cast<std::size_t>(id)); }
  std::span<const std::string> names() const { return names_; }
  PhoneId silence() const { return silence_; }
  bool IsBilabial(PhoneId id) const;
  std::span<const SymbolSet> symbol_sets() const { return sets_; }

  // The inventory phoneme called `name` (exactly, or in any case).
  std::optional<PhoneId> Find(std::string_view name) const;

  // Maps `symbol` through `set` (nullptr: the inventory's own names, any case, stress digits stripped).
  // Empty symbols and pause markers mean silence. nullopt if unknown.
  std::optional<PhoneId> Map(std::string_view symbol, const SymbolSet* set) const;
  const SymbolSet* FindSet(std::string_view name) const;

  // Picks the symbol set under which the most of `symbols` map (all, ideally). Ties go to the earlier set
  // in the order arpabet, timit, mrpa, ipa, sampa, espeak. `unknown` receives the symbols that still fail.
  const SymbolSet* DetectSet(std::span<const std::string> symbols, std::vector<std::string>* unknown) const;

 private:
  std::string name_;
  std::vector<std::string> names_;
  PhoneId silence_ = 0;
  std::vector<std::string> silence_symbols_;  // lower case
  std::vector<bool> bilabial_;
  std::vector<SymbolSet> sets_;
};

}  // namespace speechmesh
