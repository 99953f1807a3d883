// Sweep files a new user (or a hostile one) might hand to the commands that read them —
// `sweep show`, `submit` and `run` — as the binary sees them. Every command runs under an
// address-space and CPU-time limit, so a build that tried to expand a huge grid fails the test
// instead of exhausting the machine. `submit` is pointed at a port where nothing listens: a file
// refused before anything is sent exits 2 at once; one that was sent would wait for a reply and
// exit 4 (coordinator unreachable).

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <unistd.h>

#include "gps/testing/hostile_inputs.h"
#include "gps/testing/subprocess.h"

namespace gps {
namespace {

namespace fs = std::filesystem;

class UntrustedInput : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("untrusted_input_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  std::string Write(const std::string& name, const std::string& bytes) {
    const std::string path = (dir_ / name).string();
    std::ofstream(path, std::ios::binary) << bytes;
    return path;
  }

  // `gpsfarm args...` with at most 2 GB of address space and 60 s of CPU.
  testing::ProcessResult Gpsfarm(const std::vector<std::string>& args) {
    std::vector<std::string> argv = {
        "/bin/sh", "-c", "ulimit -v 2000000 && ulimit -t 60 && exec \"$0\" \"$@\"", GPSFARM_BINARY};
    argv.insert(argv.end(), args.begin(), args.end());
    return testing::RunProcess(argv);
  }

  // The three commands that read a sweep file, each with the options it needs to start.
  std::vector<std::vector<std::string>> CommandsReading(const std::string& path) {
    return {{"sweep", "show", path},
            {"submit", path, "--coordinator", "tcp://127.0.0.1:1", "--timeout-ms", "3000"},
            {"run", path, "--workers", "1", "--db", (dir_ / "run.db").string(), "--out",
             (dir_ / "report").string()}};
  }

  fs::path dir_;
};

std::string Join(const std::vector<std::string>& words) {
  std::string out;
  for (const std::string& w : words) out += (out.empty() ? "" : " ") + w;
  return out;
}

// Whether every line of `text` is at most `max` bytes of printable UTF-8 (what a terminal shows
// as it is): no control character, no byte that is not part of a UTF-8 sequence.
bool IsShortPrintableText(const std::string& text, std::size_t max, std::string* why) {
  std::size_t line_length = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const auto b = static_cast<unsigned char>(text[i]);
    if (b == '\n') {
      line_length = 0;
      continue;
    }
    if (++line_length > max) {
      *why = "a line longer than " + std::to_string(max) + " bytes";
      return false;
    }
    if (b < 0x20 || b == 0x7F) {
      *why = "control byte " + std::to_string(b) + " at " + std::to_string(i);
      return false;
    }
    if (b >= 0x80) {  // a well-formed multi-byte sequence (lead, continuation bytes)
      const int length = (b & 0xE0) == 0xC0   ? 2
                         : (b & 0xF0) == 0xE0 ? 3
                         : (b & 0xF8) == 0xF0 ? 4
                                              : 0;
      bool ok = length > 0 && i + length <= text.size();
      for (int k = 1; ok && k < length; ++k)
        ok = (static_cast<unsigned char>(text[i + k]) & 0xC0) == 0x80;
      if (!ok) {
        *why = "byte " + std::to_string(b) + " at " + std::to_string(i) + " is not UTF-8";
        return false;
      }
      i += static_cast<std::size_t>(length) - 1;
    }
  }
  return true;
}

// Failure 1: `sweep show` of this file grew past 2 GB and died of std::bad_alloc; `submit` and
// `run` would have expanded it too. Now the points are counted first.
TEST_F(UntrustedInput, AGridBombIsRefusedAtOnceByEveryCommandThatReadsIt) {
  const std::string path = Write("bomb.yaml", gps::testing::GridBombSweepText());
  for (const std::vector<std::string>& command : CommandsReading(path)) {
    const auto r = Gpsfarm(command);
    EXPECT_EQ(r.exit_code, 2) << Join(command) << "\n" << r.err;
    EXPECT_NE(r.err.find(path + ":6:7: experiments.A.grid: the grid has 50 x 50 x 50 x 50 x 50 "
                                "x 50 = 15625000000 points, more than the limit of 10000 (raise "
                                "it with --max-grid-points N)"),
              std::string::npos)
        << Join(command) << "\n"
        << r.err;
  }
}

// The limits are settings: the same file passes or fails by the option alone.
TEST_F(UntrustedInput, LimitsAreCommandLineSettings) {
  const std::string path = Write(
      "grid.yaml", "name: g\nseeds: 2\nexperiments:\n  A:\n    grid: {iterations: [2, 3, 4]}\n");
  EXPECT_EQ(Gpsfarm({"sweep", "show", path}).exit_code, 0);
  auto r = Gpsfarm({"sweep", "show", path, "--max-grid-points", "2"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("the grid has 3 = 3 points, more than the limit of 2"), std::string::npos)
      << r.err;
  r = Gpsfarm({"sweep", "show", path, "--max-jobs", "5"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("3 experiments x 2 seeds = 6 jobs, more than the limit of 5"),
            std::string::npos)
      << r.err;
  r = Gpsfarm({"sweep", "show", path, "--max-sweep-bytes", "20"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("larger than the limit of 20 bytes (raise it with --max-sweep-bytes N)"),
            std::string::npos)
      << r.err;
}

// Failure 2: a Latin-1 byte, an invalid UTF-8 sequence or a UTF-16 file passed `sweep show`;
// `submit` sent it, protobuf refused it and the client exited 4; `run` exited 1. Now each command
// refuses it with its byte and line and exits 2, before anything is sent.
TEST_F(UntrustedInput, SweepFilesThatAreNotUtf8AreRefusedByEveryCommandBeforeAnythingIsSent) {
  std::string utf16;
  for (char c : std::string("name: u\nseeds: 1\nexperiments:\n  A: {}\n")) utf16 += {c, '\0'};
  const std::vector<std::pair<std::string, std::string>> files = {
      {Write("latin1.yaml", "name: l\nseeds: 1\nexperiments:\n  A:\n    label: \"caf\xE9\"\n"),
       ": not UTF-8 at byte 51 (line 5)"},
      {Write("invalid.yaml", "name: i\nseeds: 1\nexperiments:\n  A: {label: \"\xE2\x82\"}\n"),
       ": not UTF-8 at byte 45 (line 4)"},
      {Write("utf16.yaml", utf16), ": not UTF-8 at byte 2 (line 1)"},
  };
  for (const auto& [path, message] : files) {
    for (const std::vector<std::string>& command : CommandsReading(path)) {
      const auto r = Gpsfarm(command);
      EXPECT_EQ(r.exit_code, 2) << Join(command) << "\n" << r.err;
      EXPECT_NE(r.err.find(path + message), std::string::npos) << Join(command) << "\n" << r.err;
      EXPECT_EQ(r.err.find("libprotobuf"), std::string::npos) << Join(command) << "\n" << r.err;
    }
  }
  EXPECT_FALSE(fs::exists(dir_ / "run.db"));  // `run` refused the file before starting anything
}

// Failure 3: binary garbage was refused, but with one line of 4,214 characters echoing its bytes.
// Now every message quotes input as a short escaped excerpt: whatever the file holds, the error
// is a few short lines of printable UTF-8.
TEST_F(UntrustedInput, BinaryGarbageIsRefusedWithShortPrintableMessages) {
  std::uint32_t state = 12345;
  const auto next = [&state] {
    state = state * 1664525u + 1013904223u;
    return state >> 24;
  };
  std::string letters_and_high_bytes, letters, random_bytes;
  for (int i = 0; i < 4200; ++i) {
    const std::uint32_t r = next();
    letters_and_high_bytes += static_cast<char>(r < 128 ? 'a' + r % 26 : r);
    letters += static_cast<char>('a' + r % 26);
    random_bytes += static_cast<char>(r);
  }
  std::ifstream elf("/bin/sh", std::ios::binary);
  std::string executable(4096, '\0');
  elf.read(executable.data(), static_cast<std::streamsize>(executable.size()));
  for (const auto& [name, bytes] :
       std::vector<std::pair<std::string, std::string>>{{"scalar.yaml", letters_and_high_bytes},
                                                        {"letters.yaml", letters},
                                                        {"random.yaml", random_bytes},
                                                        {"elf.yaml", executable}}) {
    const std::string path = Write(name, bytes);
    for (const std::vector<std::string>& command : CommandsReading(path)) {
      const auto r = Gpsfarm(command);
      EXPECT_EQ(r.exit_code, 2) << Join(command);
      std::string why;
      EXPECT_TRUE(IsShortPrintableText(r.err, 300, &why)) << Join(command) << ": " << why << "\n"
                                                          << r.err.substr(0, 400);
      EXPECT_LT(r.err.size(), 2000u) << Join(command);
    }
  }
}

// Failure 4: a top-level `description` of the wrong type was accepted (the store took the text);
// inside an experiment the same mistake was refused. One schema for both, one message.
TEST_F(UntrustedInput, ATopLevelDescriptionOfTheWrongTypeIsRefusedLikeAnExperimentsOne) {
  const std::string top =
      Write("top.yaml", "name: d\nseeds: 1\ndescription: {a: [1, 2]}\nexperiments:\n  A: {}\n");
  const std::string inner =
      Write("inner.yaml", "name: d\nseeds: 1\nexperiments:\n  A:\n    description: {a: [1, 2]}\n");
  for (const auto& [path, message] : std::vector<std::pair<std::string, std::string>>{
           {top, ":3:14: description: expected a string, got a map"},
           {inner, ":5:18: experiments.A.description: expected a string, got a map"}}) {
    for (const std::vector<std::string>& command : CommandsReading(path)) {
      const auto r = Gpsfarm(command);
      EXPECT_EQ(r.exit_code, 2) << Join(command) << "\n" << r.err;
      EXPECT_NE(r.err.find(path + message), std::string::npos) << Join(command) << "\n" << r.err;
    }
  }
}

}  // namespace
}  // namespace gps
