// The coordinator's admission (server::internal::Admission) through its own interface, in-process:
// its ZAP handler is asked as libzmq would ask it (ZeroMQ RFC 27, a REQ socket on the handler's
// inproc endpoint), never through a network. Only allow-listed CURVE keys are admitted, under
// their names; a SIGHUP reload admits the new list; a list that does not load keeps the old one.

#include <gtest/gtest.h>
#include <unistd.h>
#include <zmq.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>
#include <zmq.hpp>

#include "admission.h"
#include "gps/farm/curve.h"

namespace {

namespace fs = std::filesystem;
using gps::server::internal::Admission;
using gps::server::internal::CurveServerKeys;
using gps::server::internal::ZapHandler;

struct ZapReply {
  std::string code;
  std::string user_id;
};

class AdmissionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    setenv("GPSFARM_LOG", "off", 0);
    dir_ = fs::temp_directory_path() / ("gps_admission_test_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    allow_path_ = (dir_ / "allow").string();
    alice_ = gps::farm::GenerateCurveKeyPair();
    bob_ = gps::farm::GenerateCurveKeyPair();
    WriteAllowList({{alice_.public_key, "alice"}});
  }
  void TearDown() override { fs::remove_all(dir_); }

  void WriteAllowList(const std::vector<gps::farm::AllowedKey>& keys) {
    std::ofstream f(allow_path_, std::ios::trunc);
    for (const auto& key : keys) f << key.public_key << ' ' << key.name << '\n';
  }
  CurveServerKeys Keys() {
    CurveServerKeys keys;
    keys.own = gps::farm::GenerateCurveKeyPair();
    EXPECT_TRUE(gps::farm::LoadAllowList(allow_path_, &keys.allowed).ok());
    return keys;
  }
  // One ZAP request for `mechanism` with the 32-byte form of Z85 `key` (none if empty), answered
  // by `admission`.
  ZapReply Ask(Admission& admission, const std::string& mechanism, const std::string& key) {
    zmq::socket_t req(context_, zmq::socket_type::req);
    req.set(zmq::sockopt::linger, 0);
    req.connect(ZapHandler::kEndpoint);
    std::vector<std::string> frames = {"1.0", "7", "gpsfarm", "127.0.0.1", "", mechanism};
    if (!key.empty()) {
      std::string binary(32, '\0');
      zmq_z85_decode(reinterpret_cast<std::uint8_t*>(binary.data()), key.c_str());
      frames.push_back(binary);
    }
    for (std::size_t i = 0; i < frames.size(); ++i) {
      req.send(zmq::buffer(frames[i]),
               i + 1 < frames.size() ? zmq::send_flags::sndmore : zmq::send_flags::none);
    }
    // Served until the reply is back (each round waits for the reply at most 100 ms; a handler
    // that never answers fails after 100 rounds).
    std::vector<zmq::message_t> reply;
    for (int round = 0; round < 100 && reply.empty(); ++round) {
      admission.ServeZap(1'000);
      zmq::pollitem_t item{req.handle(), 0, ZMQ_POLLIN, 0};
      if (zmq::poll(&item, 1, std::chrono::milliseconds(100)) == 0) continue;
      zmq::message_t part;
      do {
        EXPECT_TRUE(req.recv(part, zmq::recv_flags::none));
        reply.push_back(std::move(part));
      } while (reply.back().more());
    }
    EXPECT_EQ(reply.size(), 6u) << "ZAP replies have six frames";
    if (reply.size() < 6) return {};
    EXPECT_EQ(reply[1].to_string(), "7") << "the request id comes back";
    return {reply[2].to_string(), reply[4].to_string()};
  }

  fs::path dir_;
  std::string allow_path_;
  gps::farm::CurveKeyPair alice_, bob_;
  zmq::context_t context_{1};
};

TEST_F(AdmissionTest, OnlyAllowListedCurveKeysAreAdmittedUnderTheirNames) {
  Admission admission(Keys(), allow_path_);
  ASSERT_TRUE(admission.enabled());
  zmq::socket_t router(context_, zmq::socket_type::router);
  admission.Secure(context_, router);
  std::vector<zmq::pollitem_t> items;
  admission.AddPollItems(&items);
  EXPECT_EQ(items.size(), 2u) << "the ZAP handler and the handshake watch are polled";
  EXPECT_EQ(admission.admitted_count(), 1u);

  const ZapReply alice = Ask(admission, "CURVE", alice_.public_key);
  EXPECT_EQ(alice.code, "200");
  EXPECT_EQ(alice.user_id, "alice");
  const ZapReply bob = Ask(admission, "CURVE", bob_.public_key);
  EXPECT_EQ(bob.code, "400");
  EXPECT_EQ(bob.user_id, "");
  EXPECT_EQ(Ask(admission, "NULL", "").code, "400") << "a peer without CURVE was admitted";
  admission.LogFailedHandshakes(1'000);  // nothing failed before ZAP: nothing to log, no error
}

TEST_F(AdmissionTest, AReloadAdmitsTheNewListAndAListThatDoesNotLoadKeepsTheOld) {
  Admission admission(Keys(), allow_path_);
  zmq::socket_t router(context_, zmq::socket_type::router);
  admission.Secure(context_, router);

  WriteAllowList({{bob_.public_key, "bob"}});
  admission.ReloadAllowList();
  EXPECT_EQ(Ask(admission, "CURVE", alice_.public_key).code, "400") << "a withdrawn key";
  const ZapReply bob = Ask(admission, "CURVE", bob_.public_key);
  EXPECT_EQ(bob.code, "200");
  EXPECT_EQ(bob.user_id, "bob");

  WriteAllowList({});  // admits nobody: refused, the old list stays
  admission.ReloadAllowList();
  EXPECT_EQ(admission.admitted_count(), 1u);
  EXPECT_EQ(Ask(admission, "CURVE", bob_.public_key).code, "200");
}

TEST_F(AdmissionTest, WithoutCurveNothingIsPolledOrReloaded) {
  Admission admission(CurveServerKeys{}, "");
  EXPECT_FALSE(admission.enabled());
  zmq::socket_t router(context_, zmq::socket_type::router);
  admission.Secure(context_, router);
  std::vector<zmq::pollitem_t> items;
  admission.AddPollItems(&items);
  EXPECT_TRUE(items.empty());
  EXPECT_EQ(router.get(zmq::sockopt::curve_server), 0) << "the ROUTER was made a CURVE server";
  admission.ReloadAllowList();  // logs that CURVE is off
  admission.ServeZap(0);
  EXPECT_EQ(admission.admitted_count(), 0u);
}

}  // namespace
