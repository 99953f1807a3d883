// Dashboard benchmark: server time of the completion matrix and of one figure group's
// curves on a store holding the whole thesis sweep.
//
// By default it builds that store first, synthetic but with the thesis's shapes: the 19 experiments
// and figure groups of sweeps/thesis.yaml x 5 seeds = 95 jobs x 50 iterations, each iteration with
// M·N = 4·5 sample costs, 4 global-policy and 8 held-out costs, 4 conditions, 9 phases and 32
// distance curves of T = 80 steps (74 rows, as the coordinator stores them). --db PATH measures an
// existing store instead (open read-only; a copy of runs/reproduction.db, say).
//
// Each request is timed as the server reports it (the Server-Timing header: the model's work, no
// HTTP), in three states:
//   cold          the first request of a freshly started dashboard (its caches empty; the OS page
//                 cache warm), median over --fresh restarts;
//   warm          the same request again, nothing changed (the reply cache), median of 20;
//   after commit  the same request after another connection committed to the store, as during a
//                 sweep (replies recomputed, per-job caches still valid), median of 20.
//
// Run: ./build/tests/bench/dashboard_bench [--db PATH --sweep NAME] [--fresh 5]
// (figure groups: --cost-group fig9, --unstable-group fig11, --distance-group fig10, the thesis's
// largest: six experiments each)

#include <httplib.h>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "gps/config/sweep.h"
#include "gps/dashboard/dashboard.h"
#include "gps/store/reader.h"
#include "gps/store/writer.h"

#ifndef GPS_SOURCE_DIR
#define GPS_SOURCE_DIR "."
#endif

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using gps::store::TimeMs;

constexpr int kIterations = 50;
constexpr int kConditions = 4;  // M
constexpr int kSamples = 5;     // N per condition
constexpr int kHeldOut = 8;
constexpr int kSteps = 80;  // T
constexpr const char* kPhases[] = {"setup",     "sample", "cost",   "dynamics", "policy_fit",
                                   "step_size", "c_step", "s_step", "evaluate"};

void Check(const gps::Status& s, const std::string& what) {
  if (!s.ok()) throw std::runtime_error(what + ": " + s.ToString());
}

std::vector<double> Curve(std::mt19937& rng, double settle) {
  std::uniform_real_distribution<double> start(0.5, 3.5);
  std::normal_distribution<double> noise(0.0, 0.01);
  const double d0 = start(rng);
  std::vector<double> curve(kSteps);
  for (int t = 0; t < kSteps; ++t)
    curve[t] = std::abs(d0 * std::exp(-t / settle) + noise(rng)) + 0.01;
  return curve;
}

// An iteration of experiment `e` with the thesis's shapes; costs fall with the iteration.
gps::farm::IterationResult Iteration(std::mt19937& rng, int e, int iteration) {
  std::lognormal_distribution<double> spread(0.0, 0.4);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double level = (1.0 + 0.3 * e) * (0.2 + 0.8 * std::exp(-iteration / 12.0));
  const double settle = 10.0 + 20.0 * std::exp(-iteration / 10.0);
  gps::farm::IterationResult r;
  r.set_iteration(iteration);
  r.set_sampler("sub");
  r.set_anchor(iteration > 10 ? "global" : "sub");
  for (int c = 0; c < kConditions; ++c) {
    gps::farm::ConditionResult* cr = r.add_conditions();
    for (int i = 0; i < kSamples; ++i) {
      cr->add_sample_cost(level * spread(rng));
      cr->add_sample_unstable(unit(rng) < 0.02);
      const std::vector<double> curve = Curve(rng, settle);
      cr->add_sample_distance()->mutable_distance_m()->Add(curve.begin(), curve.end());
    }
    cr->set_policy_cost(level * spread(rng));
    cr->set_policy_unstable(false);
    const std::vector<double> policy = Curve(rng, settle);
    cr->mutable_policy_distance()->mutable_distance_m()->Add(policy.begin(), policy.end());
    cr->set_epsilon(8.0);
    cr->set_eta(10 * unit(rng));
    cr->set_kl(7.5 + unit(rng));
    cr->set_step_mult(1.0);
    cr->set_predicted_improvement(10 * unit(rng));
    cr->set_actual_improvement(10 * unit(rng));
    cr->set_predicted_cost(level * 80);
    cr->set_dual_converged(true);
    cr->set_dual_iterations(7);
    cr->set_pd_fixes(0);
    cr->set_dynamics_repairs(0);
    cr->set_c_step_status("converged");
  }
  for (int h = 0; h < kHeldOut; ++h) {
    gps::farm::HeldOutResult* t = r.add_test();
    t->set_cost(1.2 * level * spread(rng));
    t->set_unstable(false);
    const std::vector<double> curve = Curve(rng, settle);
    t->mutable_distance()->mutable_distance_m()->Add(curve.begin(), curve.end());
  }
  r.set_s_step(true);
  r.set_catch_up_s_step(false);
  r.set_s_step_loss_before(2.0);
  r.set_s_step_loss_after(1.5);
  for (int u = 0; u < 4; ++u) r.add_policy_variance(0.1 * unit(rng));
  for (const char* phase : kPhases) {
    gps::farm::PhaseSeconds* p = r.add_seconds();
    p->set_phase(phase);
    p->set_seconds(unit(rng));
  }
  return r;
}

// The thesis sweep's experiments x 5 seeds, every job done with 50 iterations.
void BuildThesisStore(const std::string& db, const std::string& sweep_path) {
  std::ifstream in(sweep_path);
  std::ostringstream text;
  text << in.rdbuf();
  const gps::config::Sweep sweep = gps::config::LoadSweepText(text.str(), sweep_path);
  std::unique_ptr<gps::store::StoreWriter> store;
  Check(gps::store::StoreWriter::Open(db, {}, &store), "opening " + db);
  gps::store::SweepSubmission submission;
  submission.name = sweep.name;
  submission.file_text = text.str();
  submission.spec_hash = "bench";
  for (const gps::config::Job& job : sweep.Jobs()) {
    const auto index = static_cast<std::size_t>(job.experiment_index);
    if (submission.experiments.size() <= index) submission.experiments.resize(index + 1);
    gps::store::ExperimentSubmission& e = submission.experiments[index];
    e.name = job.experiment;
    e.config_text = "bench " + e.name;
    e.config_hash = "bench " + e.name;
    e.jobs.push_back({job.job_id, static_cast<std::int64_t>(job.seed)});
  }
  const TimeMs t0 = 1'700'000'000'000;
  gps::store::AddSweepResult added;
  Check(store->AddSweep(submission, t0, &added), "adding the sweep");
  Check(store->TouchWorker("bench", "bench-host", 2, t0, "bench"), "worker");
  std::mt19937 rng(12);
  int jobs = 0;
  for (std::size_t e = 0; e < submission.experiments.size(); ++e) {
    for (const gps::store::JobSubmission& job : submission.experiments[e].jobs) {
      Check(store->Grant(job.job_id, 1, "bench", t0 + 60'000, t0), "grant");
      // In batches of ten, as a coordinator's group commits bring them.
      for (int first = 1; first <= kIterations; first += 10) {
        gps::store::IterationBatch batch{job.job_id, 1, {}};
        for (int i = first; i < first + 10; ++i) {
          batch.iterations.push_back(Iteration(rng, static_cast<int>(e), i));
        }
        gps::store::BatchOutcome outcome;
        Check(store->AppendIterations(batch, t0 + first, &outcome), "append");
      }
      Check(store->Complete(job.job_id, 1, t0 + 1'000), "complete");
      ++jobs;
    }
  }
  std::fprintf(stderr, "dashboard_bench: built %s: %d jobs x %d iterations\n", db.c_str(), jobs,
               kIterations);
}

struct Request {
  std::string label;
  std::string path;
};

double ServerMs(const httplib::Result& r, const std::string& path) {
  if (!r || r->status != 200) {
    throw std::runtime_error(path + ": " +
                             (r ? std::to_string(r->status) + " " + r->body.substr(0, 200)
                                : httplib::to_string(r.error())));
  }
  const std::string timing = r->get_header_value("Server-Timing");
  const std::size_t at = timing.find("dur=");
  if (at == std::string::npos) throw std::runtime_error(path + ": no Server-Timing");
  return std::stod(timing.substr(at + 4));
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

std::string Enc(const std::string& text) {
  std::string out;
  for (unsigned char c : text) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.') {
      out += static_cast<char>(c);
    } else {
      char buffer[4];
      std::snprintf(buffer, sizeof buffer, "%%%02X", c);
      out += buffer;
    }
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  // The thesis's largest figure groups: E7-E12 (figs. 9, 10, 11).
  std::string db, sweep_name = "thesis", cost_group = "fig9", unstable_group = "fig11",
                  distance_group = "fig10";
  std::string tmpdir = fs::temp_directory_path().string();
  int fresh = 5;
  CLI::App app{"Dashboard server time on the thesis sweep (prints a table)"};
  app.add_option("--db", db, "An existing store (read-only); default: build the synthetic one");
  app.add_option("--sweep", sweep_name, "Sweep to measure")->capture_default_str();
  app.add_option("--cost-group", cost_group, "Figure group with a cost figure")
      ->capture_default_str();
  app.add_option("--unstable-group", unstable_group, "Figure group with an unstable figure")
      ->capture_default_str();
  app.add_option("--distance-group", distance_group, "Figure group with a distance figure")
      ->capture_default_str();
  app.add_option("--fresh", fresh, "Fresh dashboards for the cold times")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--tmpdir", tmpdir, "Where the synthetic store goes")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  try {
    fs::path built;
    if (db.empty()) {
      built = fs::path(tmpdir) / ("dashboard_bench_" + std::to_string(::getpid()));
      fs::create_directories(built);
      db = (built / "thesis.db").string();
      BuildThesisStore(db, std::string(GPS_SOURCE_DIR) + "/sweeps/thesis.yaml");
    }
    // The group's experiments, for the per-experiment curves.
    std::vector<std::string> experiments;
    {
      std::unique_ptr<gps::store::StoreReader> store;
      Check(gps::store::StoreReader::Open(db, &store), "opening " + db);
      std::vector<std::pair<std::string, std::string>> texts;
      Check(store->SweepTexts(sweep_name, &texts), "sweep " + sweep_name);
      const gps::config::Sweep sweep = gps::config::LoadSweepText(texts.front().second, sweep_name);
      for (const gps::config::SweepFigure& f : sweep.figures) {
        if (f.name == cost_group) experiments = f.experiments;
      }
      if (experiments.empty()) throw std::runtime_error("no figure group " + cost_group);
    }
    const std::string s = Enc(sweep_name);
    std::vector<Request> requests = {
        {"matrix", "/api/matrix?sweep=" + s},
        {cost_group + " cost figure (SVG)",
         "/api/figure.svg?sweep=" + s + "&group=" + Enc(cost_group) + "&kind=cost"},
        {unstable_group + " unstable figure (SVG)",
         "/api/figure.svg?sweep=" + s + "&group=" + Enc(unstable_group) + "&kind=unstable"},
        {distance_group + " distance figure (SVG)",
         "/api/figure.svg?sweep=" + s + "&group=" + Enc(distance_group) + "&kind=distance"},
    };
    // "One figure group's curves": each experiment's cost curve as JSON, timed together.
    std::vector<std::string> curve_paths;
    for (const std::string& e : experiments) {
      curve_paths.push_back("/api/curves?sweep=" + s + "&experiment=" + Enc(e) + "&metric=cost");
    }

    // Entry i < requests.size() is requests[i]; the last entry is the group's curves as JSON.
    const std::size_t kinds = requests.size() + 1;
    std::vector<std::vector<double>> cold(kinds), warm(kinds), committed(kinds);
    gps::dashboard::DashboardOptions options;
    options.db_path = db;
    options.http = "127.0.0.1:0";
    // Another connection that commits between requests, as a coordinator does during a sweep
    // (a worker's last-seen time: it touches no job of the sweep). Only on the synthetic store.
    std::unique_ptr<gps::store::StoreWriter> writer;
    if (!built.empty()) Check(gps::store::StoreWriter::Open(db, {}, &writer), "writer");
    TimeMs tick = 1'800'000'000'000;
    auto time_one = [&](httplib::Client& client, std::size_t i) {
      if (i < requests.size()) return ServerMs(client.Get(requests[i].path), requests[i].path);
      double total = 0;
      for (const std::string& p : curve_paths) total += ServerMs(client.Get(p), p);
      return total;
    };
    for (int f = 0; f < fresh; ++f) {
      for (std::size_t i = 0; i < kinds; ++i) {
        // A fresh dashboard per request kind: the page's first look (after the matrix, which a
        // page always loads first).
        std::unique_ptr<gps::dashboard::Dashboard> dashboard;
        Check(gps::dashboard::Dashboard::Start(options, &dashboard), "starting the dashboard");
        const std::string url = dashboard->url();
        httplib::Client client("127.0.0.1", std::stoi(url.substr(url.rfind(':') + 1)));
        client.set_read_timeout(120, 0);
        if (i != 0) time_one(client, 0);
        cold[i].push_back(time_one(client, i));
        if (f == 0) {
          for (int r = 0; r < 20; ++r) warm[i].push_back(time_one(client, i));
          for (int r = 0; writer && r < 20; ++r) {
            Check(writer->TouchWorker("bench", "bench-host", 2, ++tick, "bench"), "commit");
            committed[i].push_back(time_one(client, i));
          }
        }
        dashboard->Stop();
      }
    }
    std::printf("dashboard_bench: %s, sweep %s; server time [ms] (Server-Timing), medians\n",
                db.c_str(), sweep_name.c_str());
    std::printf("%-44s %9s %9s %13s\n", "request", "cold", "warm", "after commit");
    auto row = [&](const std::string& label, std::size_t i) {
      char after[32] = "-";
      if (!committed[i].empty()) std::snprintf(after, sizeof after, "%.2f", Median(committed[i]));
      std::printf("%-44s %9.2f %9.2f %13s\n", label.c_str(), Median(cold[i]), Median(warm[i]),
                  after);
    };
    for (std::size_t i = 0; i < requests.size(); ++i) row(requests[i].label, i);
    row(cost_group + " curves, " + std::to_string(experiments.size()) + " experiments (JSON)",
        requests.size());
    writer.reset();
    if (!built.empty()) fs::remove_all(built);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dashboard_bench: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
