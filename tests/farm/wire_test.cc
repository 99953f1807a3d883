#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <google/protobuf/descriptor.h>

#include "gps/config/experiment.h"
#include "gps/config/sweep.h"
#include "gps/farm/wire.h"
#include "gps/results/iteration_result.h"
#include "gps/server/coordinator.h"

namespace gps {
namespace {

TEST(Wire, RoundTripCarriesTheVersion) {
  farm::Envelope e;
  e.mutable_status()->set_sweep("s");
  const std::string bytes = farm::Encode(e);
  farm::Envelope back;
  ASSERT_TRUE(farm::Decode(bytes.data(), bytes.size(), &back).ok);
  EXPECT_EQ(back.protocol_version(), farm::kProtocolVersion);
  EXPECT_EQ(back.status().sweep(), "s");
  EXPECT_EQ(farm::BodyName(back), "status");
}

TEST(Wire, PeekBodyNamesTheBodyWithoutParsingIt) {
  std::vector<farm::Envelope> bodies(6);
  bodies[0].mutable_status()->set_sweep("s");
  bodies[1].mutable_heartbeat()->add_progress()->set_job_id("j");
  bodies[2].mutable_hello()->set_worker("w");
  farm::Results* results = bodies[3].mutable_results();
  results->set_job_id("j");
  for (int i = 1; i <= 50; ++i) results->add_iterations()->set_iteration(i);
  bodies[4].mutable_finished()->set_job_id("j");
  bodies[5].mutable_cancel_request()->set_sweep("s");
  for (const farm::Envelope& e : bodies) {
    const std::string bytes = farm::Encode(e);
    EXPECT_EQ(farm::PeekBody(bytes.data(), bytes.size()), e.body_case()) << farm::BodyName(e);
    // Cut short inside the body: the frame does not split into whole top-level fields.
    EXPECT_EQ(farm::PeekBody(bytes.data(), bytes.size() - 1), farm::Envelope::BODY_NOT_SET)
        << farm::BodyName(e);
  }
  // Of two bodies, the last one (as protobuf's parser decides); none, or bytes that are no
  // message: no body.
  const std::string two = farm::Encode(bodies[3]) + farm::Encode(bodies[0]);
  farm::Envelope parsed;
  ASSERT_TRUE(parsed.ParseFromString(two));
  EXPECT_EQ(farm::PeekBody(two.data(), two.size()), parsed.body_case());
  EXPECT_EQ(parsed.body_case(), farm::Envelope::kStatus);
  const std::string version_only = farm::Encode(farm::Envelope());
  EXPECT_EQ(farm::PeekBody(version_only.data(), version_only.size()), farm::Envelope::BODY_NOT_SET);
  const std::string garbage = "\xff\xff\xff\xff";
  EXPECT_EQ(farm::PeekBody(garbage.data(), garbage.size()), farm::Envelope::BODY_NOT_SET);
  EXPECT_EQ(farm::PeekBody(nullptr, 0), farm::Envelope::BODY_NOT_SET);
}

TEST(Wire, PeekResultsReadsTheHeaderAsTheParserWould) {
  farm::Envelope e;
  farm::Results* results = e.mutable_results();
  results->set_job_id("00112233445566778899aabbccddeeff");
  results->set_attempt(3);
  for (int i : {4, 5, -2, 0, 7}) {
    farm::IterationResult* r = results->add_iterations();
    r->set_iteration(i);
    r->set_sampler("sub");
    r->add_conditions()->add_sample_cost(1.5);
  }
  results->add_iterations();  // no number: 0
  std::string bytes = farm::Encode(e);
  farm::ResultsHeader header;
  ASSERT_TRUE(farm::PeekResults(bytes.data(), bytes.size(), &header));
  EXPECT_EQ(header.job_id, results->job_id());
  EXPECT_EQ(header.attempt, 3);
  EXPECT_EQ(header.iterations, (std::vector<int>{4, 5, -2, 0, 7, 0}));

  // Anything else is for Decode: another version, a truncated frame, a second body or a second
  // Results (the parser would merge them), other bodies.
  farm::Envelope other = e;
  other.set_protocol_version(farm::kProtocolVersion + 1);
  std::string other_bytes = other.SerializeAsString();
  EXPECT_FALSE(farm::PeekResults(other_bytes.data(), other_bytes.size(), &header));
  EXPECT_FALSE(farm::PeekResults(bytes.data(), bytes.size() - 1, &header));
  farm::Envelope status;
  status.mutable_status();
  const std::string two_bodies = bytes + farm::Encode(status);
  EXPECT_FALSE(farm::PeekResults(two_bodies.data(), two_bodies.size(), &header));
  const std::string two_results = bytes + bytes;
  EXPECT_FALSE(farm::PeekResults(two_results.data(), two_results.size(), &header));
  const std::string status_bytes = farm::Encode(status);
  EXPECT_FALSE(farm::PeekResults(status_bytes.data(), status_bytes.size(), &header));
}

TEST(Wire, ResendDelayDoublesPerResendUpToItsCapWithAQuarterOfJitter) {
  // Without jitter: 3 s, 6 s, 12 s, 24 s, then the cap.
  const std::vector<std::int64_t> schedule = {3'000, 6'000, 12'000, 24'000, 24'000, 24'000};
  for (int resends = 0; resends < static_cast<int>(schedule.size()); ++resends) {
    EXPECT_EQ(farm::ResendDelayMs(3'000, resends, 24'000, 0.0),
              schedule[static_cast<std::size_t>(resends)])
        << resends;
  }
  EXPECT_EQ(farm::ResendDelayMs(3'000, 1'000'000, 24'000, 0.0), 24'000);  // no overflow
  EXPECT_EQ(farm::ResendDelayMs(3'000, 0, 24'000, 0.5), 3'375);
  EXPECT_EQ(farm::ResendDelayMs(3'000, 3, 24'000, 0.5), 27'000);
  EXPECT_EQ(farm::ResendDelayMs(3'000, 9, 20'000, 0.999999), 24'999);  // below 1.25 x the cap
  EXPECT_EQ(farm::ResendDelayMs(3'000, 0, 3'000, 0.0), 3'000);         // a cap of the base itself
  // Bounded for any draw, and never shorter than the base.
  for (double u : {-1.0, 0.0, 0.25, 0.75, 2.0}) {
    for (int resends = 0; resends < 8; ++resends) {
      const std::int64_t d = farm::ResendDelayMs(1'000, resends, 8'000, u);
      EXPECT_GE(d, 1'000);
      EXPECT_LE(d, 10'000);
    }
  }
}

TEST(Wire, RefusesOtherVersionsGarbageTruncationAndEmptyBodies) {
  farm::Envelope e;
  e.mutable_submit()->set_sweep_text(std::string(200, 'x'));
  e.set_protocol_version(7);
  std::string bytes = e.SerializeAsString();
  farm::Envelope out;
  farm::DecodeResult r = farm::Decode(bytes.data(), bytes.size(), &out);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.code, farm::Error::VERSION_MISMATCH);
  EXPECT_NE(r.message.find("version 7"), std::string::npos) << r.message;

  bytes = farm::Encode(e);
  const std::string truncated = bytes.substr(0, bytes.size() / 2);
  r = farm::Decode(truncated.data(), truncated.size(), &out);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.code, farm::Error::MALFORMED);

  const std::string garbage = "\xff\xff\xff\xff\xff garbage";
  r = farm::Decode(garbage.data(), garbage.size(), &out);
  EXPECT_EQ(r.code, farm::Error::MALFORMED);

  const std::string empty = farm::Encode(farm::Envelope());
  r = farm::Decode(empty.data(), empty.size(), &out);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.code, farm::Error::MALFORMED);
}

TEST(Wire, LoopbackEndpoints) {
  EXPECT_TRUE(farm::IsLoopbackEndpoint("tcp://127.0.0.1:5555"));
  EXPECT_TRUE(farm::IsLoopbackEndpoint("tcp://127.0.0.1:*"));
  EXPECT_TRUE(farm::IsLoopbackEndpoint("tcp://127.1.2.3:1"));
  EXPECT_TRUE(farm::IsLoopbackEndpoint("tcp://localhost:5555"));
  EXPECT_TRUE(farm::IsLoopbackEndpoint("tcp://[::1]:5555"));
  EXPECT_TRUE(farm::IsLoopbackEndpoint("ipc:///tmp/farm"));
  EXPECT_FALSE(farm::IsLoopbackEndpoint("tcp://0.0.0.0:5555"));
  EXPECT_FALSE(farm::IsLoopbackEndpoint("tcp://*:5555"));
  EXPECT_FALSE(farm::IsLoopbackEndpoint("tcp://eth0:5555"));
  EXPECT_FALSE(farm::IsLoopbackEndpoint("tcp://192.168.1.4:5555"));
  EXPECT_FALSE(farm::IsLoopbackEndpoint("tcp://127.0.0.1.evil.com:5555"));
  EXPECT_FALSE(farm::IsLoopbackEndpoint("tcp://127.0.0.1:1;10.0.0.1:2"));
}

TEST(StoredConfig, ResolvedTextReadsBackToTheSameConfiguration) {
  const config::Sweep sweep = config::LoadSweepText(
      "name: t\nseeds: 1\ndefaults:\n  iterations: 3\n  policy.network.hidden_sizes: [8, 4]\n"
      "experiments:\n  A:\n    set:\n      demonstrations.sub_policy.kind: random\n"
      "      step.adaptation_factor: 1.2345678901234567\n",
      "test");
  const config::ExperimentConfig& original = sweep.experiments[0].config;
  config::ExperimentConfig back;
  ASSERT_TRUE(server::ParseStoredConfigText(server::StoredConfigText(original), &back).ok());
  EXPECT_EQ(config::CanonicalText(back), config::CanonicalText(original));
  EXPECT_EQ(config::JobId(back, 4), config::JobId(original, 4));
  EXPECT_EQ(server::ConfigHash(back), server::ConfigHash(original));
  EXPECT_EQ(server::ConfigHash(original).size(), 32u);
  const config::ExperimentConfig other = config::DefaultExperimentConfig();
  EXPECT_NE(server::ConfigHash(other), server::ConfigHash(original));
}

// The wire message carries the whole report, per condition, and the JSON line renders it.
TEST(IterationResult, MirrorsTheReport) {
  mdgps::IterationReport report;
  report.iteration = 2;
  report.sampler = mdgps::SamplerKind::kGlobalPolicy;
  report.unstable_count = 1;
  report.conditions.resize(2);
  for (int m = 0; m < 2; ++m) {
    mdgps::ConditionReport& c = report.conditions[m];
    c.sample_costs = {1.0 + m, 2.0 + m, 3.0 + m};
    c.sample_unstable = {false, m == 1, false};
    c.sample_distances = Eigen::MatrixXd::Constant(3, 4, 0.5 * m);
    c.step_mult = 1.5;
    c.epsilon = 0.1 * m;
    c.kl = 0.05;
    c.predicted_improvement = std::nan("");
    c.policy.cost = 7.0;
    c.policy.unstable = m == 0;
    c.policy.distance = Eigen::VectorXd::Constant(4, 2.0);
  }
  report.test.resize(3);
  report.test[2].unstable = true;
  report.test[2].distance = Eigen::VectorXd::Constant(4, 9.0);
  report.seconds[static_cast<int>(mdgps::Phase::kCStep)] = 0.25;
  report.policy_variance = Eigen::VectorXd::Constant(4, 0.01);
  const farm::IterationResult r = results::ToIterationResult(report);
  EXPECT_EQ(r.iteration(), 2);
  EXPECT_EQ(r.sampler(), "global");
  EXPECT_EQ(r.anchor(), "sub");
  ASSERT_EQ(r.conditions_size(), 2);
  ASSERT_EQ(r.conditions(1).sample_cost_size(), 3);
  EXPECT_EQ(r.conditions(1).sample_cost(0), 2.0);  // m = 1, n = 0
  EXPECT_TRUE(r.conditions(1).sample_unstable(1));
  ASSERT_EQ(r.conditions(1).sample_distance_size(), 3);
  EXPECT_EQ(r.conditions(1).sample_distance(2).distance_m_size(), 4);
  EXPECT_EQ(r.conditions(1).sample_distance(2).distance_m(0), 0.5);
  EXPECT_TRUE(r.conditions(0).policy_unstable());
  EXPECT_FALSE(r.conditions(1).policy_unstable());
  EXPECT_EQ(r.test_size(), 3);
  EXPECT_TRUE(r.test(2).unstable());
  EXPECT_EQ(r.test(2).distance().distance_m(3), 9.0);
  EXPECT_TRUE(std::isnan(r.conditions(0).predicted_improvement()));
  EXPECT_EQ(r.conditions(1).epsilon(), 0.1);
  EXPECT_FALSE(r.has_s_step_loss_before());
  EXPECT_EQ(r.policy_variance_size(), 4);
  ASSERT_EQ(r.seconds_size(), mdgps::kNumPhases);
  EXPECT_EQ(r.seconds(static_cast<int>(mdgps::Phase::kCStep)).phase(), "c_step");
  EXPECT_EQ(r.seconds(static_cast<int>(mdgps::Phase::kCStep)).seconds(), 0.25);

  // The JSON line of `train --jsonl` renders the same message: flattened trajectories, counts,
  // and every per-condition step field of ConditionResult under its proto name.
  const std::string json = results::IterationJson(r);
  EXPECT_NE(json.find("\"sample_cost\":[1,2,3,2,3,4]"), std::string::npos) << json;
  EXPECT_NE(json.find("\"sample_unstable\":1,"), std::string::npos) << json;
  EXPECT_NE(json.find("\"policy_unstable\":1,"), std::string::npos) << json;
  EXPECT_NE(json.find("\"test_unstable\":1,"), std::string::npos) << json;
  EXPECT_NE(json.find("\"predicted_improvement\":[null,null]"), std::string::npos) << json;
  EXPECT_NE(json.find("\"s_step_loss_before\":null"), std::string::npos) << json;
  const google::protobuf::Descriptor& condition = *farm::ConditionResult::descriptor();
  for (int f = 0; f < condition.field_count(); ++f) {
    EXPECT_NE(json.find("\"" + condition.field(f)->name() + "\":"), std::string::npos)
        << condition.field(f)->name();
  }
}

}  // namespace
}  // namespace gps
