#pragma once

// Runs the built `lucent` binary (path from LUCENT_BINARY, which lucent_add_test sets) and
// captures what it printed and its exit status: the fixture of every end-to-end test.

#include <ostream>
#include <string>
#include <vector>

namespace lucent::testing {

// What one run of the binary gave.
struct RunResult {
  // Exit status; 128 + N when signal N killed it, -1 when it could not be run.
  int exit_code = -1;
  std::string out;
  std::string err;
};

std::ostream& operator<<(std::ostream& os, const RunResult& r);

// The lines of `text`, without their line breaks.
std::vector<std::string> Lines(const std::string& text);

// The lines of `text` that are messages of SPEC.md section 3 (`lucent: error: ...`).
std::vector<std::string> ErrorLines(const std::string& text);

// Path of the binary under test; empty when LUCENT_BINARY is not set.
std::string Binary();

// Runs the binary with `args`, stdin from /dev/null, and captures stdout, stderr and the status.
RunResult RunLucent(const std::vector<std::string>& args);

// Runs `program` (a path, or a name looked up in PATH) with `args` the same way: the scripts
// that end-to-end tests drive (scripts/scipy_fit.py).
RunResult RunProgram(const std::string& program, const std::vector<std::string>& args);

}  // namespace lucent::testing
