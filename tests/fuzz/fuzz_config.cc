// Fuzz target: the TOML configuration readers (the daemon's and the features'), and --set assignments.
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/base/error.h"
#include "core/speech/feature_config.h"
#include "daemon/config.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  speechmesh::daemon::DaemonConfig d;
  try {
    speechmesh::daemon::DaemonConfigSchema().ApplyToml(text, "fuzz.toml", &d);
    speechmesh::daemon::CheckSecurity(d);
  } catch (const speechmesh::Error&) {
  }
  try {
    speechmesh::daemon::DaemonConfigSchema().ApplySetting(text, &d);
  } catch (const speechmesh::Error&) {
  }
  speechmesh::FeatureConfig f;
  try {
    speechmesh::ApplyFeatureToml(text, "fuzz.toml", &f);
  } catch (const speechmesh::Error&) {
  }
  return 0;
}
