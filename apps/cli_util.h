#pragma once

// Small helpers shared by the sub-commands: the checks of their Args::Check() and the peak
// memory of their summaries.

#include <sys/resource.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <string>

namespace lucent {

// Returns false and explains in `why` when a required path option was given as "".
inline bool CheckNotEmpty(const std::string& value, const std::string& option, std::string* why) {
  if (value.empty()) {
    *why = option + ": must not be empty";
    return false;
  }
  return true;
}

// Parses a spot position "X,Y" in pixel units into finite numbers.
inline bool ParseSpotPx(const std::string& text, double* x_px, double* y_px) {
  const std::string::size_type comma = text.find(',');
  if (comma == std::string::npos) return false;
  const std::string parts[2] = {text.substr(0, comma), text.substr(comma + 1)};
  double values[2];
  for (int i = 0; i < 2; ++i) {
    const char* begin = parts[i].c_str();
    char* end = nullptr;
    errno = 0;
    values[i] = std::strtod(begin, &end);
    if (parts[i].empty() || end == begin || *end != '\0' || errno != 0 ||
        !std::isfinite(values[i])) {
      return false;
    }
  }
  *x_px = values[0];
  *y_px = values[1];
  return true;
}

// Peak resident memory of this process in MiB (getrusage).
inline double PeakMemoryMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // ru_maxrss is in KiB on Linux
}

}  // namespace lucent
