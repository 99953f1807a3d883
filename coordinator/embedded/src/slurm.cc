#include "slurm.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <thread>

extern char** environ;

namespace gps::embedded {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kSbatchTimeoutMs = 60'000;
constexpr int kQueryTimeoutMs = 30'000;

// The executable `program` on PATH (or `program` itself if it names a path); empty if none.
std::string FindOnPath(const std::string& program) {
  const auto executable = [](const std::string& path) {
    struct stat st {};
    return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode) && access(path.c_str(), X_OK) == 0;
  };
  if (program.find('/') != std::string::npos) return executable(program) ? program : "";
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path != nullptr ? path : "/usr/bin:/bin");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const std::string candidate = (dir.empty() ? "." : dir) + "/" + program;
    if (executable(candidate)) return candidate;
  }
  return "";
}

// A temporary file, unlinked at once: only the descriptor keeps it.
int AnonymousFile() {
  char name[] = "/tmp/gpsfarm-slurm-XXXXXX";
  const int fd = mkstemp(name);
  if (fd >= 0) unlink(name);
  return fd;
}

std::string ReadAll(int fd) {
  std::string text;
  lseek(fd, 0, SEEK_SET);
  char buffer[4096];
  for (ssize_t n; (n = read(fd, buffer, sizeof buffer)) > 0;) text.append(buffer, n);
  return text;
}

// The first line of `text` without trailing white space.
std::string FirstLine(const std::string& text) {
  std::string line = text.substr(0, text.find('\n'));
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
  return line;
}

std::string Trimmed(std::string text) {
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  return text;
}

}  // namespace

Status RunProgram(const std::string& program, const std::vector<std::string>& args,
                  const std::string& input, const std::vector<std::string>& environment,
                  int timeout_ms, ProgramResult* result) {
  const std::string path = FindOnPath(program);
  if (path.empty()) return Status::NotFound(program + " not found on PATH");
  const int in_fd = AnonymousFile(), out_fd = AnonymousFile(), err_fd = AnonymousFile();
  const auto close_all = [&] {
    for (const int fd : {in_fd, out_fd, err_fd}) {
      if (fd >= 0) close(fd);
    }
  };
  if (in_fd < 0 || out_fd < 0 || err_fd < 0 ||
      write(in_fd, input.data(), input.size()) != static_cast<ssize_t>(input.size())) {
    close_all();
    return Status::IoError(std::string("cannot run ") + program +
                           ": temporary files: " + std::strerror(errno));
  }
  lseek(in_fd, 0, SEEK_SET);
  // Everything the child needs is prepared before fork: after it, only async-signal-safe calls.
  std::vector<std::string> argv_storage = {path};
  argv_storage.insert(argv_storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_storage = environment;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry = *e;
    const std::string name = entry.substr(0, entry.find('='));
    bool replaced = false;
    for (const std::string& own : environment) replaced |= own.rfind(name + "=", 0) == 0;
    if (!replaced) env_storage.push_back(entry);
  }
  std::vector<char*> envp;
  for (std::string& e : env_storage) envp.push_back(e.data());
  envp.push_back(nullptr);

  const pid_t pid = fork();
  if (pid < 0) {
    close_all();
    return Status::IoError(std::string("cannot run ") + program + ": " + std::strerror(errno));
  }
  if (pid == 0) {
    setpgid(0, 0);
    dup2(in_fd, STDIN_FILENO);
    dup2(out_fd, STDOUT_FILENO);
    dup2(err_fd, STDERR_FILENO);
    execve(path.c_str(), argv.data(), envp.data());
    _exit(127);
  }
  const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  int raw = 0;
  bool ended = false;
  while (!ended) {
    const pid_t done = waitpid(pid, &raw, WNOHANG);
    if (done == pid || (done < 0 && errno != EINTR)) {
      ended = done == pid;
      break;
    }
    if (Clock::now() >= deadline) {
      kill(pid, SIGKILL);
      waitpid(pid, &raw, 0);
      close_all();
      return Status::IoError(program + " did not finish within " +
                             std::to_string(timeout_ms / 1000) + " s");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (!ended) {
    close_all();
    return Status::IoError(program + ": lost track of the process");
  }
  result->status = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
  result->out = ReadAll(out_fd);
  result->err = ReadAll(err_fd);
  close_all();
  return Status::Ok();
}

Status SubmitWorkerArray(const SlurmArraySpec& spec, std::string* job_id) {
  // --export=ALL: the settings travel in sbatch's environment even where the site's SBATCH_EXPORT
  // says otherwise; the user's --sbatch-option values come last, so they win.
  std::vector<std::string> args = {"--parsable",
                                   "--export=ALL",
                                   "--job-name=" + spec.job_name,
                                   "--array=0-" + std::to_string(spec.tasks - 1),
                                   "--cpus-per-task=" + std::to_string(spec.cpus_per_task),
                                   "--output=" + spec.output};
  if (!spec.partition.empty()) args.push_back("--partition=" + spec.partition);
  if (!spec.account.empty()) args.push_back("--account=" + spec.account);
  if (!spec.time.empty()) args.push_back("--time=" + spec.time);
  args.insert(args.end(), spec.extra_options.begin(), spec.extra_options.end());
  ProgramResult result;
  if (const Status s = RunProgram("sbatch", args, internal::kWorkerBatchScript, spec.environment,
                                  kSbatchTimeoutMs, &result);
      !s.ok()) {
    return s;
  }
  // --parsable prints "JOBID" or "JOBID;CLUSTER".
  const std::string line = FirstLine(result.out);
  const std::string id = line.substr(0, line.find(';'));
  const bool numeric = !id.empty() && id.find_first_not_of("0123456789") == std::string::npos;
  if (result.status != 0 || !numeric) {
    std::string message = Trimmed(result.err);
    if (message.empty()) message = Trimmed(result.out);
    return Status::InvalidArgument("sbatch refused the job array (status " +
                                   std::to_string(result.status) + "): " + message);
  }
  *job_id = id;
  return Status::Ok();
}

Status ArrayTasksLeft(const std::string& job_id, int* tasks) {
  ProgramResult result;
  if (const Status s =
          RunProgram("squeue", {"--noheader", "--array", "--jobs=" + job_id, "--format=%i %T"}, "",
                     {}, kQueryTimeoutMs, &result);
      !s.ok()) {
    return s;
  }
  // A job the controller has already forgotten (after MinJobAge) is "Invalid job id".
  if (result.status != 0) {
    if (result.err.find("Invalid job id") != std::string::npos) {
      *tasks = 0;
      return Status::Ok();
    }
    return Status::Unavailable("squeue: " + Trimmed(result.err));
  }
  int count = 0;
  std::istringstream lines(result.out);
  for (std::string line; std::getline(lines, line);) {
    if (!Trimmed(line).empty()) ++count;
  }
  *tasks = count;
  return Status::Ok();
}

Status CancelArray(const std::string& job_id) {
  ProgramResult result;
  if (const Status s = RunProgram("scancel", {job_id}, "", {}, kQueryTimeoutMs, &result); !s.ok()) {
    return s;
  }
  if (result.status != 0)
    return Status::Unavailable("scancel " + job_id + ": " + Trimmed(result.err));
  return Status::Ok();
}

}  // namespace gps::embedded
