// The daemon's own VMC output ([vmc] enabled = true): one stream's frames to an avatar app as blendshape
// weights over OSC/UDP, as `speechmesh vmc` sends them (clients/vmc.h), from a thread of the daemon that
// subscribes to the daemon's own PUB endpoint on loopback. So it is off the inference threads by
// construction: they only publish, as for any subscriber, and a receiver that is not there costs them
// nothing. The weights use the model the daemon served when the output started.
//
// Threading: Start() starts the thread, Stop() stops and joins it (also on destruction). A failure (no
// model reply, a bad host) is logged and the thread ends; the daemon goes on serving.
#pragma once

#include <atomic>
#include <string>
#include <thread>

#include "daemon/config.h"

namespace speechmesh::daemon {

class VmcOutput {
 public:
  explicit VmcOutput(const DaemonConfig& config) : config_(config) {}
  ~VmcOutput() { Stop(); }
  VmcOutput(const VmcOutput&) = delete;
  VmcOutput& operator=(const VmcOutput&) = delete;

  void Start();
  void Stop();

 private:
  DaemonConfig config_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// A bound endpoint as a local client reaches it: tcp://*:P and tcp://0.0.0.0:P become tcp://127.0.0.1:P.
std::string LocalEndpoint(const std::string& bound);

}  // namespace speechmesh::daemon
