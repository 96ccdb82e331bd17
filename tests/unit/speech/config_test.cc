#include <gtest/gtest.h>

#include "core/base/error.h"
#include "core/speech/feature_config.h"
#include "tests/support/test_util.h"

namespace speechmesh {
namespace {

using test::ErrorOf;
TEST(FeatureConfig, ShippedDefaultsFileIsTheSchemaWithItsDefaults) {
  const std::string path = std::string(SPEECHMESH_CONFIG_DIR) + "/features.toml";
  const std::string text = test::ReadText(path);
  FeatureConfig c;
  c.mfcc.hop_ms = 10;  // must be overwritten by the file
  c.spv.sigma = 1.0;
  ApplyFeatureToml(text, path, &c);
  EXPECT_EQ(FeatureConfigToToml(c), FeatureConfigToToml(FeatureConfig{}));
  // The file documents every key of the schema.
  for (const auto& k : FeatureConfigKeys()) {
    const std::string name = k.key.substr(k.key.find('.') + 1);
    EXPECT_NE(text.find("\n" + name + " = "), std::string::npos) << k.key;
  }
}

TEST(FeatureConfig, PrintedConfigRoundTrips) {
  FeatureConfig c;
  c.mfcc.num_filters = 40;
  c.mfcc.num_ceps = 20;
  c.context.future_ms = 40;
  c.spv.extra_ms = 200;
  c.set = FeatureSet::kP;
  FeatureConfig d;
  ApplyFeatureToml(FeatureConfigToToml(c), "printed", &d);
  EXPECT_EQ(d.mfcc.num_filters, 40);
  EXPECT_EQ(d.mfcc.num_ceps, 20);
  EXPECT_EQ(d.context.future_ms, 40.0);
  EXPECT_EQ(d.spv.extra_ms, 200.0);
  EXPECT_EQ(d.set, FeatureSet::kP);
}

TEST(FeatureConfig, ErrorsNameTheKey) {
  FeatureConfig c;
  EXPECT_NE(ErrorOf([&] {
              ApplyFeatureToml("[mfcc]\nhop_sm = 10\n", "a.toml", &c);
            }).find("unknown key 'mfcc.hop_sm'"),
            std::string::npos);
  std::string err = ErrorOf([&] { ApplyFeatureToml("[mfcc]\n\nnum_filters = 0\n", "a.toml", &c); });
  EXPECT_NE(err.find("a.toml', line 3: 'mfcc.num_filters' = 0 is out of range [1, 512]"), std::string::npos)
      << err;
  err = ErrorOf([&] { ApplyFeatureToml("[spv]\nsigma = \"wide\"\n", "a.toml", &c); });
  EXPECT_NE(err.find("'spv.sigma' must be a number"), std::string::npos) << err;
  err = ErrorOf([&] { ApplyFeatureToml("[mfcc\n", "a.toml", &c); });
  EXPECT_NE(err.find("a.toml', line 1"), std::string::npos) << err;
  err = ErrorOf([&] { ApplyFeatureToml("[mfcc]\nnum_ceps = 13.5\n", "a.toml", &c); });
  EXPECT_NE(err.find("must be an integer"), std::string::npos) << err;
  err = ErrorOf([&] { ApplyFeatureToml("[features]\nset = \"q\"\n", "a.toml", &c); });
  EXPECT_NE(err.find("'features.set' = 'q' is not one of x, c, p, s"), std::string::npos) << err;
  // Valid keys whose combination is invalid: named by the validator.
  err = ErrorOf([&] { ApplyFeatureToml("[mfcc]\nfft_size = 256\n", "a.toml", &c); });
  EXPECT_NE(err.find("mfcc.fft_size"), std::string::npos) << err;
  // Tables of other programs are left alone.
  EXPECT_NO_THROW(ApplyFeatureToml("[daemon]\nanything = 1\n", "a.toml", &c));
}

TEST(FeatureConfig, SetOverridesOneKey) {
  FeatureConfig c;
  ApplyFeatureSetting("context.future_ms=0", &c);
  EXPECT_EQ(c.context.future_ms, 0.0);
  ApplyFeatureSetting("features.set=c", &c);
  EXPECT_EQ(c.set, FeatureSet::kC);
  EXPECT_NE(ErrorOf([&] { ApplyFeatureSetting("context.future_ms", &c); }).find("expected key=value"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ApplyFeatureSetting("mfcc.hop_ms=fast", &c); }).find("is not a number"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ApplyFeatureSetting("nope.x=1", &c); }).find("unknown key 'nope.x'"),
            std::string::npos);
}

}  // namespace
}  // namespace speechmesh

namespace speechmesh {
namespace {

// Found by fuzzing: toml++ misbehaves on non-ASCII characters where it looks for whitespace, so
// configuration files are ASCII; the error names the line.
TEST(FeatureConfig, NonAsciiIsRefusedWithItsLine) {
  FeatureConfig c;
  EXPECT_NE(test::ErrorOf([&] {
              ApplyFeatureToml("[mfcc]\nhop_ms\xe2\x80\x83= 10\n", "x.toml", &c);
            }).find("line 2: a non-ASCII character"),
            std::string::npos);
  EXPECT_NE(test::ErrorOf([&] {
              ApplyFeatureToml("# ok\n[features]\nset = \"x\" # \xc3\xa9\n", "x.toml", &c);
            }).find("line 3"),
            std::string::npos);
  EXPECT_NO_THROW(ApplyFeatureToml("# plain\n[features]\nset = 'x'\n", "x.toml", &c));
}

}  // namespace
}  // namespace speechmesh
