// Helpers shared by the tests: paths of the real data in ../shared/data, the default configuration,
// temporary directories.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/base/error.h"
#include "core/speech/phonemes.h"

namespace speechmesh::test {

// The message of the speechmesh::Error that `f` throws, or "<no error>".
inline std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "<no error>";
}

inline std::string SharedData(const std::string& relative) {
  return (std::filesystem::path(SPEECHMESH_SHARED_DATA) / relative).string();
}

// Skips the current test when ../shared/data (or the file) is absent.
#define SPEECHMESH_REQUIRE_DATA(path)                                                        \
  do {                                                                                       \
    if (!std::filesystem::exists(path)) GTEST_SKIP() << "shared data not found: " << (path); \
  } while (0)

// Wall-clock limits in tests are multiplied by this: 1, or SPEECHMESH_TIME_SCALE (the sanitizer builds
// set it, their code runs several times slower).
inline double TimeScale() {
  const char* s = std::getenv("SPEECHMESH_TIME_SCALE");
  return s != nullptr && std::atof(s) > 0 ? std::atof(s) : 1.0;
}

inline const PhonemeInventory& DefaultInventory() {
  static const PhonemeInventory inv =
      PhonemeInventory::Load(std::string(SPEECHMESH_CONFIG_DIR) + "/phonemes.toml",
                             std::string(SPEECHMESH_CONFIG_DIR) + "/phone-maps");
  return inv;
}

inline PhoneId Ph(const char* name) { return *DefaultInventory().Find(name); }

class TempDir {
 public:
  TempDir() {
    std::random_device rd;
    path_ = std::filesystem::temp_directory_path() / ("speechmesh-test-" + std::to_string(rd()));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string operator/(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

inline void WriteText(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

// The `speechmesh` program, for the tests that run it. Those whose own program does not depend on it
// (daemon_test, fault_test: see tests/CMakeLists.txt) fail with this message where it was not built.
inline std::string CliBinary() {
  if (!std::filesystem::exists(SPEECHMESH_BINARY)) {
    throw std::runtime_error(std::string(SPEECHMESH_BINARY) +
                             " is not built: this test runs it (cmake --build <dir> --target speechmesh)");
  }
  return SPEECHMESH_BINARY;
}

// A shell command's exit status and its stdout and stderr together.
struct CmdResult {
  int status = -1;
  std::string out;
};

// `speechmesh corpus import-video` of each (video, sentence name) into `corpus`, in order: the first
// failure's result, or the last success's.
inline CmdResult ImportVideos(const std::string& corpus,
                              const std::vector<std::pair<std::string, std::string>>& videos);

inline std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline CmdResult RunCommand(const std::string& command) {
  CmdResult r;
  FILE* p = popen((command + " 2>&1").c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p) != nullptr) r.out += buf;
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

inline CmdResult ImportVideos(const std::string& corpus,
                              const std::vector<std::pair<std::string, std::string>>& videos) {
  CmdResult r;
  for (const auto& [video, name] : videos) {
    r = RunCommand(CliBinary() + " corpus import-video --corpus " + corpus + " --video " + video +
                   " --name " + name);
    if (r.status != 0) break;
  }
  return r;
}

}  // namespace speechmesh::test
