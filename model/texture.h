#pragma once

// The modulation texture rho of Fuchs et al. (MPI-I-2005-4-006), Eqs. 2 and 6.
//
//   Eq. 2  Sd(xi -> xo) = rho(xo) Rd(xi -> xo)
//   Eq. 6  rho(xo) = (1 / |X|) sum_{xi in X} s(xi, xo) / Rd(xi -> xo),
//          X = { xi : t1 > s(xi, xo) > t2 }
//
// Only medium intensities enter Eq. 6: above t2 (the noise floor) camera noise dominates a ratio,
// at or above t1 (saturation, the lit pixel) the measurement is wrong. rho is estimated per exit
// pixel xo and per colour channel; the pipeline streams the lit points through a
// TextureEstimator one sample at a time, so no sample has to be held.
//
// Summation is exact: every ratio s / Rd is rounded once to a 64.64-bit fixed-point number
// (exact for ratios >= 2^-11, an absolute error below 2^-65 otherwise) and the fixed-point sums
// are integers, so rho does not depend on the order of Add() calls nor on how partial
// estimators are merged, bit for bit. Ratios must be below kMaxTextureRatio (2^32); larger ones
// (an Rd that underflowed, a hot pixel) are rejected and counted.
//
// Worked example: t2 = 0.1, t1 = 10, one exit pixel, samples (s, Rd) = (2, 1), (3, 2), (20, 4),
// (0.05, 0.1): the last two lie outside (t2, t1), so rho = (2/1 + 3/2) / 2 = 1.75, count 2.

#include <cstdint>
#include <limits>
#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Eq. 2: the modulated diffuse reflectance Sd = rho(xo) Rd(xi -> xo).
inline double ModulatedRd(double rho, double rd) { return rho * rd; }

// Ratios s / Rd at or above this cannot be summed exactly and are rejected.
inline constexpr double kMaxTextureRatio = 4294967296.0;  // 2^32
// The most samples one (pixel, channel) cell accepts; with kMaxTextureRatio it bounds the
// fixed-point sum below 2^63.
inline constexpr int kMaxTextureCount = std::numeric_limits<int>::max();

// The intensity window X of Eq. 6, in frame units.
struct TextureOptions {
  // t1: samples at or above this (saturated, the lit pixel) are excluded; the pipeline sets it
  // from the sweep's saturation.
  double max_value = std::numeric_limits<double>::max();
  // t2: samples at or below this (under the noise floor) are excluded.
  double min_value = 0.0;

  // True when 0 <= t2 < t1 and both are finite; otherwise says why.
  bool Check(std::string* why) const;
};

std::ostream& operator<<(std::ostream& os, const TextureOptions& options);

// The estimated texture: rho and the number of samples behind it, per pixel and channel.
struct TextureMap {
  // Grid size in pixels and channels.
  int width = 0;
  int height = 0;
  int num_channels = 1;
  // Eq. 6 per pixel and channel, index (y * width + x) * num_channels + ch; 1 where count is 0.
  std::vector<double> rho;
  // Samples that entered rho, same index as rho; 0 marks a pixel the caller must fill or flag.
  std::vector<int> count;
  // Number of (pixel, channel) cells with count 0.
  int num_empty = 0;

  // Index of pixel (x, y), channel ch into rho and count.
  int Index(int x, int y, int ch) const { return (y * width + x) * num_channels + ch; }
  double Rho(int x, int y, int ch) const { return rho[Index(x, y, ch)]; }
  int Count(int x, int y, int ch) const { return count[Index(x, y, ch)]; }
};

std::ostream& operator<<(std::ostream& os, const TextureMap& map);

// How many Add() calls were accepted and why the others were not.
struct TextureCounters {
  // Samples that entered Eq. 6.
  int64_t accepted = 0;
  // Samples outside the window t2 < s < t1.
  int64_t outside_window = 0;
  // Samples with a non-finite s or Rd, Rd <= 0, s / Rd >= kMaxTextureRatio, or whose cell
  // already holds kMaxTextureCount samples.
  int64_t invalid = 0;
};

std::ostream& operator<<(std::ostream& os, const TextureCounters& counters);

// Streaming Eq. 6 over a width x height x num_channels pixel grid.
class TextureEstimator {
 public:
  // Throws std::invalid_argument on a negative size, fewer than 1 channel or options that fail
  // Check().
  TextureEstimator(int width, int height, int num_channels, const TextureOptions& options);

  // Adds one sample s(xi, xo) of exit pixel `pixel_index` (y * width + x) and its prediction
  // Rd(xi -> xo); returns true when it entered Eq. 6. Throws std::out_of_range on a pixel or
  // channel outside the grid.
  bool Add(int pixel_index, int channel, double measured, double predicted_rd);
  // As above for pixel (x, y).
  bool Add(int x, int y, int channel, double measured, double predicted_rd);

  // Adds the sums of an estimator over the same grid (partial estimates from other threads);
  // throws std::invalid_argument when the grids or options differ and std::overflow_error when a
  // cell would exceed kMaxTextureCount samples.
  void Merge(const TextureEstimator& other);

  // rho per pixel and channel from everything added so far; may be called at any time.
  TextureMap Finalize() const;

  int width() const { return width_; }
  int height() const { return height_; }
  int num_channels() const { return num_channels_; }
  const TextureOptions& options() const { return options_; }
  const TextureCounters& counters() const { return counters_; }

 private:
  // A sum of 64.64 fixed-point ratios: integer part and fraction in units of 2^-64.
  struct FixedSum {
    uint64_t integer = 0;
    uint64_t fraction = 0;
  };

  int width_;
  int height_;
  int num_channels_;
  TextureOptions options_;
  // Per (pixel, channel): the exact sum of ratios and the number of ratios.
  std::vector<FixedSum> sum_;
  std::vector<int> count_;
  TextureCounters counters_;
};

}  // namespace lucent
