#include "platform/config_paths.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>

namespace speechmesh {

std::string ConfigDir() {
  namespace fs = std::filesystem;
  if (const char* env = std::getenv("SPEECHMESH_CONFIG_DIR"); env != nullptr && *env != '\0') return env;
  std::error_code ec;
  if (fs::is_directory(SPEECHMESH_SOURCE_CONFIG_DIR, ec)) return SPEECHMESH_SOURCE_CONFIG_DIR;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path installed = exe.parent_path().parent_path() / "share" / "speechmesh" / "config";
    if (fs::is_directory(installed, ec)) return installed.string();
  }
  return SPEECHMESH_SOURCE_CONFIG_DIR;
}

std::string DefaultInventoryPath() { return (std::filesystem::path(ConfigDir()) / "phonemes.toml").string(); }

std::string SymbolMapDir(const std::string& inventory_path) {
  return (std::filesystem::path(inventory_path).parent_path() / "phone-maps").string();
}

PhonemeInventory LoadInventory(const std::string& path) {
  const std::string p = path.empty() ? DefaultInventoryPath() : path;
  return PhonemeInventory::Load(p, SymbolMapDir(p));
}

}  // namespace speechmesh
