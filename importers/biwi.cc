#include "importers/biwi.h"

#include <archive.h>
#include <archive_entry.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "core/base/error.h"
#include "core/face/corpus.h"
#include "platform/config_paths.h"

namespace speechmesh {
namespace fs = std::filesystem;
namespace {

// Reads every .vl member of a tar (any compression libarchive knows), in natural order of member names.
MeshSequence ReadVlTar(const std::string& path, int expected, const std::string& sentence) {
  archive* a = archive_read_new();
  archive_read_support_filter_all(a);
  archive_read_support_format_all(a);
  if (archive_read_open_filename(a, path.c_str(), 1 << 16) != ARCHIVE_OK) {
    const std::string why = archive_error_string(a) ? archive_error_string(a) : "unknown error";
    archive_read_free(a);
    throw Error("sentence '" + sentence + "', frames '" + path + "': cannot open the archive: " + why);
  }
  std::vector<std::pair<std::string, std::string>> members;
  archive_entry* entry = nullptr;
  int rc = ARCHIVE_OK;
  while ((rc = archive_read_next_header(a, &entry)) == ARCHIVE_OK) {
    const std::string name = archive_entry_pathname(entry);
    if (archive_entry_filetype(entry) != AE_IFREG || fs::path(name).extension() != ".vl") {
      archive_read_data_skip(a);
      continue;
    }
    std::string data;
    char buf[1 << 16];
    for (;;) {
      const la_ssize_t n = archive_read_data(a, buf, sizeof(buf));
      if (n < 0) {
        const std::string why = archive_error_string(a) ? archive_error_string(a) : "read error";
        archive_read_free(a);
        throw Error("sentence '" + sentence + "', frames '" + path + "', member '" + name + "': " + why);
      }
      if (n == 0) break;
      data.append(buf, static_cast<std::size_t>(n));
    }
    members.emplace_back(name, std::move(data));
  }
  const bool broken = rc != ARCHIVE_EOF;
  const std::string why = broken && archive_error_string(a) ? archive_error_string(a) : "";
  archive_read_free(a);
  if (broken) throw Error("sentence '" + sentence + "', frames '" + path + "': damaged archive: " + why);
  if (members.empty())
    throw Error("sentence '" + sentence + "', frames '" + path + "': no .vl frames in the archive");
  std::sort(members.begin(), members.end(),
            [](const auto& x, const auto& y) { return NaturalLess(x.first, y.first); });
  MeshSequence seq;
  seq.num_vertices = expected;
  seq.frames.resize(static_cast<Eigen::Index>(members.size()), 3 * expected);
  for (std::size_t f = 0; f < members.size(); ++f) {
    const std::string where = path + ":" + members[f].first;
    Vertices v;
    try {
      v = ParseVl(members[f].second, where);
    } catch (const Error& e) {
      throw Error("sentence '" + sentence + "': " + e.what());
    }
    if (v.rows() != expected) {
      throw Error("sentence '" + sentence + "', frame '" + where + "': " + std::to_string(v.rows()) +
                  " vertices, the template has " + std::to_string(expected) + " (not registered)");
    }
    for (Eigen::Index i = 0; i < v.size(); ++i) {
      if (!std::isfinite(v.data()[i])) {
        throw Error("sentence '" + sentence + "', frame '" + where + "': vertex " + std::to_string(i / 3) +
                    ": non-finite coordinate");
      }
    }
    std::memcpy(seq.frames.row(static_cast<Eigen::Index>(f)).data(), v.data(),
                sizeof(float) * static_cast<std::size_t>(v.size()));
  }
  return seq;
}

// Lip landmarks from the template and the mouth region: the corners are the region's extreme x on the
// front; the lip centres the region's vertices nearest the lip line on the midline, above and below it.
Landmarks EstimateLandmarks(const Mesh& t, const std::vector<int>& region) {
  if (region.empty())
    throw Error("Biwi import: without --landmarks a mouth region is needed to estimate them");
  const auto& V = t.vertices;
  float zmax = -1e30f;
  for (int i : region) zmax = std::max(zmax, V(i, 2));
  float zmin = 1e30f;
  for (int i : region) zmin = std::min(zmin, V(i, 2));
  const float front = zmax - 0.35f * (zmax - zmin);
  Landmarks l;
  for (int i : region) {
    if (V(i, 2) < front) continue;
    if (l.mouth_left < 0 || V(i, 0) < V(l.mouth_left, 0)) l.mouth_left = i;
    if (l.mouth_right < 0 || V(i, 0) > V(l.mouth_right, 0)) l.mouth_right = i;
  }
  const float cx = 0.5f * (V(l.mouth_left, 0) + V(l.mouth_right, 0));
  const float cy = 0.5f * (V(l.mouth_left, 1) + V(l.mouth_right, 1));
  const float w = V(l.mouth_right, 0) - V(l.mouth_left, 0);
  for (int i : region) {
    if (std::abs(V(i, 0) - cx) > 0.06f * w || V(i, 2) < front) continue;
    const float dy = V(i, 1) - cy;
    if (dy >= 0 && (l.upper_lip < 0 || dy < V(l.upper_lip, 1) - cy)) l.upper_lip = i;
    if (dy < 0 && (l.lower_lip < 0 || dy > V(l.lower_lip, 1) - cy)) l.lower_lip = i;
  }
  for (Eigen::Index i = 0; i < V.rows(); ++i) {
    if (std::abs(V(i, 0) - cx) > 0.1f * w) continue;
    if (l.chin < 0 || V(i, 1) < V(l.chin, 1)) l.chin = static_cast<int>(i);
  }
  if (l.upper_lip < 0 || l.lower_lip < 0)
    throw Error("Biwi import: could not estimate the lip landmarks; give --landmarks");
  return l;
}

std::string FindLabels(const std::string& dir, const std::string& stem) {
  for (const char* ext : {".lab", ".TextGrid", ".textgrid", ".txt", ".json"}) {
    const fs::path p = fs::path(dir) / (stem + ext);
    std::error_code ec;
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  return "";
}

}  // namespace

BiwiImportResult ImportBiwi(const BiwiImportOptions& o,
                            const std::function<void(const std::string&)>& progress) {
  BiwiImportResult res;
  std::error_code ec;
  if (!fs::is_directory(o.root, ec)) throw Error("Biwi import: root '" + o.root + "' is not a folder");
  if (o.subject.empty()) throw Error("Biwi import: --subject is required (F1..F8, M1..M6)");
  const std::string template_path = (fs::path(o.root) / "rigid_scans" / (o.subject + ".obj")).string();
  const Mesh tmpl = ReadMesh(template_path);
  const int n = tmpl.num_vertices();
  std::vector<int> region;
  if (!o.mouth_region.empty())
    region = ParseIndexList(ReadFileBytes(o.mouth_region, "mouth region"), o.mouth_region);
  for (int v : region) {
    if (v < 0 || v >= n) {
      throw Error("mouth region '" + o.mouth_region + "': vertex " + std::to_string(v) +
                  " is out of range for the " + std::to_string(n) + "-vertex template '" + template_path +
                  "'");
    }
  }
  Landmarks lm;
  if (!o.landmarks.empty()) {
    lm = Landmarks::ParseToml(ReadFileBytes(o.landmarks, "landmarks"), o.landmarks);
  } else {
    lm = EstimateLandmarks(tmpl, region);
    res.warnings.push_back(
        "landmarks estimated from the template and the mouth region (give --landmarks to set them): " +
        lm.ToToml());
  }
  std::string labels_dir = o.labels_dir;
  if (labels_dir.empty()) {
    for (const char* d : {"phonemes", "labels"}) {
      if (fs::is_directory(fs::path(o.root) / d, ec)) labels_dir = (fs::path(o.root) / d).string();
    }
  }
  if (labels_dir.empty()) throw Error("Biwi import: no label folder (give --labels DIR)");
  std::vector<std::string> seqs = o.sequences;
  if (seqs.empty()) {
    char buf[16];  // room for any int: GCC checks the format against the type, not the loop's range
    for (int i = 1; i <= 40; ++i) {
      std::snprintf(buf, sizeof(buf), "%02d", i);
      if (o.neutral) seqs.push_back(buf);
      if (o.emotional) seqs.push_back(std::string("e") + buf);
    }
  }
  const PhonemeInventory inventory = LoadInventory();

  CorpusManifest m;
  m.name = "biwi-" + o.subject;
  m.mesh_fps = o.mesh_fps;
  m.audio_rate = o.audio_rate;
  m.units = "biwi";
  m.inventory = inventory.name();
  m.landmarks = lm;
  m.info["source"] = "Biwi 3D Audiovisual Corpus, subject " + o.subject;
  m.info["template"] = template_path;
  CorpusWriter writer(o.out, m, tmpl);
  if (!region.empty()) writer.SetMouthRegion(region);

  for (const std::string& seq : seqs) {
    const std::string name = o.subject + "_" + seq;
    const fs::path faces = fs::path(o.root) / "faces" / o.subject;
    std::string frames_path;
    for (const char* ext : {".tar", ".tar.gz", ".tgz", ".tar.bz2"}) {
      if (fs::is_regular_file(faces / (seq + ext), ec)) {
        frames_path = (faces / (seq + ext)).string();
        break;
      }
    }
    if (frames_path.empty() && fs::is_directory(faces / seq, ec)) frames_path = (faces / seq).string();
    const std::string audio_path = (fs::path(o.root) / "audio" / (name + "_cut.wav")).string();
    if (frames_path.empty() && o.sequences.empty()) {
      res.warnings.push_back("sequence " + name + ": no frames in " + faces.string() + ", skipped");
      continue;
    }
    try {
      if (frames_path.empty())
        throw Error("sentence '" + name + "': no frames ('" + (faces / seq).string() + ".tar')");
      const std::string labels_path = FindLabels(labels_dir, name);
      if (labels_path.empty())
        throw Error("sentence '" + name + "': no labels '" + name + ".*' in '" + labels_dir + "'");
      const MeshSequence mesh = fs::is_directory(frames_path, ec) ? ReadMeshFrames(frames_path, n, name)
                                                                  : ReadVlTar(frames_path, n, name);
      AudioReadOptions ao;
      ao.target_rate = 0;
      const Audio audio = ReadAudioFile(audio_path, ao);
      const LabelSequence labels = ReadLabelFile(labels_path, inventory);
      for (const auto& w : labels.warnings) res.warnings.push_back(w);
      writer.AddSentence(name, audio.samples, audio.sample_rate, labels, inventory, mesh, "", "", o.subject);
      ++res.imported;
      if (progress) {
        progress("corpus import-biwi: " + name + ": " + std::to_string(mesh.num_frames()) + " frames, " +
                 std::to_string(labels.labels.size()) + " labels");
      }
    } catch (const Error& e) {
      res.errors.push_back(e.what());
    }
  }
  return res;
}

}  // namespace speechmesh
