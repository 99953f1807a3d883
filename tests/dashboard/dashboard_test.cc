// The dashboard over HTTP: a real server on loopback, in this process, over a store
// written by the store's own API; every endpoint, the dashboard's numbers against the report's
// files for the same store, the token rule, bad requests, a slow client, live changes and the
// store file's bytes after a session.

#include "gps/dashboard/dashboard.h"

#include <arpa/inet.h>
#include <httplib.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "gps/config/sweep.h"
#include "gps/report/report.h"
#include "gps/report_input/from_store.h"
#include "gps/store/reader.h"
#include "gps/store/writer.h"

namespace gps::dashboard {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using store::TimeMs;

constexpr TimeMs kT0 = 1'700'000'000'000;
constexpr int kIterations = 6;

// A sweep the loader accepts, so the dashboard knows its iterations, paper codes and figures.
constexpr const char* kSweepText = R"(name: mini
seeds: 3
defaults:
  iterations: 6
experiments:
  CTRL:
    paper: [E1, E8]
    label: "control"
  RAND:
    paper: E2
    set:
      demonstrations.sub_policy.kind: random
  IDLE:
    set: {step: {adaptation_factor: 2.0}}
figures:
  f1:
    title: "Cost <&> \"quoted\""
    kind: cost
    experiments: [CTRL, RAND]
  f2:
    kind: [distance, unstable]
    experiments: [CTRL, RAND]
    iterations: [1, 6]
)";

std::string Hex(int experiment, int seed) {
  char buffer[17];
  std::snprintf(buffer, sizeof buffer, "%08x%08x", 0xd0000000u + experiment,
                static_cast<unsigned>(seed));
  return buffer;
}

// A deterministic, irregular iteration (so that medians and bands are not trivial): 6 sample costs
// (two conditions of three), 2 policy, 1 held-out; sample distance curves and one policy curve
// (which no figure pools); NaN and +inf among the costs.
farm::IterationResult Record(int experiment, int seed, int iteration) {
  farm::IterationResult r;
  r.set_iteration(iteration);
  r.set_sampler("sub");
  r.set_anchor("sub");
  const double scale = experiment == 0 ? 1.0 : 30.0;
  const int unstable = (iteration + seed + experiment) % 3 == 0 ? 2 : 0;
  for (int c = 0; c < 2; ++c) {
    farm::ConditionResult* condition = r.add_conditions();
    for (int j = 3 * c; j < 3 * c + 3; ++j) {
      const double wobble = std::sin(1.7 * j + 0.9 * seed + 0.3 * iteration);
      double cost = scale * std::exp(0.4 * wobble) / iteration;
      if (experiment == 1 && iteration == 2 && j == 1) cost = std::nan("");
      if (experiment == 1 && iteration == 3 && seed == 0 && j == 2) cost = INFINITY;
      condition->add_sample_cost(cost);
      condition->add_sample_unstable(j < unstable);
      farm::DistanceCurve* curve = condition->add_sample_distance();
      for (int t = 0; t < 10; ++t) {
        curve->add_distance_m((1.0 + 0.2 * j + 0.1 * seed) * std::exp(-0.2 * t * iteration / 3.0));
      }
    }
    condition->set_policy_cost(c == 0 ? scale * 0.7 / iteration
                                      : scale * (0.8 + 0.1 * seed) / iteration);
    condition->set_policy_unstable(c == 0 && experiment == 1 && iteration < 3);
    condition->set_step_mult(1.0 + 0.1 * iteration);
    condition->set_predicted_improvement(0.5 * iteration);
    condition->set_actual_improvement(iteration == 1 ? std::nan("") : 0.4 * iteration);
    condition->set_epsilon(0.5 + c);
    condition->set_eta(2.0 + iteration + c);
    condition->set_kl(0.45 + 0.1 * c);
    condition->set_c_step_status(c == 0 ? "converged" : "constraint_inactive");
  }
  // One policy curve, which no figure pools.
  for (int t = 0; t < 10; ++t)
    r.mutable_conditions(0)->mutable_policy_distance()->add_distance_m(1000.0);
  farm::HeldOutResult* test = r.add_test();
  test->set_cost(scale * (1.1 + 0.05 * seed) / iteration);
  test->set_unstable(false);
  for (int u = 0; u < 4; ++u) r.add_policy_variance(0.1 * (u + 1) / iteration);
  for (const auto& [phase, seconds] : {std::pair{"sampling", 0.5}, {"c_step", 0.25}}) {
    farm::PhaseSeconds* p = r.add_seconds();
    p->set_phase(phase);
    p->set_seconds(seconds);
  }
  return r;
}

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

// RFC 4180 rows (no newlines inside fields), header first.
std::vector<std::vector<std::string>> ReadCsv(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> row(1);
    bool quoted = false;
    for (std::size_t i = 0; i < line.size(); ++i) {
      const char c = line[i];
      if (quoted && c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        row.back() += '"';
        ++i;
      } else if (c == '"') {
        quoted = !quoted;
      } else if (c == ',' && !quoted) {
        row.emplace_back();
      } else {
        row.back() += c;
      }
    }
    rows.push_back(row);
  }
  return rows;
}

// The report writes %.10g: equal to 10 significant digits, or both absent.
void ExpectSameNumber(const std::string& csv, const Json& json, const std::string& what) {
  if (csv.empty() || csv == "inf") {
    EXPECT_TRUE(json.is_null()) << what << ": report '" << csv << "', dashboard " << json;
    return;
  }
  ASSERT_TRUE(json.is_number()) << what << ": report " << csv << ", dashboard " << json;
  const double a = std::stod(csv), b = json.get<double>();
  EXPECT_NEAR(a, b, 1e-9 * std::max(1.0, std::abs(a))) << what;
}

class DashboardTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("gps_dashboard_test_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    db_ = (dir_ / "mini.db").string();
    ASSERT_TRUE(store::StoreWriter::Open(db_, {}, &writer_).ok());
    const config::Sweep sweep = config::LoadSweepText(kSweepText, "mini.yaml");
    store::SweepSubmission submission;
    submission.name = sweep.name;
    submission.file_text = kSweepText;
    submission.spec_hash = "mini";
    submission.max_attempts = 1;
    for (std::size_t e = 0; e < sweep.experiments.size(); ++e) {
      store::ExperimentSubmission x;
      x.name = sweep.experiments[e].name;
      x.config_text = "config of " + x.name;
      x.config_hash = "hash of " + x.name;
      for (int seed = 0; seed < 3; ++seed) x.jobs.push_back({Hex(static_cast<int>(e), seed), seed});
      submission.experiments.push_back(x);
    }
    store::AddSweepResult added;
    ASSERT_TRUE(writer_->AddSweep(submission, kT0, &added).ok());
    ASSERT_TRUE(writer_->TouchWorker("w1", "host-1", 2, kT0, "v-test").ok());
    // CTRL: three seeds done. RAND: seed 0 done, seed 1 running at iteration 3, seed 2 failed.
    for (int seed = 0; seed < 3; ++seed) Complete(0, seed, kIterations);
    Complete(1, 0, kIterations);
    Grant(1, 1);
    Append(1, 1, 1, 3);
    Grant(1, 2);
    Append(1, 2, 1, 1);
    ASSERT_TRUE(
        writer_
            ->Fail(Hex(1, 2), 1, store::AttemptOutcome::kFailed, "NaN in the C-step", kT0 + 9'000)
            .ok());
  }
  void TearDown() override {
    dashboard_.reset();
    writer_.reset();
    fs::remove_all(dir_);
  }

  void Grant(int experiment, int seed) {
    ASSERT_TRUE(writer_->Grant(Hex(experiment, seed), 1, "w1", kT0 + 60'000, kT0 + 1'000).ok());
  }
  void Append(int experiment, int seed, int first, int last) {
    store::IterationBatch batch{Hex(experiment, seed), 1, {}};
    for (int i = first; i <= last; ++i) batch.iterations.push_back(Record(experiment, seed, i));
    store::BatchOutcome outcome;
    ASSERT_TRUE(writer_->AppendIterations(batch, kT0 + 2'000 + last, &outcome).ok());
  }
  void Complete(int experiment, int seed, int iterations) {
    Grant(experiment, seed);
    Append(experiment, seed, 1, iterations);
    ASSERT_TRUE(writer_->Complete(Hex(experiment, seed), 1, kT0 + 5'000).ok());
  }

  void Start(DashboardOptions options = {}) {
    options.db_path = db_;
    if (options.http == DashboardOptions().http) options.http = "127.0.0.1:0";
    const Status s = Dashboard::Start(options, &dashboard_);
    ASSERT_TRUE(s.ok()) << s.ToString();
    const std::string url = dashboard_->url();
    port_ = std::stoi(url.substr(url.rfind(':') + 1));
    client_ = std::make_unique<httplib::Client>("127.0.0.1", port_);
    client_->set_read_timeout(20, 0);
  }
  // GET `path` → (status, body); the test fails on a transport error.
  httplib::Result Get(const std::string& path, const httplib::Headers& headers = {}) {
    httplib::Result result = client_->Get(path.c_str(), headers);
    EXPECT_TRUE(result) << path << ": " << httplib::to_string(result.error());
    return result;
  }
  Json GetJson(const std::string& path) {
    httplib::Result r = Get(path);
    if (!r) return Json();
    EXPECT_EQ(r->status, 200) << path << ": " << r->body;
    EXPECT_EQ(r->get_header_value("Content-Type"), "application/json") << path;
    return Json::parse(r->body);
  }
  std::string TokenFile(const std::string& token, mode_t mode) {
    const std::string path = (dir_ / "token").string();
    std::ofstream(path) << token << "\n";
    chmod(path.c_str(), mode);
    return path;
  }

  fs::path dir_;
  std::string db_;
  std::unique_ptr<store::StoreWriter> writer_;
  std::unique_ptr<Dashboard> dashboard_;
  std::unique_ptr<httplib::Client> client_;
  int port_ = 0;
};

TEST_F(DashboardTest, EveryEndpointAnswers) {
  Start();
  httplib::Result page = Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_EQ(page->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_NE(page->body.find("<script src=\"/assets/dashboard.js\""), std::string::npos);
  // Served from the binary, with the headers that keep the page to itself.
  EXPECT_NE(page->get_header_value("Content-Security-Policy").find("default-src 'self'"),
            std::string::npos);
  EXPECT_EQ(page->get_header_value("X-Content-Type-Options"), "nosniff");
  EXPECT_EQ(page->get_header_value("X-Frame-Options"), "DENY");
  for (const auto& [path, type] : std::vector<std::pair<std::string, std::string>>{
           {"/assets/dashboard.js", "text/javascript; charset=utf-8"},
           {"/assets/dashboard.css", "text/css; charset=utf-8"},
           {"/assets/favicon.svg", "image/svg+xml"},
           {"/favicon.ico", "image/svg+xml"}}) {
    httplib::Result r = Get(path);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << path;
    EXPECT_EQ(r->get_header_value("Content-Type"), type) << path;
    EXPECT_GT(r->body.size(), 100u) << path;
  }
  // No asset refers to anything outside this server (no CDN).
  for (const char* asset : {"/", "/assets/dashboard.js", "/assets/dashboard.css"}) {
    const std::string body = Get(asset)->body;
    EXPECT_EQ(body.find("https://"), std::string::npos) << asset;
    EXPECT_EQ(body.find("src=\"http"), std::string::npos) << asset;
  }

  const Json info = GetJson("/api/info");
  EXPECT_EQ(info["store"], "mini.db");
  EXPECT_EQ(info["source"], "store");
  EXPECT_EQ(info["read_only"], true);

  const Json sweeps = GetJson("/api/sweeps");
  ASSERT_EQ(sweeps["sweeps"].size(), 1u);
  const Json& mini = sweeps["sweeps"][0];
  EXPECT_EQ(mini["name"], "mini");
  EXPECT_EQ(mini["jobs"]["total"], 9);
  EXPECT_EQ(mini["jobs"]["done"], 4);
  EXPECT_EQ(mini["jobs"]["running"], 1);
  EXPECT_EQ(mini["jobs"]["queued"], 3);
  EXPECT_EQ(mini["jobs"]["failed"], 1);
  // Done 4 × 6 + running 3 of 6 + queued 3 × 0 of 6; the failed job counts in neither.
  EXPECT_EQ(mini["iterations"]["done"], 4 * 6 + 3);
  EXPECT_EQ(mini["iterations"]["total"], 8 * 6);
  EXPECT_EQ(mini["last_iteration_ms"], kT0 + 2'000 + kIterations);

  const Json sweep = GetJson("/api/sweep?name=mini");
  ASSERT_EQ(sweep["experiments"].size(), 3u);
  EXPECT_EQ(sweep["experiments"][0]["paper"], "E1/E8");
  EXPECT_EQ(sweep["experiments"][0]["iterations"], 6);
  ASSERT_EQ(sweep["figures"].size(), 2u);
  EXPECT_EQ(sweep["figures"][1]["kinds"], Json({"distance", "unstable"}));
  EXPECT_EQ(sweep["figures"][1]["iterations"], Json({1, 6}));
  EXPECT_EQ(sweep["text"], kSweepText);

  const Json matrix = GetJson("/api/matrix?sweep=mini");
  EXPECT_EQ(matrix["seeds"], Json({0, 1, 2}));
  ASSERT_EQ(matrix["cells"].size(), 9u);
  std::map<std::string, Json> cells;
  for (const Json& c : matrix["cells"]) {
    cells[c["experiment"].get<std::string>() + "/" + std::to_string(c["seed"].get<int>())] = c;
  }
  EXPECT_EQ(cells["CTRL/2"]["state"], "done");
  EXPECT_EQ(cells["CTRL/2"]["iteration"], 6);
  EXPECT_EQ(cells["RAND/1"]["state"], "running");
  EXPECT_EQ(cells["RAND/1"]["iteration"], 3);
  EXPECT_EQ(cells["RAND/1"]["iterations"], 6);
  EXPECT_EQ(cells["RAND/1"]["worker"], "w1");
  EXPECT_EQ(cells["RAND/2"]["state"], "failed");
  EXPECT_NE(cells["RAND/2"]["error"].get<std::string>().find("NaN in the C-step"),
            std::string::npos);
  EXPECT_EQ(cells["IDLE/0"]["state"], "queued");
  EXPECT_EQ(cells["CTRL/0"]["job_id"], Hex(0, 0));

  for (const char* metric :
       {"cost", "policy_cost", "test_cost", "unstable", "policy_unstable", "test_unstable"}) {
    const Json curves =
        GetJson(std::string("/api/curves?sweep=mini&experiment=CTRL&metric=") + metric);
    EXPECT_EQ(curves["points"].size(), 6u) << metric;
    EXPECT_EQ(curves["jobs"], 3) << metric;
  }
  const Json distance =
      GetJson("/api/curves?sweep=mini&experiment=CTRL&metric=distance&iteration=6");
  EXPECT_EQ(distance["points"].size(), 10u);
  EXPECT_EQ(distance["points"][0]["count"],
            18);  // 6 sample curves × 3 seeds; the policy curve is not pooled

  for (const char* kind :
       {"kind=cost&group=f1", "kind=unstable&group=f2", "kind=distance&group=f2"}) {
    httplib::Result svg = Get(std::string("/api/figure.svg?sweep=mini&") + kind);
    ASSERT_TRUE(svg);
    EXPECT_EQ(svg->status, 200) << kind << svg->body;
    EXPECT_EQ(svg->get_header_value("Content-Type"), "image/svg+xml");
    EXPECT_EQ(svg->body.rfind("<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"gps-figure\"", 0),
              0u);
    httplib::Result csv = Get(std::string("/api/figure.csv?sweep=mini&") + kind);
    ASSERT_TRUE(csv);
    EXPECT_EQ(csv->status, 200);
    EXPECT_EQ(csv->get_header_value("Content-Type"), "text/csv; charset=utf-8");
    EXPECT_NE(csv->get_header_value("Content-Disposition").find("attachment; filename=\"mini-f"),
              std::string::npos);
  }
  // The group title is escaped in the figure.
  EXPECT_NE(Get("/api/figure.svg?sweep=mini&group=f1&kind=cost")
                ->body.find("Cost &lt;&amp;&gt; &quot;quoted&quot;"),
            std::string::npos);
  // Running jobs included on request: RAND's iteration 1 then pools two seeds, else one.
  const Json done = GetJson("/api/curves?sweep=mini&experiment=RAND&metric=cost");
  const Json all = GetJson("/api/curves?sweep=mini&experiment=RAND&metric=cost&runs=all");
  EXPECT_EQ(done["points"][0]["seeds"], 1);
  EXPECT_EQ(all["points"][0]["seeds"], 2);
  EXPECT_EQ(all["jobs"], 2);

  const Json job = GetJson("/api/job?id=" + Hex(1, 1));
  EXPECT_EQ(job["state"], "running");
  EXPECT_EQ(job["experiment"], "RAND");
  EXPECT_EQ(job["seed"], 1);
  EXPECT_EQ(job["iterations_per_job"], 6);
  ASSERT_EQ(job["attempts"].size(), 1u);
  EXPECT_EQ(job["attempts"][0]["worker"], "w1");
  EXPECT_EQ(job["attempts"][0]["host"], "host-1");
  EXPECT_EQ(job["attempts"][0]["software_version"], "v-test");
  EXPECT_EQ(job["attempts"][0]["iterations"], 3);
  ASSERT_EQ(job["iterations"].size(), 3u);
  const Json& it2 = job["iterations"][1];
  EXPECT_EQ(it2["iteration"], 2);
  EXPECT_EQ(it2["sample_count"], 6);
  EXPECT_EQ(it2["sample_cost"]["count"], 5);  // one NaN left out
  EXPECT_EQ(it2["conditions"][1]["c_step_status"], "constraint_inactive");
  EXPECT_EQ(it2["conditions"][0]["eta"], 4.0);
  EXPECT_EQ(it2["phase_seconds"][0], Json({"sampling", 0.5}));
  // The global policy's variance, per action dimension and as the table's mean.
  ASSERT_EQ(it2["policy_variance"].size(), 4u);
  EXPECT_DOUBLE_EQ(it2["policy_variance"][3].get<double>(), 0.2);
  EXPECT_DOUBLE_EQ(it2["policy_variance_mean"].get<double>(), 0.125);
  EXPECT_EQ(it2["conditions"][0]["sample_unstable"].size(), 3u);
  EXPECT_TRUE(job["iterations"][0]["actual_improvement"].is_null());  // NaN → null
  EXPECT_EQ(GetJson("/api/job?id=" + Hex(1, 2))["error"].get<std::string>().find(
                "attempt 1 on w1: failed: NaN"),
            0u);

  const Json workers = GetJson("/api/workers");
  EXPECT_EQ(workers["source"], "store");
  ASSERT_EQ(workers["workers"].size(), 1u);
  EXPECT_EQ(workers["workers"][0]["name"], "w1");
  EXPECT_EQ(workers["workers"][0]["software_version"], "v-test");
  EXPECT_EQ(workers["workers"][0]["jobs"], Json({Hex(1, 1)}));
  ASSERT_EQ(workers["leases"].size(), 1u);
  EXPECT_EQ(workers["leases"][0]["experiment"], "RAND");
  EXPECT_EQ(workers["leases"][0]["iteration"], 3);
  EXPECT_EQ(workers["leases"][0]["lease_deadline_ms"], kT0 + 60'000);

  // HEAD is a GET without the body.
  httplib::Result head = client_->Head("/api/sweeps");
  ASSERT_TRUE(head);
  EXPECT_EQ(head->status, 200);
  EXPECT_TRUE(head->body.empty());
}

// The same store through `gpsfarm report`'s code (WriteReport on FromStoreRuns of CompletedRuns)
// and through the dashboard's API: every number of iterations.csv and distances.csv is the
// dashboard's.
TEST_F(DashboardTest, DashboardNumbersEqualTheReportsForTheSameStore) {
  Start();
  std::unique_ptr<store::StoreReader> reader;
  ASSERT_TRUE(store::StoreReader::Open(db_, &reader).ok());
  report::ReportInput input;
  input.sweep = config::LoadSweepText(kSweepText, "mini.yaml");
  std::vector<store::CompletedRun> runs;
  ASSERT_TRUE(reader->CompletedRuns("mini", "", true, &runs).ok());
  input.experiments = report_input::FromStoreRuns(input.sweep, runs);
  input.options.figures = false;
  std::ostringstream err;
  const fs::path out = dir_ / "report";
  ASSERT_TRUE(report::WriteReport(input, out.string(), err).ok()) << err.str();

  const auto iterations = ReadCsv(ReadBytes(out / "iterations.csv"));
  ASSERT_GT(iterations.size(), 1u);
  std::map<std::string, int> column;
  for (std::size_t c = 0; c < iterations[0].size(); ++c)
    column[iterations[0][c]] = static_cast<int>(c);
  std::map<std::string, Json> curves;  // by experiment/metric
  int compared = 0;
  for (std::size_t r = 1; r < iterations.size(); ++r) {
    const auto& row = iterations[r];
    const std::string experiment = row[column["experiment"]];
    const int iteration = std::stoi(row[column["iteration"]]);
    for (const char* metric : {"cost", "policy_cost", "test_cost", "unstable"}) {
      const std::string key = experiment + "/" + metric;
      if (!curves.count(key)) {
        curves[key] =
            GetJson("/api/curves?sweep=mini&experiment=" + experiment + "&metric=" + metric);
      }
      const Json* point = nullptr;
      for (const Json& p : curves[key]["points"]) {
        if (p["iteration"] == iteration) point = &p;
      }
      ASSERT_NE(point, nullptr) << key << " iteration " << iteration;
      EXPECT_EQ(std::to_string((*point)["seeds"].get<int>()), row[column["seeds"]]) << key;
      const std::string where = key + " iteration " + std::to_string(iteration);
      if (std::string(metric) == "cost") {
        ExpectSameNumber(row[column["cost_median"]], (*point)["median"], where + " median");
        ExpectSameNumber(row[column["cost_lower"]], (*point)["lower"], where + " lower");
        ExpectSameNumber(row[column["cost_upper"]], (*point)["upper"], where + " upper");
        ExpectSameNumber(row[column["env_samples_per_run"]], (*point)["env_samples_per_run"],
                         where);
      } else if (std::string(metric) == "unstable") {
        EXPECT_EQ(std::to_string((*point)["trajectories"].get<int>()), row[column["samples"]])
            << where;
        EXPECT_EQ(std::to_string((*point)["unstable"].get<int>()), row[column["unstable"]])
            << where;
        ExpectSameNumber(row[column["unstable_percent"]], (*point)["percent"], where);
      } else {
        const std::string prefix =
            std::string(metric) == "policy_cost" ? "policy_cost_" : "test_cost_";
        for (const char* stat : {"median", "lower", "upper"}) {
          ExpectSameNumber(row[column[prefix + stat]], (*point)[stat], where + " " + stat);
        }
      }
      ++compared;
    }
  }
  EXPECT_EQ(compared, 4 * (6 + 6));  // CTRL and RAND, six iterations each; IDLE has no data

  // distances.csv: the iterations of the distance figure (1 and 6) of both experiments.
  const auto distances = ReadCsv(ReadBytes(out / "distances.csv"));
  ASSERT_EQ(distances.size(), 1u + 2 * 2 * 10);
  for (std::size_t r = 1; r < distances.size(); ++r) {
    const auto& row = distances
        [r];  // experiment,paper,iteration,time_step,time_s,trajectories,median,lower,upper
    const std::string key = row[0] + "/distance/" + row[2];
    if (!curves.count(key)) {
      curves[key] = GetJson("/api/curves?sweep=mini&experiment=" + row[0] +
                            "&metric=distance&iteration=" + row[2]);
    }
    const Json& point = curves[key]["points"][std::stoi(row[3])];
    EXPECT_EQ(std::to_string(point["count"].get<int>()), row[5]) << key;
    ExpectSameNumber(row[4], point["time_s"], key + " time");
    ExpectSameNumber(row[6], point["median"], key + " median");
    ExpectSameNumber(row[7], point["lower"], key + " lower");
    ExpectSameNumber(row[8], point["upper"], key + " upper");
  }

  // The figures' CSV (the page's "CSV of this figure") carries the report's rollouts of each row's
  // iteration: cost and unstable as iterations.csv, distance as distances.csv (whose panels'
  // rollouts count every iteration before them, not only the panels' curves).
  std::map<std::string, std::string> rollouts;  // "experiment/iteration" -> the report's cell
  for (std::size_t r = 1; r < iterations.size(); ++r) {
    rollouts[iterations[r][column["experiment"]] + "/" + iterations[r][column["iteration"]]] =
        iterations[r][column["rollouts"]];
  }
  for (std::size_t r = 1; r < distances.size(); ++r)
    EXPECT_EQ(distances[r].back(), rollouts[distances[r][0] + "/" + distances[r][2]]);
  for (const char* kind :
       {"group=f1&kind=cost", "group=f2&kind=unstable", "group=f2&kind=distance"}) {
    httplib::Result csv = Get(std::string("/api/figure.csv?sweep=mini&") + kind);
    ASSERT_TRUE(csv);
    ASSERT_EQ(csv->status, 200) << kind << csv->body;
    const auto rows = ReadCsv(csv->body);
    ASSERT_GT(rows.size(), 1u) << kind;
    ASSERT_EQ(rows[0].back(), "rollouts") << kind;
    const std::size_t at = static_cast<std::size_t>(
        std::find(rows[0].begin(), rows[0].end(), "iteration") - rows[0].begin());
    for (std::size_t r = 1; r < rows.size(); ++r) {
      // The series title is the legend: the experiment with its paper codes.
      const std::string experiment = rows[r][0].substr(0, rows[r][0].find(' '));
      const std::string key = experiment + "/" + rows[r][at];
      ASSERT_TRUE(rollouts.count(key)) << kind << " " << key;
      EXPECT_EQ(rows[r].back(), rollouts[key]) << kind << " " << key;
    }
  }
}

TEST_F(DashboardTest, TheStoreFileKeepsItsBytesThroughADashboardSession) {
  writer_.reset();  // closed: the file alone holds everything, nothing in a WAL
  const std::string before = ReadBytes(db_);
  Start();
  for (const char* path :
       {"/", "/api/info", "/api/live", "/api/sweeps", "/api/sweep?name=mini",
        "/api/matrix?sweep=mini", "/api/curves?sweep=mini&experiment=RAND&metric=cost&runs=all",
        "/api/figure.svg?sweep=mini&group=f2&kind=distance",
        "/api/figure.csv?sweep=mini&group=f1&kind=cost", "/api/job?id=d000000100000001",
        "/api/workers", "/api/nothing", "/api/matrix?sweep=absent"}) {
    ASSERT_TRUE(Get(path)) << path;
  }
  dashboard_.reset();
  EXPECT_EQ(ReadBytes(db_), before);
  // SQLite may create the WAL reader's companion files; nothing is written into them.
  if (fs::exists(db_ + "-wal")) {
    EXPECT_EQ(fs::file_size(db_ + "-wal"), 0u);
  }
}

TEST_F(DashboardTest, AnIterationStoredMeanwhileChangesTheRevisionAndTheMatrix) {
  Start();
  const Json before = GetJson("/api/live");
  EXPECT_EQ(GetJson("/api/live")["store_revision"], before["store_revision"]);
  httplib::Result matrix = Get("/api/matrix?sweep=mini");
  ASSERT_TRUE(matrix);
  // An unchanged reply is not sent again.
  const std::string etag = matrix->get_header_value("ETag");
  ASSERT_FALSE(etag.empty());
  httplib::Result again = Get("/api/matrix?sweep=mini", {{"If-None-Match", etag}});
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 304);

  // Iteration 4 of RAND: the done seed only, until the running one reaches it.
  EXPECT_EQ(
      GetJson("/api/curves?sweep=mini&experiment=RAND&metric=cost&runs=all")["points"][3]["seeds"],
      1);
  Append(1, 1, 4, 4);  // the coordinator stores RAND seed 1's iteration 4
  EXPECT_NE(GetJson("/api/live")["store_revision"], before["store_revision"]);
  httplib::Result changed = Get("/api/matrix?sweep=mini", {{"If-None-Match", etag}});
  ASSERT_TRUE(changed);
  EXPECT_EQ(changed->status, 200);
  for (const Json& c : Json::parse(changed->body)["cells"]) {
    if (c["experiment"] == "RAND" && c["seed"] == 1) {
      EXPECT_EQ(c["iteration"], 4);
    }
  }
  EXPECT_EQ(
      GetJson("/api/curves?sweep=mini&experiment=RAND&metric=cost&runs=all")["points"][3]["seeds"],
      2);
  EXPECT_EQ(GetJson("/api/curves?sweep=mini&experiment=RAND&metric=cost")["points"][3]["seeds"], 1);
}

TEST_F(DashboardTest, BadRequestsGetClearErrors) {
  Start();
  const auto expect = [&](const std::string& path, int status, const std::string& message) {
    httplib::Result r = Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, status) << path << ": " << r->body;
    EXPECT_NE(r->body.find(message), std::string::npos) << path << ": " << r->body;
  };
  expect("/nothing/here", 404, "no such page");
  expect("/assets/missing.js", 404, "no such file");
  expect("/api/nothing", 404, "no such endpoint");
  expect("/api/matrix", 400, "missing parameter 'sweep'");
  expect("/api/matrix?sweep=absent", 404, "no sweep named 'absent'");
  expect("/api/matrix?sweep=mini&sweep=other", 400, "given twice");
  expect("/api/matrix?sweep=mini&colour=red", 400, "unknown parameter 'colour'");
  expect("/api/sweeps?x=1", 400, "takes none");
  expect("/api/curves?sweep=mini&experiment=CTRL&metric=speed", 400, "expected one of");
  expect("/api/curves?sweep=mini&experiment=NOPE&metric=cost", 404, "no experiment 'NOPE'");
  expect("/api/curves?sweep=mini&experiment=CTRL&metric=distance", 400, "needs 'iteration'");
  expect("/api/curves?sweep=mini&experiment=CTRL&metric=distance&iteration=0", 400,
         "integer in [1,");
  expect("/api/curves?sweep=mini&experiment=CTRL&metric=distance&iteration=1x", 400, "integer");
  expect("/api/figure.svg?sweep=mini&group=f1&kind=distance", 400, "has no distance figure");
  expect("/api/figure.svg?sweep=mini&group=f9&kind=cost", 404, "no figure group 'f9'");
  expect("/api/figure.svg?sweep=mini&group=f2&kind=distance&iterations=1,2,3,4,5,6,7", 400,
         "at most 6");
  expect("/api/figure.svg?sweep=mini&group=f2&kind=distance&policy=1", 400,
         "for cost and unstable");
  expect("/api/job?id=xyz", 400, "hexadecimal job id");
  expect("/api/job?id=ffffffffffffffff", 404, "no job");
  expect("/api/job?id=" + Hex(0, 0) + "&attempt=7", 404, "no attempt 7");
  expect("/?view=x", 400, "no query parameters");
  expect("/api/matrix?sweep=" + std::string(300, 'a'), 400, "too long");
  // A huge query string is refused before any handler.
  expect("/api/matrix?sweep=" + std::string(5000, 'a'), 414, "longer than");
  // Nothing writes: every other method is refused.
  for (const char* method : {"POST", "PUT", "DELETE", "PATCH", "OPTIONS"}) {
    httplib::Request request;
    request.method = method;
    request.path = "/api/sweeps";
    request.body = "x";
    httplib::Result r = client_->send(request);
    ASSERT_TRUE(r) << method;
    EXPECT_EQ(r->status, 405) << method;
    EXPECT_EQ(r->get_header_value("Allow"), "GET, HEAD") << method;
  }
  // DNS rebinding: a loopback dashboard answers loopback names only.
  httplib::Result rebound = Get("/api/sweeps", {{"Host", "attacker.example:8080"}});
  ASSERT_TRUE(rebound);
  EXPECT_EQ(rebound->status, 403);
  for (const char* host : {"localhost:9999", "127.0.0.1", "[::1]:8080"}) {
    httplib::Result ok = Get("/api/info", {{"Host", host}});
    ASSERT_TRUE(ok);
    EXPECT_EQ(ok->status, 200) << host;
  }
}

TEST_F(DashboardTest, ASlowClientNeitherStallsOthersNorStaysForever) {
  Start();
  const int slow = socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(slow, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port_));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(connect(slow, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
  // Half a request, then silence.
  const std::string partial = "GET /api/sweeps HTTP/1.1\r\nHost: 127.0.0.1\r\n";
  ASSERT_EQ(send(slow, partial.data(), partial.size(), 0), static_cast<ssize_t>(partial.size()));
  // Meanwhile everybody else is served.
  for (int i = 0; i < 5; ++i) EXPECT_EQ(GetJson("/api/live").count("store_revision"), 1u);
  // The server gives up on the slow one (read timeout): a 400 or a closed connection, within a
  // bounded wait.
  timeval wait{15, 0};
  setsockopt(slow, SOL_SOCKET, SO_RCVTIMEO, &wait, sizeof wait);
  char buffer[512];
  const ssize_t got = recv(slow, buffer, sizeof buffer - 1, 0);
  ASSERT_GE(got, 0) << "the server kept the slow connection open for 15 s";
  if (got > 0) {
    buffer[got] = '\0';
    EXPECT_EQ(std::string(buffer).rfind("HTTP/1.1 400", 0), 0u) << buffer;
  }
  close(slow);
}

// Connects to the dashboard and waits at most `wait_ms` for the handshake; the socket, or -1.
int ConnectWithin(int port, int wait_ms) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0) return fd;
  pollfd p{fd, POLLOUT, 0};
  int error = 0;
  socklen_t length = sizeof error;
  if (poll(&p, 1, wait_ms) == 1 && getsockopt(fd, SOL_SOCKET, SO_ERROR, &error, &length) == 0 &&
      error == 0) {
    return fd;
  }
  close(fd);
  return -1;
}

// File descriptors open in this process (the in-process server's sockets among them).
int OpenDescriptors() {
  int n = 0;
  for (const auto& entry : fs::directory_iterator("/proc/self/fd")) n += entry.is_symlink() ? 1 : 0;
  return n;
}

// Idle connections, more than the server's limit of 256: the server holds at most 256 of them
// (the rest are closed at once or wait in the kernel's listen backlog), so a coordinator hosting
// the dashboard keeps its file descriptors for the farm; each idle one is closed once its request
// is 5 s overdue, and then the server answers again.
TEST_F(DashboardTest, AFloodOfIdleConnectionsIsBoundedAndPassesOver) {
  Start();
  ASSERT_EQ(GetJson("/api/info")["store"], "mini.db");
  constexpr int kFlood = 300;
  const int before = OpenDescriptors();
  std::vector<int> established;
  for (int i = 0; i < kFlood; ++i) {
    if (const int fd = ConnectWithin(port_, 100); fd >= 0) established.push_back(fd);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // let the server accept them
  const int held_by_server = OpenDescriptors() - before - static_cast<int>(established.size());
  EXPECT_LE(held_by_server, 256 + 4) << "the server took every idle connection";
  // Every idle connection is closed by the server within a bounded wait (5 s overdue, or at once
  // beyond the limit).
  std::vector<bool> closed(established.size(), false);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  std::size_t still_open = established.size();
  while (still_open > 0 && std::chrono::steady_clock::now() < deadline) {
    still_open = 0;
    for (std::size_t i = 0; i < established.size(); ++i) {
      if (closed[i]) continue;
      char byte = 0;
      const ssize_t n = recv(established[i], &byte, 1, MSG_DONTWAIT);
      if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK)) {
        closed[i] = true;
      } else {
        ++still_open;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(still_open, 0u) << "idle connections still open after 30 s";
  for (int fd : established) close(fd);
  client_->set_read_timeout(60, 0);
  client_->set_connection_timeout(60, 0);
  EXPECT_EQ(GetJson("/api/info")["store"], "mini.db");
}

TEST_F(DashboardTest, NonLoopbackNeedsATokenOrInsecure) {
  DashboardOptions options;
  options.db_path = db_;
  options.http = "0.0.0.0:0";
  std::unique_ptr<Dashboard> refused;
  Status s = Dashboard::Start(options, &refused);
  EXPECT_EQ(s.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(s.message().find("not a loopback address"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("--token-file"), std::string::npos) << s.message();

  options.token_file = TokenFile("0123456789abcdef0123", 0644);
  s = Dashboard::Start(options, &refused);
  EXPECT_NE(s.message().find("readable by others"), std::string::npos) << s.message();
  options.token_file = TokenFile("short", 0600);
  s = Dashboard::Start(options, &refused);
  EXPECT_NE(s.message().find("at least 16"), std::string::npos) << s.message();

  options.token_file.clear();
  options.insecure = true;
  s = Dashboard::Start(options, &refused);
  EXPECT_TRUE(s.ok()) << s.ToString();
  refused.reset();

  for (const char* bad : {"8080", "localhost", "example.org:80", "127.0.0.1:70000", "::1:80",
                          "[::1]", "127.0.0.1:-1"}) {
    options.http = bad;
    EXPECT_EQ(Dashboard::Start(options, &refused).code(), Status::Code::kInvalidArgument) << bad;
  }
}

TEST_F(DashboardTest, WithATokenEveryRequestMustCarryIt) {
  const std::string token = "s3cret-token-0123456789";
  DashboardOptions options;
  options.token_file = TokenFile(token, 0600);
  Start(options);
  for (const char* path : {"/", "/assets/dashboard.js", "/api/sweeps", "/api/nothing"}) {
    httplib::Result r = Get(path);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 401) << path;
    EXPECT_EQ(r->body.find("mini"), std::string::npos) << path;
  }
  EXPECT_EQ(Get("/api/sweeps", {{"Authorization", "Bearer wrong-token-0123456789"}})->status, 401);
  EXPECT_EQ(Get("/api/sweeps", {{"Authorization", "Bearer " + token + "x"}})->status, 401);
  EXPECT_EQ(Get("/api/sweeps", {{"Authorization", "Bearer " + token}})->status, 200);
  EXPECT_EQ(Get("/api/sweeps", {{"Cookie", "a=b; gpsfarm_token=" + token}})->status, 200);
  EXPECT_EQ(Get("/api/sweeps", {{"Cookie", "gpsfarm_token=nope"}})->status, 401);
  // The browser's first visit: /?token=… sets the cookie and sends it to a clean address.
  httplib::Result first = Get("/?token=" + token);
  ASSERT_TRUE(first);
  EXPECT_EQ(first->status, 303);
  EXPECT_EQ(first->get_header_value("Location"), "/");
  EXPECT_EQ(first->get_header_value("Set-Cookie"),
            "gpsfarm_token=" + token + "; Path=/; HttpOnly; SameSite=Strict");
  EXPECT_EQ(Get("/?token=wrong")->status, 401);
  // A token dashboard answers any Host (the token, not the name, is the guard).
  EXPECT_EQ(Get("/api/info", {{"Host", "farm.example:8080"}, {"Authorization", "Bearer " + token}})
                ->status,
            200);
}

TEST_F(DashboardTest, InsideACoordinatorTheWorkersAreLive) {
  auto live = std::make_shared<LiveFarm>();
  DashboardOptions options;
  options.live = live;
  Start(options);
  EXPECT_EQ(GetJson("/api/info")["source"], "coordinator");
  EXPECT_EQ(GetJson("/api/live")["farm_revision"], 0);
  FarmSnapshot snapshot;
  snapshot.taken_ms = kT0 + 10'000;
  snapshot.endpoint = "tcp://127.0.0.1:5555";
  snapshot.lease_ms = 60'000;
  snapshot.running = 1;
  snapshot.workers.push_back({"w1", "host-1", "v-live", "", 2, false, kT0 + 9'500, {Hex(1, 1)}});
  snapshot.leases.push_back({Hex(1, 1), 1, "w1", 4, kT0 + 69'500});
  live->Publish(snapshot);
  EXPECT_EQ(GetJson("/api/live")["farm_revision"], 1);
  const Json workers = GetJson("/api/workers");
  EXPECT_EQ(workers["source"], "coordinator");
  EXPECT_EQ(workers["endpoint"], "tcp://127.0.0.1:5555");
  ASSERT_EQ(workers["workers"].size(), 1u);
  EXPECT_EQ(workers["workers"][0]["software_version"], "v-live");
  EXPECT_EQ(workers["workers"][0]["last_seen_ms"], kT0 + 9'500);
  ASSERT_EQ(workers["leases"].size(), 1u);
  EXPECT_EQ(workers["leases"][0]["iteration"], 4);  // from the heartbeat, ahead of the store's 3
  EXPECT_EQ(workers["leases"][0]["lease_deadline_ms"], kT0 + 69'500);
  EXPECT_EQ(workers["leases"][0]["experiment"], "RAND");
  live->Publish(snapshot);
  EXPECT_EQ(GetJson("/api/live")["farm_revision"], 2);
}

TEST(HttpAddressTest, ParsesHostAndPortAndKnowsLoopback) {
  HttpAddress a;
  ASSERT_TRUE(ParseHttpAddress("127.0.0.1:8080", &a).ok());
  EXPECT_EQ(a.host, "127.0.0.1");
  EXPECT_EQ(a.port, 8080);
  EXPECT_TRUE(a.loopback());
  ASSERT_TRUE(ParseHttpAddress("[::1]:0", &a).ok());
  EXPECT_EQ(a.host, "::1");
  EXPECT_TRUE(a.loopback());
  EXPECT_EQ(a.ToString(), "[::1]:0");
  ASSERT_TRUE(ParseHttpAddress("127.8.9.10:1", &a).ok());
  EXPECT_TRUE(a.loopback());
  ASSERT_TRUE(ParseHttpAddress("localhost:80", &a).ok());
  EXPECT_TRUE(a.loopback());
  ASSERT_TRUE(ParseHttpAddress("0.0.0.0:8080", &a).ok());
  EXPECT_FALSE(a.loopback());
  ASSERT_TRUE(ParseHttpAddress("192.168.1.5:8080", &a).ok());
  EXPECT_FALSE(a.loopback());
  EXPECT_NE(ParseHttpAddress("host:80", &a).message().find("IPv4 address or localhost"),
            std::string::npos);
}

}  // namespace
}  // namespace gps::dashboard
