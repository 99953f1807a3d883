// CURVE key files (gps/farm/curve.h), in-process: `gpsfarm keys` as registered by
// gps::app::AddKeysCommand, key loading and its refusals, allow-lists. The handshakes themselves are
// tested with real processes in farm_process_test.cc.

#include "gps/farm/curve.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zmq.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "gps/app/commands.h"

namespace gps::farm {
namespace {

// The status as the pair (ok, message) the assertions below read.
bool Check(const Status& status, std::string* why) {
  *why = status.message();
  return status.ok();
}

namespace fs = std::filesystem;

std::string ReadAll(const fs::path& path) {
  std::ifstream f(path);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

unsigned ModeOf(const fs::path& path) {
  struct stat st {};
  EXPECT_EQ(::stat(path.c_str(), &st), 0) << path;
  return static_cast<unsigned>(st.st_mode & 07777);
}

// Runs `gpsfarm keys ARGS` through the command app::AddKeysCommand registers; returns its exit
// status.
int RunKeysCommand(std::vector<std::string> args) {
  CLI::App app;
  int exit_code = -1;
  app::AddKeysCommand(app, &exit_code);
  args.insert(args.begin(), "keys");
  std::reverse(args.begin(), args.end());  // CLI11 takes the arguments in reverse order
  app.parse(args);
  return exit_code;
}

class CurveKeys : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("curve_test_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  fs::path dir_;
};

TEST_F(CurveKeys, GeneratedPairsAreZ85AndDistinct) {
  const CurveKeyPair a = GenerateCurveKeyPair();
  const CurveKeyPair b = GenerateCurveKeyPair();
  for (const std::string& key : {a.public_key, a.secret_key, b.public_key, b.secret_key}) {
    EXPECT_EQ(key.size(), 40u);
    EXPECT_TRUE(IsZ85Key(key)) << key;
  }
  EXPECT_NE(a.public_key, b.public_key);
  EXPECT_NE(a.secret_key, b.secret_key);
  char derived[41] = {};
  ASSERT_EQ(zmq_curve_public(derived, a.secret_key.c_str()), 0);
  EXPECT_EQ(std::string(derived), a.public_key);
  EXPECT_FALSE(IsZ85Key(a.public_key.substr(1)));
  EXPECT_FALSE(IsZ85Key(std::string(39, 'a') + "\""));  // '"' is not a Z85 digit
}

TEST_F(CurveKeys, KeysCommandWritesASecretOnlyTheOwnerCanReadAndItsPublicKey) {
  const fs::path out = dir_ / "keys";  // created by the command
  ASSERT_EQ(RunKeysCommand({"--out", out.string(), "--name", "worker-1"}), 0);
  const fs::path secret = out / "worker-1.key";
  const fs::path pub = out / "worker-1.pub";
  EXPECT_EQ(ModeOf(secret), 0600u);
  EXPECT_EQ(ModeOf(pub) & 0222, ModeOf(pub) & 0200) << "only the owner may write the public key";
  const std::string secret_text = ReadAll(secret);
  const std::string public_text = ReadAll(pub);
  ASSERT_EQ(secret_text.size(), 41u);
  ASSERT_EQ(public_text.size(), 41u);
  EXPECT_EQ(secret_text.back(), '\n');
  EXPECT_TRUE(IsZ85Key(secret_text.substr(0, 40)));
  EXPECT_TRUE(IsZ85Key(public_text.substr(0, 40)));
  // The .pub is the public key of the .key.
  CurveKeyPair loaded;
  std::string why;
  ASSERT_TRUE(Check(LoadSecretKeyFile(secret.string(), &loaded), &why)) << why;
  EXPECT_EQ(loaded.secret_key, secret_text.substr(0, 40));
  EXPECT_EQ(loaded.public_key, public_text.substr(0, 40));

  // Existing keys are not replaced without --force, and are with it.
  EXPECT_EQ(RunKeysCommand({"--out", out.string(), "--name", "worker-1"}), 2);
  EXPECT_EQ(ReadAll(secret), secret_text);
  ASSERT_EQ(RunKeysCommand({"--out", out.string(), "--name", "worker-1", "--force"}), 0);
  EXPECT_NE(ReadAll(secret), secret_text);
  EXPECT_EQ(ModeOf(secret), 0600u);
  ASSERT_TRUE(Check(LoadSecretKeyFile(secret.string(), &loaded), &why)) << why;
  EXPECT_EQ(loaded.public_key + "\n", ReadAll(pub));
  EXPECT_FALSE(fs::exists(out / "worker-1.key.tmp"));
}

TEST_F(CurveKeys, SecretKeyLoadingRefusesOpenModesMismatchedPublicKeysAndGarbage) {
  const CurveKeyPair keys = GenerateCurveKeyPair();
  std::string why;
  ASSERT_TRUE(Check(WriteKeyPair(dir_.string(), "c", keys, false), &why)) << why;
  const fs::path secret = dir_ / "c.key";
  CurveKeyPair loaded;

  ASSERT_EQ(::chmod(secret.c_str(), 0644), 0);
  EXPECT_FALSE(Check(LoadSecretKeyFile(secret.string(), &loaded), &why));
  EXPECT_NE(why.find("chmod 600"), std::string::npos) << why;
  EXPECT_NE(why.find("0644"), std::string::npos) << why;
  ASSERT_EQ(::chmod(secret.c_str(), 0600), 0);
  ASSERT_TRUE(Check(LoadSecretKeyFile(secret.string(), &loaded), &why)) << why;

  std::ofstream(dir_ / "c.pub") << GenerateCurveKeyPair().public_key << "\n";
  EXPECT_FALSE(Check(LoadSecretKeyFile(secret.string(), &loaded), &why));
  EXPECT_NE(why.find("is not the public key of"), std::string::npos) << why;
  fs::remove(dir_ / "c.pub");  // without a .pub the public key is derived
  ASSERT_TRUE(Check(LoadSecretKeyFile(secret.string(), &loaded), &why)) << why;
  EXPECT_EQ(loaded.public_key, keys.public_key);

  const fs::path garbage = dir_ / "g.key";
  std::ofstream(garbage) << "# comment\n\nnot-a-key\n";
  ASSERT_EQ(::chmod(garbage.c_str(), 0600), 0);
  EXPECT_FALSE(Check(LoadSecretKeyFile(garbage.string(), &loaded), &why));
  EXPECT_NE(why.find("line 3"), std::string::npos) << why;
  EXPECT_FALSE(Check(LoadSecretKeyFile((dir_ / "missing.key").string(), &loaded), &why));
}

TEST_F(CurveKeys, AllowListsFromADirectoryOrAListFile) {
  const CurveKeyPair a = GenerateCurveKeyPair(), b = GenerateCurveKeyPair(),
                     c = GenerateCurveKeyPair();
  const fs::path allow = dir_ / "allow";
  fs::create_directories(allow);
  std::ofstream(allow / "alpha.pub") << a.public_key << "\n";
  std::ofstream(allow / "beta.pub") << "# beta's key\n" << b.public_key << "\n";
  std::ofstream(allow / "notes.txt") << c.public_key << "\n";  // not a .pub: ignored
  std::vector<AllowedKey> keys;
  std::string why;
  ASSERT_TRUE(Check(LoadAllowList(allow.string(), &keys), &why)) << why;
  ASSERT_EQ(keys.size(), 2u);
  EXPECT_EQ(keys[0].public_key, a.public_key);
  EXPECT_EQ(keys[0].name, "alpha");
  EXPECT_EQ(keys[1].public_key, b.public_key);
  EXPECT_EQ(keys[1].name, "beta");

  const fs::path list = dir_ / "allowed.txt";
  std::ofstream(list) << "# admitted workers\n"
                      << a.public_key << " gpu-box\n\n"
                      << c.public_key << "\n";
  ASSERT_TRUE(Check(LoadAllowList(list.string(), &keys), &why)) << why;
  ASSERT_EQ(keys.size(), 2u);
  EXPECT_EQ(keys[0].name, "gpu-box");
  EXPECT_EQ(keys[1].public_key, c.public_key);
  EXPECT_EQ(keys[1].name, c.public_key);

  std::ofstream(list, std::ios::app) << "tooshort\n";
  EXPECT_FALSE(Check(LoadAllowList(list.string(), &keys), &why));
  EXPECT_NE(why.find("line 5"), std::string::npos) << why;

  const fs::path empty = dir_ / "empty";
  fs::create_directories(empty);
  EXPECT_FALSE(Check(LoadAllowList(empty.string(), &keys), &why));
  EXPECT_NE(why.find("admit nobody"), std::string::npos) << why;
  EXPECT_FALSE(Check(LoadAllowList((dir_ / "missing.txt").string(), &keys), &why));
}

TEST_F(CurveKeys, ClientKeysNeedBothFilesOrNeither) {
  CurveClientKeys keys;
  std::string why;
  ASSERT_TRUE(Check(LoadCurveClientKeys("", "", &keys), &why));
  EXPECT_FALSE(keys.enabled());
  const CurveKeyPair own = GenerateCurveKeyPair(), server = GenerateCurveKeyPair();
  ASSERT_TRUE(Check(WriteKeyPair(dir_.string(), "own", own, false), &why)) << why;
  ASSERT_TRUE(Check(WriteKeyPair(dir_.string(), "server", server, false), &why)) << why;
  const std::string own_key = (dir_ / "own.key").string();
  const std::string server_pub = (dir_ / "server.pub").string();
  EXPECT_FALSE(Check(LoadCurveClientKeys(own_key, "", &keys), &why));
  EXPECT_NE(why.find("--server-key"), std::string::npos) << why;
  EXPECT_FALSE(Check(LoadCurveClientKeys("", server_pub, &keys), &why));
  ASSERT_TRUE(Check(LoadCurveClientKeys(own_key, server_pub, &keys), &why)) << why;
  EXPECT_TRUE(keys.enabled());
  EXPECT_EQ(keys.public_key, own.public_key);
  EXPECT_EQ(keys.secret_key, own.secret_key);
  EXPECT_EQ(keys.server_key, server.public_key);
}

}  // namespace
}  // namespace gps::farm
