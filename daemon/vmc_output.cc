#include "daemon/vmc_output.h"

#include <spdlog/spdlog.h>

#include "clients/vmc.h"
#include "core/base/error.h"
#include "daemon/daemon.h"
#include "platform/thread_name.h"

namespace speechmesh::daemon {

std::string LocalEndpoint(const std::string& bound) {
  for (const char* any : {"tcp://*:", "tcp://0.0.0.0:"}) {
    const std::string prefix(any);
    if (bound.rfind(prefix, 0) == 0) return "tcp://127.0.0.1:" + bound.substr(prefix.size());
  }
  return bound;
}

void VmcOutput::Start() {
  if (thread_.joinable()) return;
  clients::VmcOptions o;
  o.endpoint = LocalEndpoint(config_.publish);
  o.control = LocalEndpoint(config_.control);
  o.stream = config_.vmc_stream;
  const std::size_t colon = config_.vmc_to.rfind(':');
  o.host = config_.vmc_to.substr(0, colon);
  o.port = std::stoi(config_.vmc_to.substr(colon + 1));
  if (config_.vmc_channels != "auto") o.channels = ParseChannelSet(config_.vmc_channels);
  o.quiet = true;
  o.stop = &stop_;
  if (!config_.curve_secret_key.empty()) o.security.server_key = CurvePublicKey(config_.curve_secret_key);
  stop_ = false;
  thread_ = std::thread([o] {
    NameThisThread("sm-vmc");
    spdlog::info("vmc: stream '{}' to {}:{} as {} weights", o.stream, o.host, o.port,
                 !o.channels ? "the model's own"
                             : (*o.channels == ChannelSet::kArkit
                                    ? "arkit"
                                    : (*o.channels == ChannelSet::kVrm ? "vrm" : "meta")));
    try {
      const clients::VmcResult r = clients::RunVmc(o);
      spdlog::info("vmc: stopped after {} frames, {} bundles sent, {} send errors", r.frames, r.bundles,
                   r.send_errors);
    } catch (const std::exception& e) {
      spdlog::error("vmc: {} (the VMC output is off; the daemon goes on)", e.what());
    }
  });
}

void VmcOutput::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

}  // namespace speechmesh::daemon
