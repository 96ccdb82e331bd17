#include "exporters/labels.h"

#include <cstdio>
#include <nlohmann/json.hpp>

#include "core/base/atomic_file.h"

namespace speechmesh {
namespace {

std::string Seconds(Micros t) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.6f", static_cast<double>(t) / 1e6);
  return buf;
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  if (s.size() < suffix.size()) return false;
  for (std::size_t i = 0; i < suffix.size(); ++i) {
    const char a =
        static_cast<char>(std::tolower(static_cast<unsigned char>(s[s.size() - suffix.size() + i])));
    if (a != std::tolower(static_cast<unsigned char>(suffix[i]))) return false;
  }
  return true;
}

}  // namespace

std::string FormatHtkLabels(const LabelSequence& labels, const PhonemeInventory& inventory) {
  std::string out;
  for (const PhoneLabel& l : labels.labels) {
    out += std::to_string(l.start * 10) + " " + std::to_string(l.end * 10) + " " + inventory.Name(l.phone) +
           "\n";
  }
  return out;
}

std::string FormatTextGrid(const LabelSequence& labels, const PhonemeInventory& inventory) {
  const std::string xmax = Seconds(labels.end_time());
  std::string o = "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\nxmin = 0\nxmax = " + xmax +
                  "\ntiers? <exists>\nsize = 1\nitem []:\n    item [1]:\n        class = \"IntervalTier\"\n"
                  "        name = \"phones\"\n        xmin = 0\n        xmax = " +
                  xmax + "\n        intervals: size = " + std::to_string(labels.labels.size()) + "\n";
  for (std::size_t i = 0; i < labels.labels.size(); ++i) {
    const PhoneLabel& l = labels.labels[i];
    o += "        intervals [" + std::to_string(i + 1) + "]:\n            xmin = " + Seconds(l.start) +
         "\n            xmax = " + Seconds(l.end) + "\n            text = \"" + inventory.Name(l.phone) +
         "\"\n";
  }
  return o;
}

std::string FormatJsonLabels(const LabelSequence& labels, const PhonemeInventory& inventory) {
  nlohmann::json phones = nlohmann::json::array();
  for (const PhoneLabel& l : labels.labels) {
    phones.push_back({{"b", static_cast<double>(l.start) / 1e6},
                      {"d", static_cast<double>(l.end - l.start) / 1e6},
                      {"t", inventory.Name(l.phone)}});
  }
  const double d = static_cast<double>(labels.end_time()) / 1e6;
  nlohmann::json word = {{"b", 0.0}, {"d", d}, {"t", "(phones)"}, {"w", std::move(phones)}};
  nlohmann::json doc = {{"b", 0.0}, {"d", d}, {"t", ""}, {"w", nlohmann::json::array({std::move(word)})}};
  return doc.dump() + "\n";
}

void WriteLabelFile(const std::string& path, const LabelSequence& labels, const PhonemeInventory& inventory) {
  std::string text;
  if (EndsWith(path, ".lab")) {
    text = FormatHtkLabels(labels, inventory);
  } else if (EndsWith(path, ".textgrid")) {
    text = FormatTextGrid(labels, inventory);
  } else if (EndsWith(path, ".json")) {
    text = FormatJsonLabels(labels, inventory);
  } else {
    text = FormatPlainLabels(labels, inventory);
  }
  WriteFileAtomically(path, text);
}

}  // namespace speechmesh
