// Where the default configuration files (phoneme inventory, symbol maps, feature defaults) are found.
#pragma once

#include <string>

#include "core/speech/phonemes.h"

namespace speechmesh {

// The configuration directory: $SPEECHMESH_CONFIG_DIR if set, else the source tree's config/ (a build
// tree works without installing), else <prefix>/share/speechmesh/config next to the executable.
std::string ConfigDir();
std::string DefaultInventoryPath();
std::string SymbolMapDir(const std::string& inventory_path);
// The default inventory with its symbol maps (or the one at `path`).
PhonemeInventory LoadInventory(const std::string& path = "");

}  // namespace speechmesh
