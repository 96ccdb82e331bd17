#include "core/speech/phonemes.h"

#include <toml++/toml.h>

#include <algorithm>
#include <filesystem>
#include <sstream>

#include "core/base/error.h"

namespace speechmesh {
namespace {

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r' || s.front() == '\n')) {
    s.remove_prefix(1);
  }
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r' || s.back() == '\n')) {
    s.remove_suffix(1);
  }
  return s;
}

std::string StripStressDigits(std::string_view s) {
  std::string out(s);
  while (out.size() > 1 && out.back() >= '0' && out.back() <= '9') out.pop_back();
  return out;
}

std::string StripIpaMarks(std::string_view s) {
  static const char* const kMarks[] = {"\u02C8", "\u02CC", "\u02D0", "\u02D1", "\u0361", "\u035C"};
  std::string out(s);
  for (const char* m : kMarks) {
    const std::string mark(m);
    for (std::size_t at = out.find(mark); at != std::string::npos; at = out.find(mark))
      out.erase(at, mark.size());
  }
  return out;
}

std::string NormaliseKey(std::string_view symbol, const SymbolSet& set) {
  std::string key(symbol);
  if (set.strip_ipa_marks) key = StripIpaMarks(key);
  if (set.strip_stress_digits) key = StripStressDigits(key);
  if (!set.case_sensitive) key = AsciiLower(key);
  return key;
}

std::vector<std::string> StringArray(const toml::table& t, std::string_view key, const std::string& path) {
  const toml::array* arr = t[key].as_array();
  if (arr == nullptr)
    throw Error("phoneme inventory '" + path + "': '" + std::string(key) + "' must be an array");
  std::vector<std::string> out;
  for (const auto& v : *arr) {
    auto s = v.value<std::string>();
    if (!s) throw Error("phoneme inventory '" + path + "': '" + std::string(key) + "' must hold strings");
    out.push_back(*s);
  }
  return out;
}

}  // namespace

PhonemeInventory::PhonemeInventory(std::string name, std::vector<std::string> names, std::string silence,
                                   std::vector<std::string> silence_symbols,
                                   std::vector<std::string> bilabials, std::vector<SymbolSet> sets)
    : name_(std::move(name)), names_(std::move(names)), sets_(std::move(sets)) {
  if (names_.empty()) throw Error("phoneme inventory '" + name_ + "': no phonemes");
  for (std::size_t i = 0; i < names_.size(); ++i) {
    for (std::size_t j = 0; j < i; ++j) {
      if (AsciiLower(names_[i]) == AsciiLower(names_[j])) {
        throw Error("phoneme inventory '" + name_ + "': phoneme '" + names_[i] + "' is listed twice");
      }
    }
  }
  auto sil = Find(silence);
  if (!sil)
    throw Error("phoneme inventory '" + name_ + "': silence '" + silence + "' is not a phoneme of it");
  silence_ = *sil;
  for (const auto& s : silence_symbols) silence_symbols_.push_back(AsciiLower(s));
  bilabial_.assign(names_.size(), false);
  for (const auto& b : bilabials) {
    auto id = Find(b);
    if (!id) throw Error("phoneme inventory '" + name_ + "': bilabial '" + b + "' is not a phoneme of it");
    bilabial_[static_cast<std::size_t>(*id)] = true;
  }
  for (auto& set : sets_) {
    // Keys are stored normalised, so lookups normalise the same way.
    std::map<std::string, std::string> normalised;
    for (const auto& [sym, target] : set.to_inventory) {
      if (!Find(target)) {
        throw Error("symbol set '" + set.name + "': '" + sym + "' maps to '" + target +
                    "', which is not a phoneme of inventory '" + name_ + "'");
      }
      normalised[NormaliseKey(sym, set)] = target;
    }
    set.to_inventory = std::move(normalised);
  }
}

SymbolSet PhonemeInventory::ParseSymbolTable(std::string_view text, const std::string& set_name,
                                             const std::string& source) {
  SymbolSet set;
  set.name = set_name;
  std::size_t line_no = 0;
  std::size_t at = 0;
  while (at <= text.size()) {
    std::size_t nl = text.find('\n', at);
    if (nl == std::string_view::npos) nl = text.size();
    std::string_view line = Trim(text.substr(at, nl - at));
    ++line_no;
    at = nl + 1;
    if (line.empty() || line.front() == '#') continue;
    std::size_t sep = line.find_first_of(" \t");
    if (sep == std::string_view::npos) {
      throw Error("symbol table '" + source + "', line " + std::to_string(line_no) +
                  ": expected 'symbol phoneme', got '" + std::string(line) + "'");
    }
    std::string sym(line.substr(0, sep));
    std::string target(Trim(line.substr(sep)));
    if (target.find_first_of(" \t") != std::string::npos) {
      throw Error("symbol table '" + source + "', line " + std::to_string(line_no) +
                  ": more than two fields in '" + std::string(line) + "'");
    }
    if (!set.to_inventory.emplace(sym, target).second) {
      throw Error("symbol table '" + source + "', line " + std::to_string(line_no) + ": symbol '" + sym +
                  "' is mapped twice");
    }
  }
  return set;
}

PhonemeInventory PhonemeInventory::Load(const std::string& inventory_toml, const std::string& map_dir) {
  const std::string text = ReadFileBytes(inventory_toml, "phoneme inventory");
  toml::table t;
  try {
    t = toml::parse(text, inventory_toml);
  } catch (const toml::parse_error& e) {
    std::ostringstream msg;
    msg << "phoneme inventory '" << inventory_toml << "', line " << e.source().begin.line << ": "
        << e.description();
    throw Error(msg.str());
  }
  const std::string name = t["name"].value_or(std::string("unnamed"));
  auto names = StringArray(t, "phonemes", inventory_toml);
  const auto silence = t["silence"].value<std::string>();
  if (!silence) throw Error("phoneme inventory '" + inventory_toml + "': 'silence' is missing");
  std::vector<std::string> silence_symbols;
  if (t.contains("silence_symbols")) silence_symbols = StringArray(t, "silence_symbols", inventory_toml);
  std::vector<std::string> bilabials;
  if (t.contains("bilabials")) bilabials = StringArray(t, "bilabials", inventory_toml);
  std::vector<SymbolSet> sets;
  if (const toml::array* arr = t["symbol_set"].as_array()) {
    for (const auto& node : *arr) {
      const toml::table* st = node.as_table();
      if (st == nullptr) throw Error("phoneme inventory '" + inventory_toml + "': symbol_set must be tables");
      const auto set_name = (*st)["name"].value<std::string>();
      if (!set_name) throw Error("phoneme inventory '" + inventory_toml + "': a symbol_set has no name");
      const std::string table_path = (std::filesystem::path(map_dir) / (*set_name + ".tsv")).string();
      SymbolSet set = ParseSymbolTable(ReadFileBytes(table_path, "symbol table"), *set_name, table_path);
      set.case_sensitive = (*st)["case_sensitive"].value_or(true);
      set.strip_stress_digits = (*st)["strip_stress_digits"].value_or(false);
      set.strip_ipa_marks = (*st)["strip_ipa_marks"].value_or(false);
      sets.push_back(std::move(set));
    }
  }
  try {
    return PhonemeInventory(name, std::move(names), *silence, std::move(silence_symbols),
                            std::move(bilabials), std::move(sets));
  } catch (const Error& e) {
    throw Error("'" + inventory_toml + "': " + e.what());
  }
}

bool PhonemeInventory::IsBilabial(PhoneId id) const {
  return id >= 0 && id < size() && bilabial_[static_cast<std::size_t>(id)];
}

std::optional<PhoneId> PhonemeInventory::Find(std::string_view name) const {
  for (std::size_t i = 0; i < names_.size(); ++i) {
    if (names_[i] == name) return static_cast<PhoneId>(i);
  }
  const std::string lower = AsciiLower(name);
  for (std::size_t i = 0; i < names_.size(); ++i) {
    if (AsciiLower(names_[i]) == lower) return static_cast<PhoneId>(i);
  }
  return std::nullopt;
}

const SymbolSet* PhonemeInventory::FindSet(std::string_view name) const {
  for (const auto& s : sets_) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

std::optional<PhoneId> PhonemeInventory::Map(std::string_view symbol, const SymbolSet* set) const {
  const std::string_view sym = Trim(symbol);
  if (sym.empty()) return silence_;
  const std::string lower = AsciiLower(sym);
  if (std::find(silence_symbols_.begin(), silence_symbols_.end(), lower) != silence_symbols_.end()) {
    return silence_;
  }
  if (set == nullptr) return Find(StripStressDigits(sym));
  const auto it = set->to_inventory.find(NormaliseKey(sym, *set));
  if (it == set->to_inventory.end()) return std::nullopt;
  return Find(it->second);
}

const SymbolSet* PhonemeInventory::DetectSet(std::span<const std::string> symbols,
                                             std::vector<std::string>* unknown) const {
  const SymbolSet* best = nullptr;
  std::size_t best_mapped = 0;
  for (const auto& set : sets_) {
    std::size_t mapped = 0;
    for (const auto& s : symbols) mapped += Map(s, &set).has_value() ? 1 : 0;
    if (best == nullptr || mapped > best_mapped) {
      best = &set;
      best_mapped = mapped;
    }
  }
  if (unknown != nullptr) {
    unknown->clear();
    for (const auto& s : symbols) {
      if (!Map(s, best)) unknown->push_back(s);
    }
  }
  return best;
}

}  // namespace speechmesh
