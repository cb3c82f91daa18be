#pragma once

// Small helpers shared by the sub-commands: the checks of their Args::Check() and the peak
// memory of their summaries.

#include <sys/resource.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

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

// Parses min_count..max_count comma-separated finite numbers ("1,2.5,-3") into `values`.
inline bool ParseNumberList(const std::string& text,
                            size_t min_count,
                            size_t max_count,
                            std::vector<double>* values) {
  values->clear();
  std::string::size_type begin = 0;
  while (true) {
    const std::string::size_type comma = text.find(',', begin);
    const std::string part =
        text.substr(begin, comma == std::string::npos ? std::string::npos : comma - begin);
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(part.c_str(), &end);
    if (part.empty() || end == part.c_str() || *end != '\0' || errno != 0 || !std::isfinite(v))
      return false;
    values->push_back(v);
    if (comma == std::string::npos) break;
    begin = comma + 1;
  }
  return values->size() >= min_count && values->size() <= max_count;
}

// "WIDTHxHEIGHT" with both in 1..8192.
inline bool ParseImageSize(const std::string& text, int* width, int* height) {
  const std::string::size_type x = text.find('x');
  if (x == std::string::npos) return false;
  std::vector<double> w, h;
  if (!ParseNumberList(text.substr(0, x), 1, 1, &w) ||
      !ParseNumberList(text.substr(x + 1), 1, 1, &h))
    return false;
  if (w[0] != std::floor(w[0]) || h[0] != std::floor(h[0]) || w[0] < 1 || h[0] < 1 ||
      w[0] > 8192 || h[0] > 8192)
    return false;
  *width = static_cast<int>(w[0]);
  *height = static_cast<int>(h[0]);
  return true;
}

// Peak resident memory of this process in MiB (getrusage).
inline double PeakMemoryMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // ru_maxrss is in KiB on Linux
}

}  // namespace lucent
