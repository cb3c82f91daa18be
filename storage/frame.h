#pragma once

// One camera frame in memory: a float image with 1-3 named channels, interleaved per pixel.
// Pixel (x, y) is column x and row y of the data window (SPEC.md §1); `origin_x/origin_y` is the
// data window's minimum corner as stored in the EXR file, kept so that frames with another data
// window can be told apart.

#include <cstddef>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

namespace lucent {

// A float image, channels interleaved: value of channel ch at (x, y) is
// pixels[(y * width + x) * channels.size() + ch].
struct Frame {
  // Width and height of the data window in pixels.
  int width = 0;
  int height = 0;
  // The data window's minimum corner in the file's pixel space.
  int origin_x = 0;
  int origin_y = 0;
  // Channel names in the order they are interleaved ("R", "G", "B" or "Y").
  std::vector<std::string> channels;
  // width * height * channels.size() values in frame units (linear).
  std::vector<float> pixels;

  int num_channels() const { return static_cast<int>(channels.size()); }
  size_t index(int x, int y, int ch = 0) const {
    return (static_cast<size_t>(y) * width + x) * channels.size() + ch;
  }
  float at(int x, int y, int ch = 0) const { return pixels[index(x, y, ch)]; }
  float& at(int x, int y, int ch = 0) { return pixels[index(x, y, ch)]; }

  // Allocates a zero image of the given size and channels.
  static Frame Zeros(int width, int height, std::vector<std::string> channels) {
    Frame f;
    f.width = width;
    f.height = height;
    f.channels = std::move(channels);
    f.pixels.assign(static_cast<size_t>(width) * height * f.channels.size(), 0.0f);
    return f;
  }
};

inline std::ostream& operator<<(std::ostream& os, const Frame& f) {
  os << "Frame{" << f.width << "x" << f.height << " at (" << f.origin_x << "," << f.origin_y
     << "), channels";
  for (const std::string& c : f.channels) os << " " << c;
  return os << "}";
}

}  // namespace lucent
