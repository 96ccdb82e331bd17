// Starting a private speechmeshd from a program (the tests, the daemon benchmark): a free loopback port
// for each endpoint, the binary as a child process (its output to a log file if given), and waiting
// until its control endpoint answers.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "clients/clients.h"

extern char** environ;

namespace speechmesh::clients {

// A TCP port on 127.0.0.1 that was free a moment ago.
inline int FreeLoopbackPort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  const int port = ntohs(a.sin_port);
  ::close(fd);
  return port;
}

// Starts args[0] with `args`, in this process's environment; stdout and stderr appended to `log` unless
// it is empty. Returns the child's pid; throws std::runtime_error naming the program if it cannot start.
inline pid_t SpawnProcess(std::vector<std::string> args, const std::string& log = "") {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (!log.empty()) {
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
  }
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = -1;
  const int e = posix_spawn(&pid, args[0].c_str(), &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (e != 0) throw std::runtime_error("cannot start '" + args[0] + "': " + std::strerror(e));
  return pid;
}

// Until `control` answers a status request (true), `pid` exits (false; the child is left to be reaped by
// the caller), or `attempts` tries of 0.2 s fail.
inline bool WaitForControl(const std::string& control, pid_t pid, int attempts = 100) {
  for (int i = 0; i < attempts; ++i) {
    siginfo_t info{};
    if (::waitid(P_PID, static_cast<id_t>(pid), &info, WEXITED | WNOHANG | WNOWAIT) == 0 &&
        info.si_pid == pid)
      return false;
    try {
      Request(control, protocol::EncodeStatusRequest(), 0.2);
      return true;
    } catch (const std::exception&) {
    }
  }
  return false;
}

}  // namespace speechmesh::clients
