// A small model trained once per test binary on an 8-sentence demo corpus (s008 held out), for the tests
// that need a real trained model: synthesis, streaming and the daemon.
#pragma once

#include <string>

#include "core/face/corpus.h"
#include "core/model/face_model.h"
#include "core/model/model_io.h"
#include "demo/corpus_synth.h"
#include "platform/thread_pool.h"
#include "tests/test_util.h"

namespace speechmesh::test {

struct TrainedModel {
  TempDir dir;
  std::string corpus;
  FaceModel model;
  std::string model_path;
  TrainedModel() {
    DemoCorpusOptions o;
    o.out = dir / "corpus";
    o.sentences = 8;
    SynthesizeDemoCorpus(o, {});
    corpus = o.out;
    TrainOptions t;
    t.forest.n_trees = 20;
    t.exclude = {"s008"};
    model = TrainFaceModel(Corpus::Open(corpus), DefaultInventory(), t, {}, ThreadPoolFor(2));
    model_path = dir / "model.smm";
    SaveModel(model_path, model);
  }
};

inline TrainedModel& SharedTrainedModel() {
  static TrainedModel t;
  return t;
}

}  // namespace speechmesh::test
