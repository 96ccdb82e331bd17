// Fuzz target: audio input through the file reader (libsndfile's WAV, FLAC, OGG ... and resampling),
// handed the bytes as an in-memory file.
#include <sys/mman.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <string>

#include "core/base/error.h"
#include "core/speech/audio.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const int fd = memfd_create("fuzz-audio", 0);
  if (fd < 0) return 0;
  std::size_t done = 0;
  while (done < size) {
    const ssize_t n = write(fd, data + done, size - done);
    if (n <= 0) break;
    done += static_cast<std::size_t>(n);
  }
  try {
    speechmesh::AudioReadOptions o;
    o.min_samples = 0;
    speechmesh::ReadAudioFile("/proc/self/fd/" + std::to_string(fd), o);
  } catch (const speechmesh::Error&) {
  }
  close(fd);
  return 0;
}
