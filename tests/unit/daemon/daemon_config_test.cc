// speechmeshd's configuration and its security rules.
#include <gtest/gtest.h>

#include "core/base/error.h"
#include "daemon/config.h"
#include "daemon/daemon.h"
#include "tests/support/test_util.h"

namespace speechmesh::daemon {
namespace {

using test::ErrorOf;

TEST(DaemonConfig, ShippedFileIsTheSchemaWithItsDefaults) {
  const std::string path = std::string(SPEECHMESH_CONFIG_DIR) + "/speechmeshd.toml";
  const std::string text = test::ReadText(path);
  DaemonConfig c;
  c.publish_hwm = 7;  // must be overwritten by the file
  c.source = "mic";
  DaemonConfigSchema().ApplyToml(text, path, &c);
  EXPECT_EQ(DaemonConfigSchema().ToToml(c), DaemonConfigSchema().ToToml(DaemonConfig{}));
  for (const auto& k : DaemonConfigSchema().keys()) {
    const std::string name = k.key.substr(k.key.find('.') + 1);
    EXPECT_NE(text.find("\n" + name + " = "), std::string::npos) << k.key;
  }
}

TEST(DaemonConfig, ChangedNamesExactlyTheKeysThatDiffer) {
  const auto& schema = DaemonConfigSchema();
  DaemonConfig a, b;
  EXPECT_TRUE(schema.Changed(a, b).empty());
  schema.ApplyToml(
      "[tts]\noutput_delay_ms = 100.0\n[daemon]\nlog_level = \"debug\"\n[stream]\npost = false\n", "changes",
      &b);
  // Declaration order: daemon, stream, ..., tts.
  EXPECT_EQ(schema.Changed(a, b),
            (std::vector<std::string>{"daemon.log_level", "stream.post", "tts.output_delay_ms"}));
  // The same value set again is no change.
  schema.ApplySetting("stream.post=true", &b);
  EXPECT_EQ(schema.Changed(a, b), (std::vector<std::string>{"daemon.log_level", "tts.output_delay_ms"}));
}

TEST(DaemonConfig, BadValuesNameTheKeyAndTheLine) {
  DaemonConfig c;
  EXPECT_NE(ErrorOf([&] {
              DaemonConfigSchema().ApplyToml("[stream]\nmax_label_wait_ms = 1e9\n", "x.toml", &c);
            }).find("line 2"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              DaemonConfigSchema().ApplyToml("[source]\ntype = \"radio\"\n", "x.toml", &c);
            }).find("'source.type' = 'radio' is not one of mic, file, network, tts"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              DaemonConfigSchema().ApplyToml("[publish]\nnope = 1\n", "x.toml", &c);
            }).find("unknown key 'publish.nope'"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              DaemonConfigSchema().ApplySetting("security.allow_insecure_remote=yes", &c);
            }).find("true or false"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf([&] { DaemonConfigSchema().ApplySetting("publish.endpoint=udp://x:1", &c); }).find("tcp://"),
      std::string::npos);
  EXPECT_EQ(c.source, "network");  // nothing applied by the failures
  DaemonConfigSchema().ApplySetting("stream.post=false", &c);
  EXPECT_FALSE(c.post);
}

TEST(DaemonConfig, LoopbackEndpoints) {
  for (const char* e : {"tcp://127.0.0.1:5570", "tcp://127.1.2.3:1", "tcp://localhost:5", "tcp://[::1]:5570",
                        "ipc:///tmp/x", "inproc://x"}) {
    EXPECT_TRUE(IsLoopbackEndpoint(e)) << e;
  }
  for (const char* e : {"tcp://0.0.0.0:5570", "tcp://*:5570", "tcp://192.168.1.4:5570", "tcp://eth0:5570",
                        "tcp://[::]:5570", "tcp://127.0.0.1.evil.com:5"}) {
    EXPECT_FALSE(IsLoopbackEndpoint(e)) << e;
  }
}

TEST(DaemonConfig, ARemoteBindNeedsCurveOrAnExplicitOptIn) {
  DaemonConfig c;
  c.ingest = "tcp://0.0.0.0:5571";
  EXPECT_NE(
      ErrorOf([&] { CheckSecurity(c); }).find("'ingest.endpoint' = 'tcp://0.0.0.0:5571' is not a loopback"),
      std::string::npos);
  c.allow_insecure_remote = true;
  EXPECT_NO_THROW(CheckSecurity(c));
  c.allow_insecure_remote = false;
  c.curve_secret_key = CurveKeypair().second;
  EXPECT_NO_THROW(CheckSecurity(c));
  EXPECT_EQ(CurvePublicKey(c.curve_secret_key).size(), 40u);
  c.curve_secret_key = "short";
  EXPECT_NE(ErrorOf([&] { CheckSecurity(c); }).find("40 characters"), std::string::npos);
}

}  // namespace
}  // namespace speechmesh::daemon
