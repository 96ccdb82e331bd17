#include "core/base/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "core/base/error.h"

namespace speechmesh {
namespace {

std::string TempNameFor(const std::string& path) { return path + ".tmp." + std::to_string(::getpid()); }

void FsyncPath(const std::string& path) {
  int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

void ReplaceFileAtomically(const std::string& path, const std::function<void(const std::string&)>& write) {
  const std::string tmp = TempNameFor(path);
  try {
    write(tmp);
  } catch (...) {
    std::remove(tmp.c_str());
    throw;
  }
  FsyncPath(tmp);
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    std::remove(tmp.c_str());
    throw Error("cannot write '" + path + "': rename failed: " + std::strerror(err));
  }
}

void WriteFileAtomically(const std::string& path, std::string_view content) {
  ReplaceFileAtomically(path, [&](const std::string& tmp) {
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (f == nullptr) {
      throw Error("cannot write '" + path + "': " + std::strerror(errno));
    }
    const std::size_t written = std::fwrite(content.data(), 1, content.size(), f);
    const bool flushed = std::fflush(f) == 0;
    const int err = errno;
    const bool closed = std::fclose(f) == 0;
    if (written != content.size() || !flushed || !closed) {
      throw Error("cannot write '" + path + "': " + std::strerror(err != 0 ? err : EIO));
    }
  });
}

}  // namespace speechmesh
