// The daemon's helper processes (the microphone's capture helper, the voice's playback helper): started
// with posix_spawn, with the signal mask the daemon blocks for sigtimedwait cleared and every signal
// disposition reset, and killed outright (a helper may be stuck inside PortAudio: no polite request).
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace speechmesh::daemon {

// The running executable (/proc/self/exe), so a helper is the same speechmeshd as its parent.
std::string SelfExecutable();

// Starts argv[0] (a path) with its stdin read from `stdin_fd` and its stdout written to `stdout_fd`
// (-1: /dev/null); the descriptors stay open in the parent. Returns "" and sets *pid, or the reason.
std::string SpawnChild(const std::vector<std::string>& argv, int stdin_fd, int stdout_fd, pid_t* pid);

// SIGKILLs and reaps `*pid` (if > 0), then sets it to -1.
void KillChild(pid_t* pid);

}  // namespace speechmesh::daemon
