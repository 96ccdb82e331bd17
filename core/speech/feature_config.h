// The feature configuration's keys, declared once with their default, range and meaning. The TOML
// loader, `--set key=value`, `--print-config` and the documentation in config/features.toml all come from
// this one table: an unknown key or an out-of-range value is rejected at load, naming the key.
//
// Pure functions over text handed in; thread-safe.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/base/config_schema.h"
#include "core/speech/features.h"

namespace speechmesh {

// Every key of FeatureConfig.
const std::vector<ConfigKey>& FeatureConfigKeys();
const ConfigSchema<FeatureConfig>& FeatureConfigSchema();

// Applies the TOML document `text` onto `config`. `source` names it in errors. Keys outside the schema
// (in the sections it owns: mfcc, context, spv, features) are errors; other top-level tables are ignored so
// that one file can configure several programs.
void ApplyFeatureToml(std::string_view text, const std::string& source, FeatureConfig* config);
// Applies one "section.key=value" assignment (from --set).
void ApplyFeatureSetting(std::string_view assignment, FeatureConfig* config);
// The effective configuration as TOML, each key with its documentation and range.
std::string FeatureConfigToToml(const FeatureConfig& config);

}  // namespace speechmesh
