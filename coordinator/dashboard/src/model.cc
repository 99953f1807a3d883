#include "model.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>
#include <stdexcept>

#include "gps/base/version.h"
#include "gps/config/experiment.h"
#include "gps/farm/iteration.h"
#include "gps/report/figures.h"
#include "gps/report_input/from_store.h"

namespace gps::dashboard::internal {
namespace {

using Json = nlohmann::ordered_json;
using config::FigureKind;

// Bounds of what the API accepts: enough for any sweep, small enough that no request can make the
// server work for long or hold much memory.
constexpr std::size_t kMaxParams = 12;
constexpr std::size_t kMaxValueLength = 256;
constexpr int kMaxPanels = 6;
constexpr int kMaxIteration = 1'000'000;
// Cache bounds (entries); a full cache is emptied and refilled, which costs one cold request.
constexpr std::size_t kMaxDistanceEntries = 2'000;  // ~13 KB each (20 curves of 80 steps)
constexpr std::size_t kMaxSummaries = 512;
constexpr std::size_t kMaxReplies = 256;
// The iteration rate is taken over this window of stored iterations.
constexpr store::TimeMs kRateWindowMs = 120'000;

// Thrown inside a handler, turned into a 4xx reply by Handle.
struct HttpError : std::runtime_error {
  HttpError(int code, const std::string& message) : std::runtime_error(message), status(code) {}
  int status;
};

store::TimeMs NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// The parameters of one endpoint: only the listed names, each at most once, bounded lengths.
class Query {
 public:
  Query(const Params& params, std::initializer_list<const char*> allowed) : params_(params) {
    if (params.size() > kMaxParams) throw HttpError(400, "too many query parameters");
    for (const auto& [key, value] : params) {
      const std::string& given = key;  // a structured binding cannot be captured (C++17, clang 14)
      if (std::find_if(allowed.begin(), allowed.end(),
                       [&given](const char* name) { return given == name; }) == allowed.end()) {
        std::string names;
        for (const char* name : allowed) names += (names.empty() ? "" : ", ") + std::string(name);
        throw HttpError(400, "unknown parameter '" + key.substr(0, 40) + "'" +
                                 (names.empty() ? " (this endpoint takes none)"
                                                : " (this endpoint takes: " + names + ")"));
      }
      if (params.count(key) > 1) throw HttpError(400, "parameter '" + key + "' given twice");
      if (value.size() > kMaxValueLength) throw HttpError(400, "parameter '" + key + "' too long");
    }
  }
  std::optional<std::string> Get(const std::string& name) const {
    const auto it = params_.find(name);
    if (it == params_.end()) return std::nullopt;
    return it->second;
  }
  std::string Required(const std::string& name) const {
    const auto value = Get(name);
    if (!value || value->empty()) throw HttpError(400, "missing parameter '" + name + "'");
    return *value;
  }
  // Decimal digits with an optional '-' only (no spaces, '+', hex or exponent), in [lo, hi].
  static int ParseInt(const std::string& name, const std::string& text, int lo, int hi) {
    const std::size_t digits_from = !text.empty() && text[0] == '-' ? 1 : 0;
    bool ok = text.size() > digits_from && text.size() <= 12 &&
              std::all_of(text.begin() + static_cast<std::ptrdiff_t>(digits_from), text.end(),
                          [](char c) { return c >= '0' && c <= '9'; });
    long long value = 0;
    if (ok) value = std::stoll(text);  // at most 12 characters: no overflow
    if (!ok || value < lo || value > hi) {
      throw HttpError(400, "parameter '" + name + "': expected an integer in [" +
                               std::to_string(lo) + ", " + std::to_string(hi) + "], got '" +
                               text.substr(0, 40) + "'");
    }
    return static_cast<int>(value);
  }
  std::optional<int> Int(const std::string& name, int lo, int hi) const {
    const auto value = Get(name);
    if (!value) return std::nullopt;
    return ParseInt(name, *value, lo, hi);
  }
  // One of `choices`; the first is the default.
  std::string Choice(const std::string& name, std::initializer_list<const char*> choices) const {
    const auto value = Get(name);
    if (!value) return *choices.begin();
    for (const char* c : choices) {
      if (*value == c) return *value;
    }
    std::string names;
    for (const char* c : choices) names += (names.empty() ? "" : ", ") + std::string(c);
    throw HttpError(400, "parameter '" + name + "': expected one of " + names + ", got '" +
                             value->substr(0, 40) + "'");
  }

 private:
  const Params& params_;
};

// "1,16,50" → {1, 16, 50}.
std::vector<int> ParseIterations(const std::string& text) {
  std::vector<int> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(',', start), text.size());
    out.push_back(Query::ParseInt("iterations", text.substr(start, end - start), 1, kMaxIteration));
    if (std::count(out.begin(), out.end(), out.back()) > 1) {
      throw HttpError(400,
                      "parameter 'iterations': " + std::to_string(out.back()) + " given twice");
    }
    if (static_cast<int>(out.size()) > kMaxPanels) {
      throw HttpError(400, "parameter 'iterations': at most " + std::to_string(kMaxPanels));
    }
    start = end + 1;
  }
  return out;
}

Json BandJson(const report::Band& band) {
  Json j;
  j["count"] = band.count;
  j["median"] = band.median;  // NaN and inf become null (JSON has neither)
  j["lower"] = band.lower;
  j["upper"] = band.upper;
  return j;
}

Json Optional(const std::optional<store::TimeMs>& value) {
  return value ? Json(*value) : Json(nullptr);
}

// Every JSON text the dashboard sends. Strings come from sweep files, peers (worker names, failure
// reasons) and requests; bytes that are not UTF-8 become U+FFFD instead of an exception (the HTTP
// edge validates requests, but stored text is whatever a peer sent).
std::string Dump(const Json& json) {
  return json.dump(-1, ' ', false, Json::error_handler_t::replace);
}

Reply JsonReply(const Json& json) {
  Reply r;
  r.body = Dump(json);
  return r;
}

std::string Lower(std::string text) {
  for (char& c : text) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return text;
}

bool IsJobHex(const std::string& text) {
  if (text.size() < 12 || text.size() > 128) return false;
  return std::all_of(text.begin(), text.end(), [](char c) {
    return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F');
  });
}

FigureKind KindFromName(const std::string& name) {
  for (FigureKind kind : {FigureKind::kCost, FigureKind::kUnstable, FigureKind::kDistance}) {
    if (name == config::FigureKindName(kind)) return kind;
  }
  throw HttpError(400, "parameter 'kind': expected cost, unstable or distance");
}

std::string StateName(store::JobState state) { return store::ToString(state); }

}  // namespace

Reply ErrorReply(int status, const std::string& message) {
  Reply r;
  r.status = status;
  r.body = Dump(Json{{"error", message}});
  return r;
}

Model::Model(std::unique_ptr<store::StoreReader> store, std::string store_name,
             std::shared_ptr<const live::LiveFarm> live, int poll_ms)
    : store_(std::move(store)),
      store_name_(std::move(store_name)),
      live_(std::move(live)),
      poll_ms_(poll_ms) {}

Reply Model::Handle(const std::string& path, const Params& params) {
  std::lock_guard<std::mutex> lock(mutex_);
  try {
    RefreshRevision();
    return Dispatch(path, params);
  } catch (const HttpError& e) {
    return ErrorReply(e.status, e.what());
  } catch (const std::exception& e) {
    // A bug or an unreadable store: the request fails, the server (and the coordinator) go on.
    return ErrorReply(500, std::string("internal error: ") + e.what());
  } catch (...) {
    return ErrorReply(500, "internal error");
  }
}

Reply Model::Dispatch(const std::string& path, const Params& params) {
  const auto no_params = [&] { const Query none(params, {}); };
  if (path == "/api/info") return no_params(), Info();
  if (path == "/api/live") return no_params(), Live();
  if (path == "/api/sweeps") return no_params(), Sweeps();
  if (path == "/api/sweep") return Sweep(params);
  if (path == "/api/workers") return no_params(), Workers();
  // The expensive endpoints: the same question while the store did not change gets the same reply.
  const bool cached = path == "/api/matrix" || path == "/api/curves" || path == "/api/figure.svg" ||
                      path == "/api/figure.csv" || path == "/api/job";
  if (!cached) throw HttpError(404, "no such endpoint: " + path.substr(0, 80));
  std::string key = path;
  for (const auto& [k, v] : params) key += '\n' + k + '=' + v;
  if (const auto it = replies_.find(key);
      it != replies_.end() && it->second.store_revision == store_revision_) {
    return it->second.reply;
  }
  // Caches are emptied between requests only: a request may hold references into them.
  if (replies_.size() >= kMaxReplies) replies_.clear();
  if (summaries_.size() >= kMaxSummaries) summaries_.clear();
  if (distances_.size() >= kMaxDistanceEntries) distances_.clear();
  Reply reply;
  if (path == "/api/matrix")
    reply = Matrix(params);
  else if (path == "/api/curves")
    reply = Curves(params);
  else if (path == "/api/figure.svg")
    reply = Figure(params, false);
  else if (path == "/api/figure.csv")
    reply = Figure(params, true);
  else
    reply = Job(params);
  replies_[key] = {store_revision_, 0, reply};
  return reply;
}

void Model::RefreshRevision() {
  std::int64_t version = 0;
  if (const Status s = store_->DataVersion(&version); !s.ok())
    throw std::runtime_error(s.ToString());
  if (version != data_version_) {
    data_version_ = version;
    ++store_revision_;
  }
}

std::int64_t Model::FarmRevision() const {
  if (!live_) return 0;
  const auto snapshot = live_->Latest();
  return snapshot ? snapshot->sequence : 0;
}

const Model::SweepModel& Model::SweepOf(const std::string& name) {
  std::vector<std::pair<std::string, std::string>> texts;
  const Status s = store_->SweepTexts(name, &texts);
  if (s.code() == Status::Code::kNotFound || (s.ok() && texts.empty())) {
    throw HttpError(404, "no sweep named '" + name.substr(0, 80) + "'");
  }
  if (!s.ok()) throw std::runtime_error(s.ToString());
  SweepModel& model = sweeps_[name];
  if (model.name == name && model.text == texts.front().second) return model;
  model = SweepModel();
  model.name = name;
  model.text = texts.front().second;
  try {
    model.sweep = config::LoadSweepText(model.text, name + " (as submitted)");
    model.loaded = true;
    for (const config::SweepExperiment& e : model.sweep.experiments) {
      SweepModel::Experiment& x = model.experiments[e.name];
      x.iterations = config::Resolved(e.config).iterations();
      x.pretraining_rollouts = config::CountRolloutsBeforeIteration1(e.config).total();
      x.dt_s = e.config.plant().dt_s();
      for (std::size_t i = 0; i < e.paper_codes.size(); ++i) {
        x.paper += (i ? "/" : "") + e.paper_codes[i];
      }
      x.label = e.label;
    }
  } catch (const std::exception& e) {
    // A store written by another build may hold a file this build no longer loads: the matrix still
    // works from the jobs table; figures need the file and say why they are missing.
    model.loaded = false;
    model.load_error = e.what();
  }
  return model;
}

const std::vector<store::JobDetail>& Model::JobsOf(const std::string& sweep) {
  if (jobs_revision_ != store_revision_) {
    jobs_.clear();
    jobs_revision_ = store_revision_;
  }
  auto it = jobs_.find(sweep);
  if (it != jobs_.end()) return it->second;
  std::vector<store::JobDetail> details;
  if (const Status s = store_->JobDetails(sweep, "", &details); !s.ok()) {
    throw std::runtime_error(s.ToString());
  }
  return jobs_[sweep] = std::move(details);
}

const std::vector<report::IterationData>& Model::IterationsOf(const store::JobDetail& job) {
  JobCurve& curve = curves_[job.job_id];
  if (curve.attempt == job.current_attempt && curve.last_iteration == job.last_iteration) {
    return curve.iterations;
  }
  std::vector<store::StoredIteration> records;
  if (const Status s = store_->AttemptIterations(job.job_id, job.current_attempt,
                                                 /*with_distances=*/false, &records);
      !s.ok()) {
    throw std::runtime_error(s.ToString());
  }
  curve.attempt = job.current_attempt;
  curve.last_iteration = job.last_iteration;
  curve.iterations.clear();
  for (const store::StoredIteration& r : records)
    curve.iterations.push_back(report_input::FromStoreRecord(r));
  return curve.iterations;
}

const std::vector<std::vector<double>>& Model::SampleDistances(const std::string& job_id,
                                                               int attempt, int iteration) {
  const auto key = std::make_tuple(job_id, attempt, iteration);
  if (auto it = distances_.find(key); it != distances_.end()) return it->second;
  store::StoredIteration stored;
  const Status s = store_->Iteration(job_id, attempt, iteration, &stored);
  if (!s.ok() && s.code() != Status::Code::kNotFound) throw std::runtime_error(s.ToString());
  std::vector<std::vector<double>>& out = distances_[key];
  // The figures pool sampled trajectories only, as the report (report_input::FromStoreRecord).
  if (s.ok()) out = report_input::FromStoreRecord(stored).sample_distance;
  return out;
}

const Model::SummaryEntry& Model::Summary(const SweepModel& sweep, const std::string& experiment,
                                          bool all, const std::vector<int>& distance_iterations,
                                          bool distances_only) {
  std::vector<const store::JobDetail*> included;
  std::string fingerprint;
  for (const store::JobDetail& job : JobsOf(sweep.name)) {
    if (job.experiment != experiment) continue;
    const bool use = job.state == store::JobState::kDone ||
                     (all && job.state == store::JobState::kRunning && job.current_attempt > 0);
    if (!use) continue;
    included.push_back(&job);
    fingerprint += job.job_id + ':' + std::to_string(job.current_attempt) + ':' +
                   std::to_string(job.last_iteration) + ':' + StateName(job.state) + ';';
  }
  std::string key = sweep.name + '\n' + experiment + '\n' + (all ? "all" : "done") +
                    (distances_only ? "\ndistances\n" : "\n");
  for (int k : distance_iterations) key += std::to_string(k) + ',';
  if (auto it = summaries_.find(key);
      it != summaries_.end() && it->second.fingerprint == fingerprint) {
    return it->second;
  }
  // The report's input for this experiment (report_input::FromStoreRuns does the same from whole runs).
  report::ExperimentData data;
  data.name = experiment;
  if (const auto e = sweep.experiments.find(experiment); e != sweep.experiments.end()) {
    data.pretraining_rollouts = e->second.pretraining_rollouts;
  }
  bool has_data = false;
  for (const store::JobDetail* job : included) {
    report::SeedRun& run = data.seeds.emplace_back();
    run.seed = static_cast<std::uint64_t>(job->seed);
    has_data = has_data || job->last_iteration > 0;
    if (distances_only) {
      // A distance figure needs the curves of its iterations only, not the costs of all of them:
      // the same distance statistics from a fraction of the rows.
      for (int k : distance_iterations) {
        if (k > job->last_iteration) continue;
        report::IterationData& it = run.iterations.emplace_back();
        it.iteration = k;
        it.sample_distance = SampleDistances(job->job_id, job->current_attempt, k);
      }
      continue;
    }
    run.iterations = IterationsOf(*job);
    for (report::IterationData& it : run.iterations) {
      if (std::find(distance_iterations.begin(), distance_iterations.end(), it.iteration) !=
          distance_iterations.end()) {
        it.sample_distance = SampleDistances(job->job_id, job->current_attempt, it.iteration);
      }
    }
  }
  report::AggregateOptions options;
  options.distance_iterations = distance_iterations;
  SummaryEntry& entry = summaries_[key];
  entry.fingerprint = fingerprint;
  entry.summary = report::AggregateExperiment(data, options);
  entry.seeds = static_cast<int>(included.size());
  entry.has_data = has_data;
  return entry;
}

// ---- endpoints -----------------------------------------------------------------------------------

Reply Model::Info() {
  Json j;
  j["version"] = SoftwareVersion();
  j["store"] = store_name_;
  j["source"] = live_ ? "coordinator" : "store";
  j["read_only"] = true;
  j["poll_ms"] = poll_ms_;
  return JsonReply(j);
}

Reply Model::Live() {
  Json j;
  j["store_revision"] = store_revision_;
  j["farm_revision"] = FarmRevision();
  j["now_ms"] = NowMs();
  return JsonReply(j);
}

Reply Model::Sweeps() {
  std::vector<std::pair<std::string, std::string>> texts;
  if (const Status s = store_->SweepTexts("", &texts); !s.ok())
    throw std::runtime_error(s.ToString());
  const store::TimeMs now = NowMs();
  Json list = Json::array();
  for (const auto& [name, text] : texts) {
    const SweepModel& sweep = SweepOf(name);
    int counts[5] = {0, 0, 0, 0, 0};
    std::int64_t done = 0, total = 0;
    for (const store::JobDetail& job : JobsOf(name)) {
      ++counts[static_cast<int>(job.state)];
      const auto e = sweep.experiments.find(job.experiment);
      const int k = e != sweep.experiments.end() ? e->second.iterations : 0;
      if (job.state == store::JobState::kDone) {
        done += k;
        total += k;
      } else if (job.state == store::JobState::kRunning || job.state == store::JobState::kQueued) {
        done += std::min(job.last_iteration, k);
        total += k;
      }
    }
    store::SweepActivity activity;
    if (const Status s = store_->Activity(name, now - kRateWindowMs, &activity); !s.ok()) {
      throw std::runtime_error(s.ToString());
    }
    // Iterations per second over what landed in the window (from its first arrival, at least 1 s).
    double rate = 0.0;
    if (activity.iterations_since > 0 && activity.first_since_ms) {
      const double span_s = std::max<double>(1.0, (now - *activity.first_since_ms) / 1000.0);
      rate = static_cast<double>(activity.iterations_since) / span_s;
    }
    const std::int64_t remaining = total - done;
    const int unfinished = counts[static_cast<int>(store::JobState::kRunning)] +
                           counts[static_cast<int>(store::JobState::kQueued)];
    if (unfinished == 0) rate = 0.0;  // a finished sweep has no rate, however recent its end
    Json s;
    s["name"] = name;
    s["loaded"] = sweep.loaded;
    if (!sweep.loaded) s["load_error"] = sweep.load_error;
    s["experiments"] = sweep.loaded ? sweep.sweep.experiments.size() : 0;
    s["jobs"] = {{"total", counts[0] + counts[1] + counts[2] + counts[3] + counts[4]},
                 {"done", counts[static_cast<int>(store::JobState::kDone)]},
                 {"running", counts[static_cast<int>(store::JobState::kRunning)]},
                 {"queued", counts[static_cast<int>(store::JobState::kQueued)]},
                 {"failed", counts[static_cast<int>(store::JobState::kFailed)]},
                 {"cancelled", counts[static_cast<int>(store::JobState::kCancelled)]}};
    s["iterations"] = {{"done", done}, {"total", total}};
    s["iterations_per_second"] = rate;
    s["eta_seconds"] = unfinished == 0 || remaining == 0 ? Json(0.0)
                       : rate > 0                        ? Json(remaining / rate)
                                                         : Json(nullptr);
    s["last_iteration_ms"] = Optional(activity.last_ms);
    list.push_back(std::move(s));
  }
  Json j;
  j["now_ms"] = now;
  j["sweeps"] = std::move(list);
  return JsonReply(j);
}

Reply Model::Sweep(const Params& params) {
  const Query q(params, {"name"});
  const SweepModel& sweep = SweepOf(q.Required("name"));
  Json j;
  j["name"] = sweep.name;
  j["loaded"] = sweep.loaded;
  if (!sweep.loaded) j["load_error"] = sweep.load_error;
  Json experiments = Json::array();
  int max_iterations = 0;
  for (const config::SweepExperiment& e : sweep.sweep.experiments) {
    const SweepModel::Experiment& x = sweep.experiments.at(e.name);
    max_iterations = std::max(max_iterations, x.iterations);
    experiments.push_back({{"name", e.name},
                           {"paper", x.paper},
                           {"label", x.label},
                           {"iterations", x.iterations},
                           {"dt_s", x.dt_s}});
  }
  j["experiments"] = std::move(experiments);
  j["seeds"] = sweep.sweep.seeds;
  j["max_iterations"] = max_iterations;
  Json figures = Json::array();
  for (const config::SweepFigure& f : sweep.sweep.figures) {
    Json kinds = Json::array();
    for (FigureKind kind : f.kinds) kinds.push_back(config::FigureKindName(kind));
    figures.push_back({{"name", f.name},
                       {"title", f.title.empty() ? f.name : f.title},
                       {"kinds", kinds},
                       {"experiments", f.experiments},
                       {"iterations", f.iterations}});
  }
  j["figures"] = std::move(figures);
  j["text"] = sweep.text;
  return JsonReply(j);
}

Reply Model::Matrix(const Params& params) {
  const Query q(params, {"sweep"});
  const SweepModel& sweep = SweepOf(q.Required("sweep"));
  const std::vector<store::JobDetail>& jobs = JobsOf(sweep.name);
  Json experiments = Json::array();
  std::vector<std::string> names;
  std::set<std::int64_t> seeds;
  for (const store::JobDetail& job : jobs) {
    seeds.insert(job.seed);
    if (!names.empty() && names.back() == job.experiment) continue;
    names.push_back(job.experiment);
    const auto e = sweep.experiments.find(job.experiment);
    experiments.push_back(
        {{"name", job.experiment},
         {"paper", e != sweep.experiments.end() ? e->second.paper : ""},
         {"label", e != sweep.experiments.end() ? e->second.label : ""},
         {"iterations", e != sweep.experiments.end() ? e->second.iterations : 0}});
  }
  Json cells = Json::array();
  for (const store::JobDetail& job : jobs) {
    const auto e = sweep.experiments.find(job.experiment);
    cells.push_back({{"experiment", job.experiment},
                     {"seed", job.seed},
                     {"job_id", job.job_id},
                     {"state", StateName(job.state)},
                     {"iteration", job.last_iteration},
                     {"iterations", e != sweep.experiments.end() ? e->second.iterations : 0},
                     {"attempt", job.current_attempt},
                     {"attempts_used", job.attempts_used},
                     {"max_attempts", job.max_attempts},
                     {"worker", job.worker},
                     {"error", job.error}});
  }
  Json j;
  j["sweep"] = sweep.name;
  j["experiments"] = std::move(experiments);
  j["seeds"] = seeds;
  j["cells"] = std::move(cells);
  return JsonReply(j);
}

Reply Model::Curves(const Params& params) {
  const Query q(params, {"sweep", "experiment", "metric", "iteration", "runs"});
  const SweepModel& sweep = SweepOf(q.Required("sweep"));
  const std::string experiment = q.Required("experiment");
  const std::string metric = q.Choice("metric", {"cost", "policy_cost", "test_cost", "unstable",
                                                 "policy_unstable", "test_unstable", "distance"});
  const bool all = q.Choice("runs", {"done", "all"}) == "all";
  const std::optional<int> iteration = q.Int("iteration", 1, kMaxIteration);
  bool known = false;
  for (const store::JobDetail& job : JobsOf(sweep.name))
    known = known || job.experiment == experiment;
  if (!known) {
    throw HttpError(
        404, "sweep '" + sweep.name + "' has no experiment '" + experiment.substr(0, 80) + "'");
  }
  if (metric == "distance" && !iteration) throw HttpError(400, "metric distance needs 'iteration'");
  if (metric != "distance" && iteration) throw HttpError(400, "'iteration' is for metric distance");
  const SummaryEntry& entry =
      Summary(sweep, experiment, all, iteration ? std::vector<int>{*iteration} : std::vector<int>{},
              /*distances_only=*/metric == "distance");
  Json j;
  j["sweep"] = sweep.name;
  j["experiment"] = experiment;
  j["metric"] = metric;
  j["runs"] = all ? "all" : "done";
  j["jobs"] = entry.seeds;
  Json points = Json::array();
  if (metric == "distance") {
    const auto e = sweep.experiments.find(experiment);
    const double dt = e != sweep.experiments.end() ? e->second.dt_s : 0.0;
    j["iteration"] = *iteration;
    j["dt_s"] = dt;
    for (const report::DistanceSummary& d : entry.summary.distances) {
      for (std::size_t t = 0; t < d.per_step.size(); ++t) {
        Json p = BandJson(d.per_step[t]);
        p["time_step"] = t;
        p["time_s"] = dt > 0 ? Json(dt * static_cast<double>(t)) : Json(nullptr);
        points.push_back(std::move(p));
      }
    }
  } else {
    for (const report::IterationSummary& s : entry.summary.iterations) {
      Json p;
      p["iteration"] = s.iteration;
      p["seeds"] = s.seeds;
      if (metric == "cost" || metric == "policy_cost" || metric == "test_cost") {
        const report::Band& band = metric == "cost"          ? s.sample_cost
                                   : metric == "policy_cost" ? s.policy_cost
                                                             : s.test_cost;
        p.update(BandJson(band));
        if (metric == "cost") p["env_samples_per_run"] = s.env_samples_per_run;
      } else if (metric == "unstable") {
        p["trajectories"] = s.samples;
        p["unstable"] = s.sample_unstable;
        p["percent"] = s.samples > 0 ? Json(s.sample_unstable_percent) : Json(nullptr);
      } else if (metric == "policy_unstable") {
        p["trajectories"] = s.policy_evaluations;
        p["unstable"] = s.policy_unstable;
        p["percent"] = s.policy_evaluations > 0 ? Json(s.policy_unstable_percent) : Json(nullptr);
      } else {
        p["trajectories"] = s.test_evaluations;
        p["unstable"] = s.test_unstable >= 0 ? Json(s.test_unstable) : Json(nullptr);
        p["percent"] = s.test_evaluations > 0 && s.test_unstable >= 0
                           ? Json(s.test_unstable_percent)
                           : Json(nullptr);
      }
      points.push_back(std::move(p));
    }
  }
  j["points"] = std::move(points);
  return JsonReply(j);
}

Reply Model::Figure(const Params& params, bool csv) {
  const Query q(params, {"sweep", "group", "kind", "policy", "iterations", "runs", "x"});
  const SweepModel& sweep = SweepOf(q.Required("sweep"));
  const std::string group_name = q.Required("group");
  const FigureKind kind = KindFromName(q.Required("kind"));
  const bool policy = q.Choice("policy", {"0", "1"}) == "1";
  // x=rollouts: environment rollouts per run on the x-axis (cost and unstable figures).
  const bool rollouts = q.Choice("x", {"iteration", "rollouts"}) == "rollouts";
  const bool all = q.Choice("runs", {"done", "all"}) == "all";
  if (!sweep.loaded) {
    throw HttpError(
        409, "the stored file of sweep '" + sweep.name +
                 "' does not load in this build, so its figures are unknown: " + sweep.load_error);
  }
  const config::SweepFigure* group = nullptr;
  for (const config::SweepFigure& f : sweep.sweep.figures) {
    if (f.name == group_name) group = &f;
  }
  if (group == nullptr) {
    throw HttpError(
        404, "sweep '" + sweep.name + "' has no figure group '" + group_name.substr(0, 80) + "'");
  }
  if (std::find(group->kinds.begin(), group->kinds.end(), kind) == group->kinds.end()) {
    throw HttpError(400, "figure group '" + group->name + "' has no " +
                             config::FigureKindName(kind) + " figure");
  }
  if (policy && kind == FigureKind::kDistance) {
    throw HttpError(400, "'policy' is for cost and unstable figures");
  }
  if (rollouts && kind == FigureKind::kDistance) {
    throw HttpError(400, "'x=rollouts' is for cost and unstable figures");
  }
  std::vector<int> iterations;
  if (kind == FigureKind::kDistance) {
    const auto asked = q.Get("iterations");
    iterations = asked ? ParseIterations(*asked) : group->iterations;
  } else if (q.Get("iterations")) {
    throw HttpError(400, "'iterations' is for distance figures");
  }
  std::vector<report::FigureSeries> series;
  std::vector<std::string> names, papers;
  std::vector<const config::ExperimentConfig*> configs;
  for (const std::string& name : group->experiments) {
    // A distance figure's SVG needs only its iterations' curves; its CSV also gives each panel's
    // rollouts, which count every iteration before it.
    const SummaryEntry& entry = Summary(sweep, name, all, iterations,
                                        /*distances_only=*/kind == FigureKind::kDistance && !csv);
    if (!entry.has_data) continue;  // as the report: no data, no series (and no colour)
    const auto e = sweep.experiments.find(name);
    names.push_back(name);
    papers.push_back(e != sweep.experiments.end() ? e->second.paper : "");
    const config::ExperimentConfig* config = nullptr;
    for (const config::SweepExperiment& se : sweep.sweep.experiments) {
      if (se.name == name) config = &se.config;
    }
    configs.push_back(config);
    series.push_back({"", &entry.summary, e != sweep.experiments.end() ? e->second.dt_s : 0.0});
  }
  // The report's legends: the varied setting named (gps::report::LegendTitles).
  const std::vector<std::string> legends = report::LegendTitles(names, papers, configs);
  for (std::size_t i = 0; i < series.size(); ++i) series[i].title = legends[i];
  const std::string title = group->title.empty() ? group->name : group->title;
  Reply r;
  if (csv) {
    r.content_type = "text/csv; charset=utf-8";
    r.body = report::GroupFigureCsv(kind, policy, series, iterations);
    r.download_name = sweep.name + "-" + group->name + "-" + (policy ? "policy-" : "") +
                      config::FigureKindName(kind) + ".csv";
  } else {
    r.content_type = "image/svg+xml";
    r.body =
        report::GroupFigureSvg(kind, policy, title, series, iterations, {},
                               rollouts ? report::XAxis::kRollouts : report::XAxis::kIteration);
  }
  return r;
}

Reply Model::Job(const Params& params) {
  const Query q(params, {"id", "attempt"});
  const std::string id = Lower(q.Required("id"));
  if (!IsJobHex(id)) throw HttpError(400, "parameter 'id': expected a hexadecimal job id");
  store::JobDetail job;
  if (const Status s = store_->FindJob(id, &job); !s.ok()) {
    if (s.code() == Status::Code::kNotFound) throw HttpError(404, "no job " + id);
    throw std::runtime_error(s.ToString());
  }
  std::vector<store::AttemptRecord> attempts;
  if (const Status s = store_->Attempts(id, &attempts); !s.ok())
    throw std::runtime_error(s.ToString());
  const int shown = q.Int("attempt", 1, 1'000'000).value_or(job.current_attempt);
  if (shown != job.current_attempt &&
      std::none_of(attempts.begin(), attempts.end(),
                   [&](const store::AttemptRecord& a) { return a.attempt == shown; })) {
    throw HttpError(404, "job " + id + " has no attempt " + std::to_string(shown));
  }
  std::vector<store::StoredIteration> records;
  if (shown > 0) {
    if (const Status s = store_->AttemptIterations(id, shown, false, &records); !s.ok()) {
      throw std::runtime_error(s.ToString());
    }
  }
  int iterations_per_job = 0;
  try {
    iterations_per_job = SweepOf(job.sweep).experiments.at(job.experiment).iterations;
  } catch (const std::exception&) {
    // the sweep's file does not load: the count is unknown
  }
  Json j;
  j["job_id"] = job.job_id;
  j["sweep"] = job.sweep;
  j["experiment"] = job.experiment;
  j["seed"] = job.seed;
  j["state"] = StateName(job.state);
  j["current_attempt"] = job.current_attempt;
  j["attempts_used"] = job.attempts_used;
  j["max_attempts"] = job.max_attempts;
  j["worker"] = job.worker;
  j["last_iteration"] = job.last_iteration;
  j["iterations_per_job"] = iterations_per_job;
  j["started_ms"] = Optional(job.started_ms);
  j["finished_ms"] = Optional(job.finished_ms);
  j["lease_expiry_ms"] = Optional(job.lease_expiry_ms);
  j["error"] = job.error;
  Json list = Json::array();
  for (const store::AttemptRecord& a : attempts) {
    list.push_back({{"attempt", a.attempt},
                    {"worker", a.worker},
                    {"host", a.host},
                    {"software_version", a.software_version},
                    {"started_ms", a.started_ms},
                    {"ended_ms", Optional(a.ended_ms)},
                    {"outcome", store::ToString(a.outcome)},
                    {"error", a.error},
                    {"iterations", a.iterations}});
  }
  j["attempts"] = std::move(list);
  j["shown_attempt"] = shown;
  Json rows = Json::array();
  for (const store::StoredIteration& stored : records) {
    const farm::IterationResult& r = stored.result;
    const store::IterationColumns& columns = stored.columns;
    const std::vector<double> sample_cost = farm::SampleCosts(r);
    const std::vector<double> policy_cost = farm::PolicyCosts(r);
    const std::vector<double> test_cost = farm::TestCosts(r);
    // An absent quantity (not reported, or a store written before it was kept) is null.
    auto present = [](bool has, auto value) { return has ? Json(value) : Json(nullptr); };
    Json row;
    row["iteration"] = r.iteration();
    row["sampler"] = r.sampler();
    row["anchor"] = r.anchor();
    row["sample_cost"] = BandJson(report::ComputeBand(sample_cost));
    row["sample_count"] = sample_cost.size();
    row["sample_unstable"] = columns.sample_unstable;
    row["policy_cost"] = BandJson(report::ComputeBand(policy_cost));
    row["policy_count"] = policy_cost.size();
    row["policy_unstable"] = columns.policy_unstable;
    row["test_cost"] = BandJson(report::ComputeBand(test_cost));
    row["test_count"] = test_cost.size();
    row["test_unstable"] = columns.test_unstable ? Json(*columns.test_unstable) : Json(nullptr);
    row["step_mult"] = columns.step_mult;
    row["predicted_improvement"] = columns.predicted_improvement;
    row["actual_improvement"] = columns.actual_improvement;
    row["demonstration_cost"] = r.demonstration_cost();
    row["s_step"] = r.s_step();
    row["catch_up_s_step"] = present(r.has_catch_up_s_step(), r.catch_up_s_step());
    row["s_step_loss_before"] = r.has_s_step_loss_before() ? r.s_step_loss_before() : std::nan("");
    row["s_step_loss_after"] = r.has_s_step_loss_after() ? r.s_step_loss_after() : std::nan("");
    row["policy_variance"] =
        Json(std::vector<double>(r.policy_variance().begin(), r.policy_variance().end()));
    row["policy_variance_mean"] = farm::MeanPolicyVariance(r);
    row["seconds"] = columns.seconds;
    Json phases = Json::array();
    for (const farm::PhaseSeconds& p : r.seconds()) phases.push_back({p.phase(), p.seconds()});
    row["phase_seconds"] = std::move(phases);
    Json conditions = Json::array();
    for (const farm::ConditionResult& c : r.conditions()) {
      // Doubles as before: an unknown one is NaN, which the JSON writer renders as null.
      auto real = [](bool has, double v) { return has ? v : std::nan(""); };
      Json unstable = Json::array();
      for (bool u : c.sample_unstable()) unstable.push_back(u);
      conditions.push_back(
          {{"epsilon", real(c.has_epsilon(), c.epsilon())},
           {"eta", real(c.has_eta(), c.eta())},
           {"kl", real(c.has_kl(), c.kl())},
           {"step_mult", real(c.has_step_mult(), c.step_mult())},
           {"predicted_improvement",
            real(c.has_predicted_improvement(), c.predicted_improvement())},
           {"actual_improvement", real(c.has_actual_improvement(), c.actual_improvement())},
           {"predicted_cost", real(c.has_predicted_cost(), c.predicted_cost())},
           {"dual_converged", present(c.has_dual_converged(), c.dual_converged())},
           {"dual_iterations", present(c.has_dual_iterations(), c.dual_iterations())},
           {"pd_fixes", present(c.has_pd_fixes(), c.pd_fixes())},
           {"dynamics_repairs", present(c.has_dynamics_repairs(), c.dynamics_repairs())},
           {"c_step_status", c.c_step_status()},
           {"sample_unstable", std::move(unstable)}});
    }
    row["conditions"] = std::move(conditions);
    rows.push_back(std::move(row));
  }
  j["iterations"] = std::move(rows);
  return JsonReply(j);
}

Reply Model::Workers() {
  const store::TimeMs now = NowMs();
  // Experiment and seed of every running job, from the store (the coordinator knows job ids only).
  std::map<std::string, const store::JobDetail*> running;
  std::vector<store::JobDetail> details;
  if (const Status s = store_->JobDetails("", "", &details); !s.ok())
    throw std::runtime_error(s.ToString());
  for (const store::JobDetail& d : details) {
    if (d.state == store::JobState::kRunning) running.emplace(d.job_id, &d);
  }
  auto describe = [&](Json& lease, const std::string& job_id) {
    const auto it = running.find(job_id);
    lease["sweep"] = it != running.end() ? it->second->sweep : "";
    lease["experiment"] = it != running.end() ? it->second->experiment : "";
    lease["seed"] = it != running.end() ? Json(it->second->seed) : Json(nullptr);
  };
  Json j;
  j["now_ms"] = now;
  Json workers = Json::array(), leases = Json::array();
  const std::shared_ptr<const live::FarmSnapshot> snapshot = live_ ? live_->Latest() : nullptr;
  if (snapshot) {
    j["source"] = "coordinator";
    j["taken_ms"] = snapshot->taken_ms;
    j["coordinator_started_ms"] = snapshot->coordinator_started_ms;
    j["endpoint"] = snapshot->endpoint;
    j["lease_ms"] = snapshot->lease_ms;
    j["heartbeat_ms"] = snapshot->heartbeat_ms;
    j["queued"] = snapshot->queued;
    j["running"] = snapshot->running;
    j["iterations_per_second"] = snapshot->iterations_per_second;
    for (const live::LiveWorker& w : snapshot->workers) {
      workers.push_back({{"name", w.name},
                         {"host", w.host},
                         {"slots", w.slots},
                         {"software_version", w.software_version},
                         {"key_name", w.key_name},
                         {"draining", w.draining},
                         {"last_seen_ms", w.last_seen_ms},
                         {"connected", true},
                         {"jobs", w.jobs}});
    }
    for (const live::LiveLease& l : snapshot->leases) {
      Json lease = {{"job_id", l.job_id},
                    {"attempt", l.attempt},
                    {"worker", l.worker},
                    {"iteration", l.iteration},
                    {"lease_deadline_ms", l.lease_deadline_ms}};
      describe(lease, l.job_id);
      leases.push_back(std::move(lease));
    }
  } else {
    // Without a coordinator: the workers table (last contact as stored) and each running job's
    // holder and lease as written at grant.
    j["source"] = "store";
    std::vector<store::WorkerRecord> records;
    if (const Status s = store_->Workers(&records); !s.ok()) throw std::runtime_error(s.ToString());
    for (const store::WorkerRecord& w : records) {
      Json jobs = Json::array();
      for (const auto& [id, d] : running) {
        if (d->worker == w.name) jobs.push_back(id);
      }
      workers.push_back({{"name", w.name},
                         {"host", w.host},
                         {"slots", w.slots},
                         {"software_version", w.software_version},
                         {"first_seen_ms", w.first_seen_ms},
                         {"last_seen_ms", w.last_seen_ms},
                         {"jobs", std::move(jobs)}});
    }
    for (const auto& [id, d] : running) {
      Json lease = {{"job_id", id},
                    {"attempt", d->current_attempt},
                    {"worker", d->worker},
                    {"iteration", d->last_iteration},
                    {"lease_deadline_ms", Optional(d->lease_expiry_ms)}};
      describe(lease, id);
      leases.push_back(std::move(lease));
    }
  }
  j["workers"] = std::move(workers);
  j["leases"] = std::move(leases);
  return JsonReply(j);
}

}  // namespace gps::dashboard::internal
