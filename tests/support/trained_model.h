// A small model trained on an 8-sentence demo corpus (s008 held out), for the tests that need a real
// trained model: synthesis, streaming and the daemon.
//
// CTest runs every test in a process of its own, and training (with the corpus's synthesis) is most of a
// short test's time, many times over under the sanitizers. So the corpus and the model are made once per
// test program and kept on disk (build/test-cache/<program>-<size>-<mtime>/): the first of the program's
// tests makes them under a file lock, the others wait for it and load them. The key is the program file
// itself: a rebuilt program (new code) makes its own, and the older ones of that program are removed.
#pragma once

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "core/face/corpus.h"
#include "core/model/face_model.h"
#include "core/model/model_io.h"
#include "demo/corpus_synth.h"
#include "platform/thread_pool.h"
#include "tests/support/test_util.h"

namespace speechmesh::test {

struct TrainedModel {
  TempDir dir;  // this process's own: tests write their outputs here, never into the shared cache
  std::string corpus;
  FaceModel model;
  std::string model_path;
  TrainedModel() {
    namespace fs = std::filesystem;
    const fs::path exe = fs::read_symlink("/proc/self/exe");
    struct stat st {};
    if (::stat(exe.c_str(), &st) != 0) throw std::runtime_error("trained model: cannot stat " + exe.string());
    const std::string program = exe.filename().string();
    const fs::path root = fs::path(SPEECHMESH_BINARY_DIR) / "test-cache";
    const fs::path cache =
        root /
        (program + "-" + std::to_string(st.st_size) + "-" +
         std::to_string(static_cast<long long>(st.st_mtim.tv_sec) * 1000000000LL + st.st_mtim.tv_nsec));
    fs::create_directories(root);
    const std::string lock_path = (root / (program + ".lock")).string();
    const int lock = ::open(lock_path.c_str(), O_CREAT | O_RDWR | O_CLOEXEC, 0644);
    if (lock < 0 || ::flock(lock, LOCK_EX) != 0)
      throw std::runtime_error("trained model: cannot lock " + lock_path);
    try {
      if (!fs::exists(cache / "done")) {
        for (const auto& e :
             fs::directory_iterator(root)) {  // this program's older caches, and a partial one
          const std::string name = e.path().filename().string();
          if (e.is_directory() && name.rfind(program + "-", 0) == 0) fs::remove_all(e.path());
        }
        DemoCorpusOptions o;
        o.out = (cache / "corpus").string();
        o.sentences = 8;
        SynthesizeDemoCorpus(o, {});
        TrainOptions t;
        t.forest.n_trees = 20;
        t.exclude = {"s008"};
        const FaceModel trained =
            TrainFaceModel(Corpus::Open(o.out), DefaultInventory(), t, {}, ThreadPoolFor(2));
        SaveModel((cache / "model.smm").string(), trained);
        WriteText((cache / "done").string(), "");
      }
    } catch (...) {
      ::flock(lock, LOCK_UN);
      ::close(lock);
      throw;
    }
    ::flock(lock, LOCK_UN);
    ::close(lock);
    corpus = (cache / "corpus").string();
    model_path = (cache / "model.smm").string();
    model = LoadModel(model_path);
  }
};

inline TrainedModel& SharedTrainedModel() {
  static TrainedModel t;
  return t;
}

// A live-budget model (`train --latency live` at its defaults) of the shared corpus, 20 trees, s008 held
// out: saved at `path` and returned as read back from it.
inline FaceModel TrainLiveBudgetModel(const std::string& path) {
  TrainOptions o;
  o.forest.n_trees = 20;
  o.exclude = {"s008"};
  ApplyLiveBudget({}, &o);
  SaveModel(path, TrainFaceModel(Corpus::Open(SharedTrainedModel().corpus), DefaultInventory(), o, {},
                                 ThreadPoolFor(2)));
  return LoadModel(path);
}

}  // namespace speechmesh::test
