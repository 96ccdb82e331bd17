#include "importers/channel_take.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "core/base/error.h"
#include "core/base/text.h"
#include "core/face/corpus.h"
#include "core/face/mesh.h"
#include "core/speech/audio.h"
#include "core/speech/labels.h"
#include "importers/take.h"

namespace speechmesh {
namespace fs = std::filesystem;

std::vector<std::string> ReadChannelNames(const std::string& path) {
  const std::string bytes = ReadFileBytes(path, "channel names");
  std::vector<std::string> names;
  if (fs::path(path).extension() == ".npy") {
    names = ParseNpyStrings(bytes, path);
  } else {
    std::istringstream in(bytes);
    std::string line;
    bool first = true;
    while (std::getline(in, line)) {
      while (!line.empty() && std::isspace(static_cast<unsigned char>(line.back()))) line.pop_back();
      std::size_t a = 0;
      while (a < line.size() && std::isspace(static_cast<unsigned char>(line[a]))) ++a;
      line = line.substr(a);
      const bool count = first && !line.empty() && std::all_of(line.begin(), line.end(), [](unsigned char c) {
                           return std::isdigit(c);
                         });
      first = false;
      if (count || line.empty()) continue;
      names.push_back(line);
    }
  }
  if (names.empty()) throw Error("channel names '" + path + "': none found");
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i].empty())
      throw Error("channel names '" + path + "': name " + std::to_string(i) + " is empty");
    for (std::size_t j = 0; j < i; ++j) {
      if (names[j] == names[i])
        throw Error("channel names '" + path + "': '" + names[i] + "' is listed twice");
    }
  }
  return names;
}

ChannelImportResult ImportChannelTake(const ChannelImportOptions& o, const PhonemeInventory& inventory) {
  const std::vector<std::string> names = ReadChannelNames(o.names);
  const NpyArray a = ReadNpy(o.frames);
  if (a.shape.size() != 2 || a.shape[1] != static_cast<std::int64_t>(names.size())) {
    std::string shape;
    for (std::size_t i = 0; i < a.shape.size(); ++i) shape += (i ? ", " : "") + std::to_string(a.shape[i]);
    throw Error("frames '" + o.frames + "': shape (" + shape + "), but '" + o.names + "' names " +
                std::to_string(names.size()) + " channels: (frames, " + std::to_string(names.size()) +
                ") expected");
  }
  FeatureMatrix w(a.shape[0], a.shape[1]);
  for (Eigen::Index r = 0; r < w.rows(); ++r) {
    for (Eigen::Index c = 0; c < w.cols(); ++c) {
      const float v = a.data[static_cast<std::size_t>(r * w.cols() + c)];
      if (!std::isfinite(v))
        throw Error("frames '" + o.frames + "': frame " + std::to_string(r) + ", channel '" +
                    names[static_cast<std::size_t>(c)] + "' is not a finite number");
      w(r, c) = v;
    }
  }
  const Take take = ReadTake({o.audio, o.labels, o.label_format, o.symbol_set, o.lenient}, inventory);
  const Audio& audio = take.audio;
  const LabelSequence& labels = take.labels;
  std::error_code ec;
  if (!fs::exists(fs::path(o.corpus) / kManifestName, ec)) {
    CorpusManifest m;
    m.name = fs::path(o.corpus).filename().string();
    m.kind = CorpusKind::kChannels;
    m.mesh_fps = o.fps;
    m.audio_rate = o.audio_rate;
    m.units = "weights";
    m.lip_open = o.lip_open;
    m.lip_close = o.lip_close;
    m.channels = names;
    m.info["source"] = "speechmesh corpus import --channels";
    CorpusWriter::Channels(o.corpus, m);
  }
  CorpusWriter writer = CorpusWriter::Append(o.corpus);
  if (!writer.manifest().is_channels())
    throw Error("corpus import: '" + o.corpus + "' is a mesh corpus: its takes are meshes, not --channels");
  if (writer.manifest().channels != names) {
    throw Error("corpus import: '" + o.names + "' names other channels (or another order) than corpus '" +
                o.corpus + "'");
  }
  ChannelImportResult r;
  r.name = o.name.empty() ? fs::path(o.frames).stem().string() : o.name;
  r.frames = static_cast<int>(w.rows());
  r.channels = static_cast<int>(w.cols());
  r.labelled = !o.labels.empty();
  SentenceTiming timing;
  timing.fps = o.fps;
  timing.labelled = r.labelled;
  writer.AddSentence(r.name, audio.samples, audio.sample_rate, labels, inventory, ChannelFramesAsPoints(w),
                     "", "", o.voice, timing);
  return r;
}

}  // namespace speechmesh
