// The corpus manifest (corpus.toml) and its landmarks: parsing, validation and writing back.
#include <toml++/toml.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "core/base/error.h"
#include "core/face/corpus.h"
#include "core/face/mouth_channels.h"

namespace speechmesh {
namespace {

std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\u%04x", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out + "\"";
}

std::string Num(double v) {
  std::ostringstream s;
  s.precision(12);
  s << v;
  std::string r = s.str();
  if (r.find_first_of(".eE") == std::string::npos) r += ".0";
  return r;
}

toml::table ParseTomlOrThrow(std::string_view text, const std::string& source, const std::string& what) {
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    std::ostringstream msg;
    msg << what << " '" << source << "', line " << e.source().begin.line << ": " << e.description();
    throw Error(msg.str());
  }
}

}  // namespace

std::optional<int> Landmarks::Find(const std::string& name) const {
  if (name == "upper_lip") return upper_lip;
  if (name == "lower_lip") return lower_lip;
  if (name == "mouth_left") return mouth_left;
  if (name == "mouth_right") return mouth_right;
  if (name == "chin") return chin;
  auto it = extra.find(name);
  if (it == extra.end()) return std::nullopt;
  return it->second;
}

Landmarks Landmarks::ParseToml(std::string_view text, const std::string& source) {
  const toml::table doc = ParseTomlOrThrow(text, source, "landmarks");
  const toml::table* t = doc.get_as<toml::table>("landmarks");
  if (t == nullptr) t = &doc;
  Landmarks l;
  for (const auto& [k, v] : *t) {
    const std::string key(k.str());
    const auto iv = v.value<std::int64_t>();
    if (!v.is_integer() || !iv)
      throw Error("landmarks '" + source + "': '" + key + "' must be a vertex index");
    const int idx = static_cast<int>(*iv);
    if (key == "upper_lip")
      l.upper_lip = idx;
    else if (key == "lower_lip")
      l.lower_lip = idx;
    else if (key == "mouth_left")
      l.mouth_left = idx;
    else if (key == "mouth_right")
      l.mouth_right = idx;
    else if (key == "chin")
      l.chin = idx;
    else
      l.extra[key] = idx;
  }
  return l;
}

std::string Landmarks::ToToml() const {
  std::string out =
      "upper_lip = " + std::to_string(upper_lip) + "\nlower_lip = " + std::to_string(lower_lip) +
      "\nmouth_left = " + std::to_string(mouth_left) + "\nmouth_right = " + std::to_string(mouth_right) +
      "\nchin = " + std::to_string(chin) + "\n";
  for (const auto& [k, v] : extra) out += k + " = " + std::to_string(v) + "\n";
  return out;
}

void Landmarks::Validate(int num_vertices, const std::string& where, bool lips_only) const {
  const std::pair<const char*, int> required[] = {{"upper_lip", upper_lip},
                                                  {"lower_lip", lower_lip},
                                                  {"mouth_left", mouth_left},
                                                  {"mouth_right", mouth_right},
                                                  {"chin", chin}};
  for (const auto& [name, v] : std::span(required, lips_only ? 2 : 5)) {
    if (v < 0) throw Error(where + ": landmark '" + name + "' is missing");
    if (v >= num_vertices) {
      throw Error(where + ": landmark '" + std::string(name) + "' = " + std::to_string(v) +
                  " is out of range for a mesh of " + std::to_string(num_vertices) + " vertices");
    }
  }
  for (const auto& [name, v] : extra) {
    if (v < 0 || v >= num_vertices) {
      throw Error(where + ": landmark '" + name + "' = " + std::to_string(v) +
                  " is out of range for a mesh of " + std::to_string(num_vertices) + " vertices");
    }
  }
  if (upper_lip == lower_lip)
    throw Error(where + ": landmarks 'upper_lip' and 'lower_lip' are the same vertex");
}

CorpusManifest CorpusManifest::Parse(std::string_view text, const std::string& source) {
  const toml::table t = ParseTomlOrThrow(text, source, "corpus manifest");
  const std::string where = "corpus manifest '" + source + "'";
  if (t["format"].value_or(std::string()) != "speechmesh-corpus") {
    throw Error(where + ": not a speechmesh corpus (format must be \"speechmesh-corpus\")");
  }
  const auto version = t["version"].value_or(std::int64_t{0});
  if (version != 1)
    throw Error(where + ": unsupported version " + std::to_string(version) + " (this build reads 1)");
  CorpusManifest m;
  m.name = t["name"].value_or(m.name);
  const std::string kind = t["kind"].value_or(std::string("mesh"));
  if (kind == "channels") {
    m.kind = CorpusKind::kChannels;
  } else if (kind != "mesh") {
    throw Error(where + ": 'kind' is '" + kind + "': mesh or channels");
  }
  m.mesh_fps = t["mesh_fps"].value_or(m.mesh_fps);
  if (!(m.mesh_fps > 0.0 && m.mesh_fps <= 1000.0)) throw Error(where + ": 'mesh_fps' must be in (0, 1000]");
  m.audio_rate = static_cast<int>(t["audio_rate"].value_or(std::int64_t{m.audio_rate}));
  if (m.audio_rate < 1000 || m.audio_rate > 384000)
    throw Error(where + ": 'audio_rate' must be in [1000, 384000]");
  m.topology = t["topology"].value_or(m.topology);
  m.units = t["units"].value_or(m.units);
  try {
    m.label_format = ParseLabelFormat(t["label_format"].value_or(std::string("plain")));
  } catch (const Error& e) {
    throw Error(where + ": " + e.what());
  }
  m.inventory = t["inventory"].value_or(m.inventory);
  m.symbol_set = t["symbol_set"].value_or(std::string());
  m.mouth_region = t["mouth_region"].value_or(std::string());
  m.neutral_frame = t["neutral_frame"].value_or(std::string());
  if (m.is_channels()) {
    m.lip_open = t["lip_open"].value_or(m.lip_open);
    m.lip_close = t["lip_close"].value_or(m.lip_close);
    const toml::array* names = t["channels"].as_array();
    if (names == nullptr || names->empty())
      throw Error(where + ": a channels corpus needs 'channels', the list of its weight names");
    std::vector<std::string> list;
    for (const auto& n : *names) {
      if (!n.is_string()) throw Error(where + ": 'channels' must hold names (strings)");
      list.push_back(*n.value<std::string>());
    }
    m.SetChannels(std::move(list), where);
  } else {
    const toml::table* lt = t["landmarks"].as_table();
    if (lt == nullptr) throw Error(where + ": the [landmarks] table is missing");
    std::ostringstream ls;
    ls << *lt;
    m.landmarks = Landmarks::ParseToml(ls.str(), source);
  }
  if (const toml::table* info = t["info"].as_table()) {
    for (const auto& [k, v] : *info) m.info[std::string(k.str())] = v.value_or(std::string());
  }
  if (const toml::array* arr = t["sentence"].as_array()) {
    for (const auto& node : *arr) {
      const toml::table* st = node.as_table();
      if (st == nullptr) throw Error(where + ": [[sentence]] entries must be tables");
      SentenceEntry e;
      e.name = (*st)["name"].value_or(std::string());
      e.audio = (*st)["audio"].value_or(std::string());
      e.labels = (*st)["labels"].value_or(std::string());
      e.frames = (*st)["frames"].value_or(std::string());
      e.tracks = (*st)["tracks"].value_or(std::string());
      e.text = (*st)["text"].value_or(std::string());
      e.voice = (*st)["voice"].value_or(std::string());
      e.fps = (*st)["fps"].value_or(0.0);
      e.times = (*st)["times"].value_or(std::string());
      if (e.name.empty()) throw Error(where + ": a sentence has no name");
      if (!(e.fps >= 0.0 && e.fps <= 1000.0))
        throw Error(where + ": sentence '" + e.name + "': 'fps' must be in (0, 1000]");
      if (const toml::table* tr = (*st)["tracking"].as_table()) {
        for (const auto& [k, v] : *tr) {
          const auto num = v.value<double>();
          if (!num)
            throw Error(where + ": sentence '" + e.name + "': tracking." + std::string(k.str()) +
                        " must be a number");
          e.tracking[std::string(k.str())] = *num;
        }
      }
      for (const auto& other : m.sentences) {
        if (other.name == e.name) throw Error(where + ": sentence '" + e.name + "' is listed twice");
      }
      m.sentences.push_back(std::move(e));
    }
  }
  return m;
}

std::string CorpusManifest::ToToml() const {
  std::string o = "# speechmesh corpus manifest (docs/corpus-format.md)\n";
  o += "format = \"speechmesh-corpus\"\nversion = 1\n";
  o += "name = " + Quote(name) + "\n";
  if (is_channels()) o += "kind = \"channels\"\n";
  o += "mesh_fps = " + Num(mesh_fps) + "\n";
  o += "audio_rate = " + std::to_string(audio_rate) + "\n";
  if (!is_channels()) o += "topology = " + Quote(topology) + "\n";
  o += "units = " + Quote(units) + "\n";
  o += "label_format = " + Quote(std::string(LabelFormatName(label_format))) + "\n";
  o += "inventory = " + Quote(inventory) + "\n";
  if (!symbol_set.empty()) o += "symbol_set = " + Quote(symbol_set) + "\n";
  if (!mouth_region.empty()) o += "mouth_region = " + Quote(mouth_region) + "\n";
  if (!neutral_frame.empty()) o += "neutral_frame = " + Quote(neutral_frame) + "\n";
  if (is_channels()) {
    o += "lip_open = " + Quote(lip_open) + "\nlip_close = " + Quote(lip_close) + "\nchannels = [";
    for (std::size_t i = 0; i < channels.size(); ++i) o += (i ? ", " : "") + Quote(channels[i]);
    o += "]\n";
  } else {
    o += "\n[landmarks]\n" + landmarks.ToToml();
  }
  if (!info.empty()) {
    o += "\n[info]\n";
    for (const auto& [k, v] : info) o += k + " = " + Quote(v) + "\n";
  }
  for (const auto& s : sentences) {
    o += "\n[[sentence]]\nname = " + Quote(s.name) + "\naudio = " + Quote(s.audio) +
         (s.labels.empty() ? std::string() : "\nlabels = " + Quote(s.labels)) +
         "\nframes = " + Quote(s.frames) + "\n";
    if (!s.tracks.empty()) o += "tracks = " + Quote(s.tracks) + "\n";
    if (!s.text.empty()) o += "text = " + Quote(s.text) + "\n";
    if (!s.voice.empty()) o += "voice = " + Quote(s.voice) + "\n";
    if (s.fps > 0.0) o += "fps = " + Num(s.fps) + "\n";
    if (!s.times.empty()) o += "times = " + Quote(s.times) + "\n";
    if (!s.tracking.empty()) {
      o += "[sentence.tracking]\n";
      for (const auto& [k, v] : s.tracking) o += k + " = " + Num(v) + "\n";
    }
  }
  return o;
}

void CorpusManifest::SetChannels(std::vector<std::string> names, const std::string& where) {
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i].empty()) throw Error(where + ": channel " + std::to_string(i) + " has no name");
    for (std::size_t j = 0; j < i; ++j) {
      if (names[j] == names[i]) throw Error(where + ": channel '" + names[i] + "' is listed twice");
    }
  }
  const auto index = [&](const std::string& n, const char* key) {
    const auto it = std::find(names.begin(), names.end(), n);
    if (it == names.end()) {
      throw Error(where + ": the lip channel " + key + " = '" + n +
                  "' is not among the channels (the closure rule needs it)");
    }
    return static_cast<int>(it - names.begin());
  };
  kind = CorpusKind::kChannels;
  landmarks = Landmarks{};
  landmarks.upper_lip = index(lip_open, "lip_open");
  landmarks.lower_lip = index(lip_close, "lip_close");
  if (landmarks.upper_lip == landmarks.lower_lip)
    throw Error(where + ": lip_open and lip_close are the same channel");
  channels = std::move(names);
}

}  // namespace speechmesh
