// Errors raised by speechmesh at its edges (files, configuration, command line).
//
// Every message names the input it is about and what was wrong with it, e.g.
//   "labels 'a.lab', line 7: unknown phoneme symbol 'qx'".
// Hot paths (per-sample, per-frame) never throw: they return status codes instead.
#pragma once

#include <stdexcept>
#include <string>

namespace speechmesh {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace speechmesh
