// A name for the calling thread, as top -H, perf and /proc/<pid>/task/*/comm show it (at most 15
// characters: the kernel's limit; a longer name is cut).
#pragma once

#include <pthread.h>

#include <string>

namespace speechmesh {

inline void NameThisThread(const std::string& name) {
  (void)pthread_setname_np(pthread_self(), name.substr(0, 15).c_str());
}

}  // namespace speechmesh
