#include "core/speech/labels.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/base/error.h"
#include "core/base/text.h"

namespace speechmesh {
namespace {

// An interval as read from a file, before mapping and validation.
struct RawInterval {
  double start = 0.0;  // seconds
  double end = 0.0;
  std::string symbol;
  int line = 0;
  std::string where;  // extra location, e.g. "tier 'phone', interval 3"
};

[[noreturn]] void Fail(const std::string& source, int line, const std::string& what) {
  std::string msg = "labels '" + source + "'";
  if (line > 0) msg += ", line " + std::to_string(line);
  throw Error(msg + ": " + what);
}

bool ParseDouble(std::string_view s, double* out) {
  // std::from_chars for double is available in GCC 11+.
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (b != e && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, e, *out);
  return ec == std::errc() && p == e && std::isfinite(*out);
}

bool IsInteger(std::string_view s) {
  if (s.empty()) return false;
  std::size_t i = (s[0] == '-' || s[0] == '+') ? 1 : 0;
  if (i == s.size()) return false;
  for (; i < s.size(); ++i) {
    if (!std::isdigit(static_cast<unsigned char>(s[i]))) return false;
  }
  return true;
}

// ---------------------------------------------------------------------------------------------------------
// HTK / HTS .lab: "start end label" with times in 100 ns units. Full-context labels carry the current phone
// between '-' and '+'. State-level labels ("...[2]") of one phone are merged into one interval.

std::string HtkPhone(std::string_view label) {
  const std::size_t minus = label.find('-');
  if (minus != std::string_view::npos) {
    const std::size_t plus = label.find('+', minus + 1);
    if (plus != std::string_view::npos) return std::string(label.substr(minus + 1, plus - minus - 1));
  }
  return std::string(label);
}

std::string_view StripStateSuffix(std::string_view label) {
  if (label.size() >= 3 && label.back() == ']') {
    const std::size_t open = label.rfind('[');
    if (open != std::string_view::npos && open + 2 <= label.size() - 1 &&
        IsInteger(label.substr(open + 1, label.size() - open - 2))) {
      return label.substr(0, open);
    }
  }
  return label;
}

std::vector<RawInterval> ParseTimedLines(std::string_view text, const std::string& source, bool htk) {
  std::vector<RawInterval> out;
  std::string prev_full;
  ForEachLine(text, [&](std::string_view line, int line_no) {
    const auto f = SplitFields(line);
    if (f.empty() || f[0].front() == '#') return;
    if (htk && f[0] == ".") return;  // HTK master label file separator
    if (f.size() < 3) Fail(source, line_no, "expected 'start end phone', got '" + std::string(line) + "'");
    double start = 0.0;
    double end = 0.0;
    if (htk && (!IsInteger(f[0]) || !IsInteger(f[1]))) {
      Fail(source, line_no,
           "HTK label times must be integers in 100 ns units, got '" + std::string(f[0]) + " " +
               std::string(f[1]) + "'");
    }
    if (!ParseDouble(f[0], &start) || !ParseDouble(f[1], &end)) {
      Fail(source, line_no,
           "times '" + std::string(f[0]) + "' and '" + std::string(f[1]) + "' are not numbers");
    }
    if (htk) {
      start *= 1e-7;
      end *= 1e-7;
    }
    if (f.size() > 3 && !htk) {
      Fail(source, line_no, "expected 'start end phone', got " + std::to_string(f.size()) + " fields");
    }
    const std::string_view full = htk ? StripStateSuffix(f[2]) : f[2];
    if (htk && !out.empty() && full != f[2] && full == prev_full) {
      out.back().end = end;  // next HMM state of the same phone
      return;
    }
    prev_full = std::string(full);
    out.push_back({start, end, htk ? HtkPhone(full) : std::string(f[2]), line_no, ""});
  });
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// Praat TextGrid, long and short text formats. Both are the same sequence of numbers, strings and flags;
// the long format adds "key =" labels and "item [1]:" headers, which the lexer skips as Praat does.

struct Token {
  enum Kind { kNumber, kString, kFlag } kind;
  std::string text;
  double number = 0.0;
  int line = 0;
};

std::string Utf16ToUtf8(std::string_view bytes, bool big_endian) {
  std::string out;
  auto unit = [&](std::size_t i) -> std::uint32_t {
    const auto a = static_cast<unsigned char>(bytes[i]);
    const auto b = static_cast<unsigned char>(bytes[i + 1]);
    return big_endian ? (a << 8 | b) : (b << 8 | a);
  };
  for (std::size_t i = 2; i + 1 < bytes.size(); i += 2) {
    std::uint32_t cp = unit(i);
    if (cp >= 0xD800 && cp < 0xDC00 && i + 3 < bytes.size()) {
      const std::uint32_t lo = unit(i + 2);
      if (lo >= 0xDC00 && lo < 0xE000) {
        cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
        i += 2;
      }
    }
    if (cp < 0x80) {
      out += static_cast<char>(cp);
    } else if (cp < 0x800) {
      out += static_cast<char>(0xC0 | (cp >> 6));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    } else if (cp < 0x10000) {
      out += static_cast<char>(0xE0 | (cp >> 12));
      out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    } else {
      out += static_cast<char>(0xF0 | (cp >> 18));
      out += static_cast<char>(0x80 | ((cp >> 12) & 0x3F));
      out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    }
  }
  return out;
}

std::vector<Token> LexTextGrid(std::string_view text, const std::string& source) {
  std::vector<Token> tokens;
  int line = 1;
  std::size_t i = 0;
  const std::size_t n = text.size();
  while (i < n) {
    const char c = text[i];
    if (c == '\n') {
      ++line;
      ++i;
    } else if (std::isspace(static_cast<unsigned char>(c))) {
      ++i;
    } else if (c == '"') {
      const int start_line = line;
      std::string s;
      ++i;
      for (;;) {
        if (i >= n) Fail(source, start_line, "unterminated string in TextGrid");
        if (text[i] == '"') {
          if (i + 1 < n && text[i + 1] == '"') {
            s += '"';
            i += 2;
            continue;
          }
          ++i;
          break;
        }
        if (text[i] == '\n') ++line;
        s += text[i++];
      }
      tokens.push_back({Token::kString, std::move(s), 0.0, start_line});
    } else if (c == '!') {
      while (i < n && text[i] != '\n') ++i;  // comment
    } else {
      std::size_t j = i;
      while (j < n && !std::isspace(static_cast<unsigned char>(text[j]))) ++j;
      const std::string_view word = text.substr(i, j - i);
      i = j;
      if (word.front() == '<' && word.back() == '>') {
        tokens.push_back({Token::kFlag, std::string(word), 0.0, line});
        continue;
      }
      double v = 0.0;
      if ((std::isdigit(static_cast<unsigned char>(word.front())) || word.front() == '-' ||
           word.front() == '.') &&
          ParseDouble(word, &v)) {
        tokens.push_back({Token::kNumber, std::string(word), v, line});
      }
      // Anything else ("xmin", "=", "item", "[1]:", "intervals:") is a label of the long format.
    }
  }
  return tokens;
}

class TokenReader {
 public:
  TokenReader(const std::vector<Token>& t, const std::string& source) : t_(t), source_(source) {}
  const Token& Next(Token::Kind kind, const char* what) {
    if (at_ >= t_.size()) {
      Fail(source_, t_.empty() ? 0 : t_.back().line, std::string("TextGrid ends early, expected ") + what);
    }
    const Token& tok = t_[at_++];
    if (tok.kind != kind)
      Fail(source_, tok.line,
           std::string("malformed TextGrid: expected ") + what + ", got '" + tok.text + "'");
    return tok;
  }
  double Number(const char* what) { return Next(Token::kNumber, what).number; }
  std::string String(const char* what) { return Next(Token::kString, what).text; }
  int Count(const char* what) {
    const Token& tok = Next(Token::kNumber, what);
    if (tok.number < 0 || tok.number > 1e7 || tok.number != std::floor(tok.number)) {
      Fail(source_, tok.line, std::string("malformed TextGrid: bad ") + what + " '" + tok.text + "'");
    }
    return static_cast<int>(tok.number);
  }
  int line() const { return at_ < t_.size() ? t_[at_].line : 0; }
  bool AtFlag() const { return at_ < t_.size() && t_[at_].kind == Token::kFlag; }
  void Skip() { ++at_; }

 private:
  const std::vector<Token>& t_;
  const std::string& source_;
  std::size_t at_ = 0;
};

std::vector<RawInterval> ParseTextGrid(std::string_view text, const std::string& source,
                                       const std::string& tier) {
  std::string converted;
  if (text.size() >= 2 && static_cast<unsigned char>(text[0]) == 0xFF &&
      static_cast<unsigned char>(text[1]) == 0xFE) {
    converted = Utf16ToUtf8(text, false);
    text = converted;
  } else if (text.size() >= 2 && static_cast<unsigned char>(text[0]) == 0xFE &&
             static_cast<unsigned char>(text[1]) == 0xFF) {
    converted = Utf16ToUtf8(text, true);
    text = converted;
  } else if (text.size() >= 3 && text.substr(0, 3) == "\xEF\xBB\xBF") {
    text.remove_prefix(3);
  }
  const auto tokens = LexTextGrid(text, source);
  TokenReader r(tokens, source);
  if (r.String("file type \"ooTextFile\"") != "ooTextFile") Fail(source, 1, "not a Praat text file");
  const std::string cls = r.String("object class");
  if (cls != "TextGrid") Fail(source, 2, "object class is '" + cls + "', not 'TextGrid'");
  r.Number("xmin");
  r.Number("xmax");
  if (!r.AtFlag()) Fail(source, r.line(), "malformed TextGrid: expected <exists> or <absent>");
  const bool exists = tokens.size() > 4 && tokens[4].text == "<exists>";
  r.Skip();
  std::vector<std::string> names;
  if (exists) {
    const int n_tiers = r.Count("tier count");
    for (int ti = 0; ti < n_tiers; ++ti) {
      const int tier_line = r.line();
      const std::string tier_class = r.String("tier class");
      const std::string name = r.String("tier name");
      names.push_back(name);
      r.Number("tier xmin");
      r.Number("tier xmax");
      const int count = r.Count("interval count");
      const bool interval = tier_class == "IntervalTier";
      if (!interval && tier_class != "TextTier") {
        Fail(source, tier_line, "unknown tier class '" + tier_class + "'");
      }
      bool chosen = false;
      if (interval) {
        if (tier.empty()) {
          chosen = AsciiLower(name).find("phon") != std::string::npos;
        } else {
          chosen = name == tier || AsciiLower(name) == AsciiLower(tier);
        }
      }
      std::vector<RawInterval> out;
      for (int k = 0; k < count; ++k) {
        if (interval) {
          const int line = r.line();
          const double a = r.Number("interval xmin");
          const double b = r.Number("interval xmax");
          std::string s = r.String("interval text");
          if (chosen) {
            out.push_back(
                {a, b, std::move(s), line, "tier '" + name + "', interval " + std::to_string(k + 1)});
          }
        } else {
          r.Number("point time");
          r.String("point mark");
        }
      }
      if (chosen) return out;
    }
  }
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : ", ") + ("'" + n + "'");
  if (tier.empty()) {
    Fail(source, 0,
         "no interval tier whose name contains 'phon' (tiers: " + (list.empty() ? "none" : list) +
             "); choose one by name");
  }
  Fail(source, 0, "no interval tier named '" + tier + "' (tiers: " + (list.empty() ? "none" : list) + ")");
}

// ---------------------------------------------------------------------------------------------------------
// pocketsphinx JSON alignments: {"b": begin s, "d": duration s, "t": text, "w": [words {.., "w": [phones]}]}.

std::vector<RawInterval> ParseJson(std::string_view text, const std::string& source) {
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for huge numbers
    Fail(source, 0, std::string("malformed JSON: ") + e.what());
  }
  auto number = [&](const nlohmann::json& j, const char* key, const std::string& where) {
    if (!j.is_object() || !j.contains(key) || !j[key].is_number()) {
      Fail(source, 0, where + ": missing number '" + key + "'");
    }
    return j[key].get<double>();
  };
  if (!doc.is_object() || !doc.contains("w") || !doc["w"].is_array()) {
    Fail(source, 0, "JSON alignment needs an object with a word array 'w'");
  }
  std::vector<RawInterval> out;
  int wi = 0;
  for (const auto& word : doc["w"]) {
    ++wi;
    const std::string wname = word.is_object() && word.contains("t") && word["t"].is_string()
                                  ? word["t"].get<std::string>()
                                  : std::string("?");
    const std::string wwhere = "word " + std::to_string(wi) + " '" + wname + "'";
    if (!word.is_object() || !word.contains("w") || !word["w"].is_array()) {
      Fail(source, 0, wwhere + " has no phone alignment 'w' (a word-level alignment?)");
    }
    int pi = 0;
    for (const auto& phone : word["w"]) {
      ++pi;
      const std::string where = wwhere + ", phone " + std::to_string(pi);
      const double b = number(phone, "b", where);
      const double d = number(phone, "d", where);
      if (!phone.contains("t") || !phone["t"].is_string()) Fail(source, 0, where + ": missing text 't'");
      out.push_back({b, b + d, phone["t"].get<std::string>(), 0, where});
    }
  }
  return out;
}

[[noreturn]] void FailAt(const std::string& source, const RawInterval& r, const std::string& what) {
  std::string msg = "labels '" + source + "'";
  if (r.line > 0) msg += ", line " + std::to_string(r.line);
  if (!r.where.empty()) msg += " (" + r.where + ")";
  throw Error(msg + ": " + what);
}

std::string Location(const RawInterval& r) {
  std::string s;
  if (r.line > 0) s += ", line " + std::to_string(r.line);
  if (!r.where.empty()) s += " (" + r.where + ")";
  return s;
}

// Splits a symbol that is a concatenation of known symbols ("PT" in a real TextGrid) into them, longest
// match first. Empty if it is not one.
std::vector<PhoneId> SplitCompound(std::string_view symbol, const PhonemeInventory& inventory,
                                   const SymbolSet* set) {
  // No phoneme symbol of any set is longer than a few bytes; trying only pieces up to this long keeps
  // the greedy search linear in the symbol (a fuzzer's long symbol must not take quadratic time).
  constexpr std::size_t kLongestPiece = 32;
  std::vector<PhoneId> parts;
  std::size_t at = 0;
  while (at < symbol.size()) {
    std::size_t len = std::min(symbol.size() - at, kLongestPiece);
    for (; len > 0; --len) {
      const std::string_view piece = symbol.substr(at, len);
      if (piece.find_first_not_of(" \t") == std::string_view::npos) break;
      const auto id = inventory.Map(piece, set);
      if (id && *id != inventory.silence()) {
        parts.push_back(*id);
        break;
      }
    }
    if (len == 0) return {};
    at += len;
  }
  return parts.size() >= 2 ? parts : std::vector<PhoneId>{};
}

}  // namespace

LabelFormat ParseLabelFormat(std::string_view name) {
  const std::string n = AsciiLower(name);
  if (n == "auto" || n.empty()) return LabelFormat::kAuto;
  if (n == "htk" || n == "lab" || n == "hts") return LabelFormat::kHtk;
  if (n == "plain" || n == "txt") return LabelFormat::kPlain;
  if (n == "textgrid" || n == "praat") return LabelFormat::kTextGrid;
  if (n == "json") return LabelFormat::kJson;
  throw Error("unknown label format '" + std::string(name) +
              "' (expected auto, htk, plain, textgrid or json)");
}

std::string_view LabelFormatName(LabelFormat format) {
  switch (format) {
    case LabelFormat::kAuto:
      return "auto";
    case LabelFormat::kHtk:
      return "htk";
    case LabelFormat::kPlain:
      return "plain";
    case LabelFormat::kTextGrid:
      return "textgrid";
    case LabelFormat::kJson:
      return "json";
  }
  return "auto";
}

LabelFormat DetectLabelFormat(std::string_view text) {
  if (text.size() >= 2 &&
      (static_cast<unsigned char>(text[0]) == 0xFF || static_cast<unsigned char>(text[0]) == 0xFE)) {
    return LabelFormat::kTextGrid;  // UTF-16 with a byte order mark: only Praat writes that
  }
  if (text.substr(0, std::min<std::size_t>(text.size(), 256)).find("ooTextFile") != std::string_view::npos) {
    return LabelFormat::kTextGrid;
  }
  std::size_t i = 0;
  while (i < text.size() && std::isspace(static_cast<unsigned char>(text[i]))) ++i;
  if (i < text.size() && (text[i] == '{' || text[i] == '[')) return LabelFormat::kJson;
  // HTK if every time field is an integer; plain seconds otherwise.
  bool all_integer = true;
  bool any = false;
  ForEachLine(text, [&](std::string_view line, int) {
    const auto f = SplitFields(line);
    if (f.size() < 2 || f[0].front() == '#' || f[0] == ".") return;
    any = true;
    if (!IsInteger(f[0]) || !IsInteger(f[1])) all_integer = false;
  });
  return any && all_integer ? LabelFormat::kHtk : LabelFormat::kPlain;
}

PhoneId LabelSequence::PhoneAt(Micros t, PhoneId silence) const {
  auto it = std::upper_bound(labels.begin(), labels.end(), t,
                             [](Micros v, const PhoneLabel& l) { return v < l.start; });
  if (it == labels.begin()) return silence;
  --it;
  return t < it->end ? it->phone : silence;
}

LabelSequence ParseLabels(std::string_view text, const std::string& source, const PhonemeInventory& inventory,
                          const LabelReadOptions& options) {
  LabelSequence seq;
  seq.source = source;
  seq.format = options.format == LabelFormat::kAuto ? DetectLabelFormat(text) : options.format;
  std::vector<RawInterval> raw;
  switch (seq.format) {
    case LabelFormat::kHtk:
      raw = ParseTimedLines(text, source, true);
      break;
    case LabelFormat::kPlain:
      raw = ParseTimedLines(text, source, false);
      break;
    case LabelFormat::kTextGrid:
      raw = ParseTextGrid(text, source, options.tier);
      break;
    case LabelFormat::kJson:
      raw = ParseJson(text, source);
      break;
    case LabelFormat::kAuto:
      break;
  }
  if (raw.empty()) Fail(source, 0, "no labels");

  // The symbol set: given, or the one that maps the most of this file's symbols.
  const SymbolSet* set = nullptr;
  if (!options.symbol_set.empty()) {
    set = inventory.FindSet(options.symbol_set);
    if (set == nullptr)
      throw Error("labels '" + source + "': unknown symbol set '" + options.symbol_set + "'");
  } else {
    std::vector<std::string> symbols;
    for (const auto& r : raw) symbols.push_back(r.symbol);
    set = inventory.DetectSet(symbols, nullptr);
  }
  seq.symbol_set = set != nullptr ? set->name : "inventory";

  Micros prev_end = 0;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    const RawInterval& r = raw[i];
    if (r.start < 0.0) FailAt(source, r, "negative start time " + std::to_string(r.start) + " s");
    const Micros start = SecondsToMicros(r.start);
    const Micros end = SecondsToMicros(r.end);
    if (end < start) {
      FailAt(source, r,
             "negative duration: '" + r.symbol + "' ends at " + std::to_string(r.end) +
                 " s before it starts at " + std::to_string(r.start) + " s");
    }
    if (i > 0 && start < raw[i - 1].start * 1e6 - 0.5) {
      FailAt(source, r,
             "labels are not sorted: '" + r.symbol + "' starts at " + std::to_string(r.start) +
                 " s, before the previous label");
    }
    if (start < prev_end) {
      FailAt(source, r,
             "overlapping labels: '" + r.symbol + "' starts at " + std::to_string(r.start) +
                 " s, before the previous label ends at " + std::to_string(MicrosToSeconds(prev_end)) + " s");
    }
    if (start > prev_end) {
      seq.labels.push_back({prev_end, start, inventory.silence(), "", 0});  // fill the gap with silence
    }
    prev_end = end;
    if (const auto id = inventory.Map(r.symbol, set)) {
      seq.labels.push_back({start, end, *id, r.symbol, r.line});
      continue;
    }
    if (const auto parts = SplitCompound(r.symbol, inventory, set); !parts.empty()) {
      // Equal shares of the interval, the last one ending exactly at its end.
      std::string names;
      const auto n = static_cast<Micros>(parts.size());
      for (Micros p = 0; p < n; ++p) {
        const Micros a = start + (end - start) * p / n;
        const Micros b = p + 1 == n ? end : start + (end - start) * (p + 1) / n;
        seq.labels.push_back({a, b, parts[static_cast<std::size_t>(p)], r.symbol, r.line});
        names += (p ? " " : "") + inventory.Name(parts[static_cast<std::size_t>(p)]);
      }
      seq.warnings.push_back("labels '" + source + "'" + Location(r) + ": symbol '" + r.symbol +
                             "' read as the sequence " + names + ", splitting its interval evenly");
      continue;
    }
    const std::string what = "unknown phoneme symbol '" + r.symbol + "' (symbol set " + seq.symbol_set + ")";
    if (!options.lenient) FailAt(source, r, what);
    seq.warnings.push_back("labels '" + source + "'" + Location(r) + ": " + what + ", mapped to silence");
    seq.labels.push_back({start, end, inventory.silence(), r.symbol, r.line});
  }
  return seq;
}

LabelSequence ReadLabelFile(const std::string& path, const PhonemeInventory& inventory,
                            const LabelReadOptions& options) {
  return ParseLabels(ReadFileBytes(path, "labels"), path, inventory, options);
}

std::string FormatPlainLabels(const LabelSequence& labels, const PhonemeInventory& inventory) {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(6);
  for (const auto& l : labels.labels) {
    out << MicrosToSeconds(l.start) << ' ' << MicrosToSeconds(l.end) << ' ' << inventory.Name(l.phone)
        << '\n';
  }
  return out.str();
}

}  // namespace speechmesh
