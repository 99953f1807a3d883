#pragma once

// Several hosts on one machine, for tests of the farm across a network, see
// docs/farm-guide.md "Across hosts: timeouts and what a network fault costs".
// Every host is a Linux network namespace with one interface, eth0, whose other end is a port of a
// bridge; the bridge lives in a namespace of its own, so the machine's root namespace gets no
// interface, address or rule. The addresses come from 192.0.2.0/24 (TEST-NET-1, RFC 5737) and
// exist only inside these namespaces. Programs run in a host with `ip netns exec`.
//
// Faults are nftables drop rules on the bridge's forward hook: a switch that loses frames, so that
// the hosts themselves see nothing but silence (a drop in a host's own output hook would instead
// make its sends fail at once with EPERM, which no real network does).
//
// Namespaces are named gpsh<pid>-<n>-<host>: parallel test processes do not collide, and a test
// process that died (a crash, a ctest timeout's SIGKILL) leaves names that RemoveStaleHosts()
// recognises as its own and removes, killing what still runs in them. The destructor removes
// everything the Hosts built, on success and on failure alike.

#include <signal.h>
#include <sys/types.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "gps/testing/farm_process.h"
#include "gps/testing/subprocess.h"

namespace gps::testing {

/// The absolute path of a system program (the test suite runs with whatever PATH ctest has, and
/// `ip` and `nft` live in sbin), or "" if there is none.
inline std::string FindSystemProgram(const std::string& name) {
  for (const char* dir : {"/usr/sbin", "/sbin", "/usr/bin", "/bin", "/usr/local/sbin"}) {
    const std::string path = std::string(dir) + "/" + name;
    if (access(path.c_str(), X_OK) == 0) return path;
  }
  return {};
}

/// Runs `argv` (argv[0] an absolute path); its exit status, its stdout and stderr in `*out`.
inline int RunCommand(const std::vector<std::string>& argv, std::string* out = nullptr) {
  const ProcessResult r = RunProcess(argv);
  if (out != nullptr) *out = r.out + r.err;
  return r.exit_code;
}

/// Which traffic of a host a cut loses.
enum class Cut {
  kBoth,      ///< everything, both ways, ARP included: the host lost its power or its cable
  kFromHost,  ///< the IPv4 packets the host sends (ARP still passes: one direction only)
  kToHost,    ///< the IPv4 packets sent to the host
};

class Hosts {
 public:
  /// Why hosts cannot be built here, or "" if they can: needs root, `ip`, `nft`, and a kernel
  /// that lets it create a namespace with a bridge and a bridge-family nftables table.
  static std::string UnavailableReason() {
    if (geteuid() != 0) return "not root (network namespaces need CAP_SYS_ADMIN)";
    const std::string ip = FindSystemProgram("ip");
    const std::string nft = FindSystemProgram("nft");
    if (ip.empty()) return "no `ip` program (Debian package iproute2)";
    if (nft.empty()) return "no `nft` program (Debian package nftables)";
    const std::string ns = "gpsh" + std::to_string(getpid()) + "-probe";
    std::string out;
    std::string why;
    if (RunCommand({ip, "netns", "add", ns}, &out) != 0) {
      why = "`ip netns add` failed: " + out;
    } else if (RunCommand({ip, "-n", ns, "link", "add", "br0", "type", "bridge"}, &out) != 0) {
      why = "no bridge in a namespace: " + out;
    } else if (RunCommand({ip, "netns", "exec", ns, nft, "add table bridge gpsprobe"}, &out) != 0) {
      why = "no bridge-family nftables table in a namespace: " + out;
    }
    RunCommand({ip, "netns", "del", ns});
    return why;
  }

  /// Removes the namespaces of test processes that no longer run (name gpsh<pid>-...), killing
  /// the processes still inside them (programs such a test started there). Returns how many
  /// namespaces it removed.
  static int RemoveStale() {
    const std::string ip = FindSystemProgram("ip");
    std::error_code error;
    if (ip.empty() || !std::filesystem::is_directory("/run/netns", error)) return 0;
    static const std::regex own(R"(gpsh([0-9]+)-.*)");
    int removed = 0;
    for (const auto& entry : std::filesystem::directory_iterator("/run/netns", error)) {
      const std::string name = entry.path().filename().string();
      std::smatch match;
      if (!std::regex_match(name, match, own)) continue;
      const pid_t pid = static_cast<pid_t>(std::stol(match[1].str()));
      if (pid == getpid() || kill(pid, 0) == 0 || errno == EPERM) continue;  // still running
      KillProcessesIn(ip, name);
      if (RunCommand({ip, "netns", "del", name}) == 0) ++removed;
    }
    return removed;
  }

  /// Builds one namespace per name (at most 200 hosts; names of at most 12 characters, not
  /// "bridge"), host i
  /// with address 192.0.2.(10 + i), and the bridge that joins them. On failure error() says why
  /// and whatever was built is removed again by the destructor.
  explicit Hosts(const std::vector<std::string>& names)
      : ip_(FindSystemProgram("ip")), nft_(FindSystemProgram("nft")) {
    static int built = 0;
    prefix_ = "gpsh" + std::to_string(getpid()) + "-" + std::to_string(++built) + "-";
    bridge_ = prefix_ + "bridge";
    if (!Ip({"netns", "add", bridge_})) return;
    namespaces_.push_back(bridge_);
    if (!Ip({"-n", bridge_, "link", "add", "br0", "type", "bridge"}) ||
        !Ip({"-n", bridge_, "link", "set", "br0", "up"})) {
      return;
    }
    for (std::size_t i = 0; i < names.size(); ++i) {
      const std::string& host = names[i];
      if (host.empty() || host.size() > 12 || host == "bridge" || i >= 200) {
        error_ = "bad host name '" + host + "'";
        return;
      }
      const std::string ns = prefix_ + host;
      if (!Ip({"netns", "add", ns})) return;
      namespaces_.push_back(ns);
      const std::string port = Port(host);
      const std::string address = "192.0.2." + std::to_string(10 + i);
      if (!Ip({"-n", bridge_, "link", "add", port, "type", "veth", "peer", "name", "eth0", "netns",
               ns}) ||
          !Ip({"-n", bridge_, "link", "set", port, "master", "br0"}) ||
          !Ip({"-n", bridge_, "link", "set", port, "up"}) ||
          !Ip({"-n", ns, "addr", "add", address + "/24", "dev", "eth0"}) ||
          !Ip({"-n", ns, "link", "set", "eth0", "up"}) ||
          !Ip({"-n", ns, "link", "set", "lo", "up"})) {
        return;
      }
      address_[host] = address;
    }
  }

  ~Hosts() {
    for (auto it = namespaces_.rbegin(); it != namespaces_.rend(); ++it) {
      KillProcessesIn(ip_, *it);
      RunCommand({ip_, "netns", "del", *it});
    }
  }
  Hosts(const Hosts&) = delete;
  Hosts& operator=(const Hosts&) = delete;

  /// Empty if every host was built; otherwise the failed command and its output.
  const std::string& error() const { return error_; }
  std::string Namespace(const std::string& host) const { return prefix_ + host; }
  /// The host's IPv4 address ("" for an unknown host).
  std::string Address(const std::string& host) const {
    auto it = address_.find(host);
    return it == address_.end() ? std::string() : it->second;
  }

  /// `argv` (argv[0] an absolute path) as a command that runs it inside the host's namespace;
  /// `ip netns exec` execs it, so the process id is the program's own.
  std::vector<std::string> In(const std::string& host, const std::vector<std::string>& argv) const {
    std::vector<std::string> wrapped = {ip_, "netns", "exec", Namespace(host)};
    wrapped.insert(wrapped.end(), argv.begin(), argv.end());
    return wrapped;
  }
  /// Starts `binary args...` on the host, output appended to `log`.
  std::unique_ptr<ChildProcess> Start(const std::string& host, const std::string& binary,
                                      const std::vector<std::string>& args,
                                      const std::filesystem::path& log) const {
    std::vector<std::string> argv = In(host, {binary});
    argv.insert(argv.end(), args.begin(), args.end());
    return std::make_unique<ChildProcess>(
        argv[0], std::vector<std::string>(argv.begin() + 1, argv.end()), log);
  }
  /// Runs `binary args...` on the host to its end.
  ProcessResult Run(const std::string& host, const std::string& binary,
                    const std::vector<std::string>& args) const {
    std::vector<std::string> argv = In(host, {binary});
    argv.insert(argv.end(), args.begin(), args.end());
    return RunProcess(argv);
  }

  /// Loses the `cut` traffic of `host` at its bridge port, with every other host or, if `peers` is
  /// not empty, only with those. Cuts add up until Heal(). False (and error()) if nft refused.
  bool CutOff(const std::string& host, Cut cut, const std::vector<std::string>& peers = {}) {
    std::string others;
    if (!peers.empty()) {
      others = "{ ";
      for (std::size_t i = 0; i < peers.size(); ++i) {
        others += (i ? ", \"" : "\"") + Port(peers[i]) + "\"";
      }
      others += " }";
    }
    const std::string own = "\"" + Port(host) + "\"";
    const std::string from = "iifname " + own + (others.empty() ? "" : " oifname " + others);
    const std::string to = (others.empty() ? "" : "iifname " + others + " ") + "oifname " + own;
    switch (cut) {
      case Cut::kBoth:
        rules_.push_back(from + " drop");
        rules_.push_back(to + " drop");
        break;
      case Cut::kFromHost: rules_.push_back(from + " meta protocol ip drop"); break;
      case Cut::kToHost: rules_.push_back(to + " meta protocol ip drop"); break;
    }
    return ApplyRules();
  }
  /// Removes every cut.
  bool Heal() {
    rules_.clear();
    return ApplyRules();
  }

  /// Forgets every TCP socket of `host` (`ss -K`, SOCK_DESTROY), as a crash or a power loss loses
  /// its kernel's state: nothing of it is ever sent again, no FIN and no RST. Kill the host's
  /// processes first (their sockets then wait in the kernel, orphaned, to send their FIN).
  bool ForgetConnections(const std::string& host) {
    const std::string ss = FindSystemProgram("ss");
    std::string out;
    if (ss.empty() || RunCommand(In(host, {ss, "-K", "-t", "state", "all"}), &out) != 0) {
      error_ = "ss -K: " + out;
      return false;
    }
    return true;
  }

  /// The TCP connections established to `port` on `host`, by the remote address (`ss` in the
  /// host's namespace).
  std::map<std::string, int> EstablishedTo(const std::string& host, int port) const {
    std::map<std::string, int> by_peer;
    const std::string ss = FindSystemProgram("ss");
    std::string out;
    if (ss.empty() || RunCommand(In(host, {ss, "-Htn", "state", "established",
                                           "( sport = :" + std::to_string(port) + " )"}),
                                 &out) != 0) {
      by_peer["<ss failed: " + out + ">"] = -1;
      return by_peer;
    }
    std::istringstream lines(out);
    for (std::string line; std::getline(lines, line);) {
      std::istringstream fields(line);
      std::string recv_q, send_q, local, remote;
      if (!(fields >> recv_q >> send_q >> local >> remote)) continue;
      ++by_peer[remote.substr(0, remote.rfind(':'))];
    }
    return by_peer;
  }

 private:
  static std::string Port(const std::string& host) { return "v-" + host; }

  static void KillProcessesIn(const std::string& ip, const std::string& ns) {
    std::string out;
    if (RunCommand({ip, "netns", "pids", ns}, &out) != 0) return;
    std::istringstream pids(out);
    for (long pid; pids >> pid;) {
      if (pid > 1 && pid != getpid()) kill(static_cast<pid_t>(pid), SIGKILL);
    }
  }

  bool Ip(const std::vector<std::string>& args) {
    std::vector<std::string> argv = {ip_};
    argv.insert(argv.end(), args.begin(), args.end());
    std::string out;
    if (RunCommand(argv, &out) == 0) return true;
    error_ = "ip";
    for (const std::string& a : args) error_ += " " + a;
    error_ += ": " + out;
    return false;
  }

  bool ApplyRules() {
    std::string script = "flush ruleset\n";
    if (!rules_.empty()) {
      script +=
          "table bridge gpsfault {\n"
          "  chain forward {\n"
          "    type filter hook forward priority 0; policy accept;\n";
      for (const std::string& rule : rules_) script += "    " + rule + "\n";
      script += "  }\n}\n";
    }
    char path[] = "/tmp/gps_hosts_nft_XXXXXX";
    const int fd = mkstemp(path);
    if (fd < 0) {
      error_ = "mkstemp failed";
      return false;
    }
    const bool written =
        write(fd, script.data(), script.size()) == static_cast<ssize_t>(script.size());
    close(fd);
    std::string out;
    const bool ok = written && RunCommand(In("bridge", {nft_, "-f", path}), &out) == 0;
    unlink(path);
    if (!ok) error_ = "nft -f:\n" + script + out;
    return ok;
  }

  std::string ip_, nft_;
  std::string prefix_, bridge_;
  std::vector<std::string> namespaces_;  // in the order built
  std::map<std::string, std::string> address_;
  std::vector<std::string> rules_;
  std::string error_;
};

}  // namespace gps::testing
