// Progress reporting on stderr: a bar on a terminal, a plain line every tenth of the work otherwise.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>

namespace speechmesh::cli {

class ProgressBar {
 public:
  explicit ProgressBar(std::string what)
      : what_(std::move(what)), tty_(::isatty(2) != 0), start_(std::chrono::steady_clock::now()) {}
  double elapsed() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  void Update(int done, int total) const {
    const double el = elapsed();
    const double rem = done > 0 ? el / done * (total - done) : 0.0;
    if (tty_) {
      const int width = 30, fill = total ? width * done / total : width;
      std::fprintf(stderr, "\r%s %4d/%d [%s%s] %.1f s elapsed, %.1f s remaining ", what_.c_str(), done, total,
                   std::string(static_cast<std::size_t>(fill), '=').c_str(),
                   std::string(static_cast<std::size_t>(width - fill), ' ').c_str(), el, rem);
      if (done == total) std::fprintf(stderr, "\n");
    } else if (done == total || done % std::max(1, total / 10) == 0) {
      std::fprintf(stderr, "%s %d/%d, %.1f s elapsed, %.1f s remaining\n", what_.c_str(), done, total, el,
                   rem);
    }
  }

 private:
  std::string what_;
  bool tty_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace speechmesh::cli
