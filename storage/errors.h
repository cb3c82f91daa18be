#pragma once

// The two kinds of bad input of docs/SPEC.md §5, as typed exceptions.
// The message is the `WHERE: WHAT` part of `lucent: error: WHERE: WHAT`: it names the file (and
// key, frame or pixel) first. The CLI maps DataError to exit status 1 and ConfigError to 2.

#include <stdexcept>
#include <string>

namespace lucent {

// The data or a file was bad (exit status 1): a truncated EXR, a malformed manifest, a run file
// that is not ours. Nodes catch it per frame or per pixel and count the item as skipped.
class DataError : public std::runtime_error {
 public:
  explicit DataError(const std::string& what) : std::runtime_error(what) {}
};

// A usage or configuration error (exit status 2): an unknown or mistyped key in a YAML file, a
// value out of range. Raised before any work starts.
class ConfigError : public std::runtime_error {
 public:
  explicit ConfigError(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace lucent
