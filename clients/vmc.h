// The VMC bridge (`speechmesh vmc`): a stream's frames from the daemon (or a proxy) as blendshape weights
// for avatar apps that speak the VMC protocol (OSC over UDP: VSeeFace, VNyan, Warudo, ...). For every
// frame it back-projects the five lip landmarks (a blendshape model: its weights), turns them into the
// chosen channels' weights (core/face/mouth_channels.h: VRM's A I U E O, ARKit's names, or Meta's 15
// visemes, which also read the frame's `phone` and `closure`) and sends one OSC bundle to host:port:
// `/VMC/Ext/Blend/Val <name> <float>` per channel, then `/VMC/Ext/Blend/Apply`. UDP: a receiver that is
// not there loses the frames, which is harmless (counted in send_errors when the host reports it).
//
// It runs beside the daemon, in its own process (or thread), off every real-time path.
// Not thread-safe with itself; it opens its own sockets.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "clients/clients.h"
#include "core/face/mouth_channels.h"

namespace speechmesh::clients {

struct VmcOptions {
  std::string endpoint = "tcp://127.0.0.1:5570";  // the daemon's PUB
  std::string control = "tcp://127.0.0.1:5572";   // for the model
  std::string stream;                             // required
  std::string host = "127.0.0.1";
  int port = 39539;  // VMC's default receiving port
  // The set sent; none: the model's own kind (DefaultAvatarChannels: a blendshape model's ARKit weights, a
  // mesh or landmark model's VRM visemes).
  std::optional<ChannelSet> channels;
  MouthScale scale;
  Security security;
  std::int64_t count = 0;  // frames, then stop; 0 = until timeout_s / idle_timeout_s (0 = never)
  double timeout_s = 0.0;
  double idle_timeout_s = 0.0;
  bool quiet = false;
  std::function<void()> on_subscribed;
  const std::atomic<bool>* stop = nullptr;  // set: RunVmc returns
};

struct VmcResult {
  std::int64_t frames = 0;       // frames received
  std::int64_t bundles = 0;      // bundles sent
  std::int64_t send_errors = 0;  // bundles the system refused to send
};

// Throws speechmesh::Error naming what is wrong (no model, a model without lip landmarks, a bad host).
VmcResult RunVmc(const VmcOptions& options);

}  // namespace speechmesh::clients
