#include "nodes/spot_detector.h"

#include "nodes/noise_floor.h"
#include "storage/errors.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <ceres/tiny_solver.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <span>
#include <vector>

namespace lucent {
namespace {

// Quality is capped so that noise-free frames get a finite figure.
constexpr double kMaxQuality = 1e6;

// Median of the finite values of the image; 0 when there are none.
double FiniteMedian(const cv::Mat& image) {
  std::vector<float> v;
  v.reserve(image.total());
  for (int y = 0; y < image.rows; ++y) {
    const float* row = image.ptr<float>(y);
    for (int x = 0; x < image.cols; ++x)
      if (std::isfinite(row[x])) v.push_back(row[x]);
  }
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

// Robust noise sigma of a one-channel image (the fourth-difference MAD of noise_floor.h); 0
// for an image too small to hold a stencil.
double ImageNoiseSigma(const cv::Mat& image) {
  Frame frame = Frame::Zeros(image.cols, image.rows, {"Y"});
  for (int y = 0; y < image.rows; ++y)
    std::copy_n(image.ptr<float>(y), image.cols, frame.pixels.begin() + y * image.cols);
  NoiseFloorOptions options;
  options.max_samples_per_frame = 1 << 20;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  try {
    return EstimateNoiseFloor(frame, nan, nan, options).noise_floor;
  } catch (const DataError&) {
    return 0.0;
  }
}

// Centroid (pixel-centre convention) of the weights max(0, min(I, clip) - level) over a window.
bool ClippedCentroid(const cv::Mat& image,
                     const cv::Rect& window,
                     double clip,
                     double level,
                     double* x_px,
                     double* y_px) {
  cv::Mat w;
  cv::min(image(window), clip, w);
  w -= level;
  cv::threshold(w, w, 0.0, 0.0, cv::THRESH_TOZERO);
  const cv::Moments m = cv::moments(w, /*binaryImage=*/false);
  if (!(m.m00 > 0.0)) return false;
  *x_px = window.x + m.m10 / m.m00 + 0.5;
  *y_px = window.y + m.m01 / m.m00 + 0.5;
  return true;
}

// Fits the Gaussian bell log(I - b) = a0 + a1 x + a2 y + a3 (x^2 + y^2) by weighted least
// squares to the unsaturated pixels of `window` that stand more than `min_height` above the
// background b; the centre is (-a1, -a2) / (2 a3). Leaves (*x_px, *y_px) when it cannot, or when
// the centre lies outside the bounding box of the saturated pixels (`plateau`): a rim that the
// frame's edge cuts can put it well outside (up to a pixel outside the frame, measured).
bool FitRimBell(const cv::Mat& image,
                const cv::Mat& saturated,
                const cv::Rect& window,
                const cv::Rect& plateau,
                double background,
                double min_height,
                double* x_px,
                double* y_px) {
  // Coordinates relative to the start keep the normal equations well conditioned.
  const double x0 = *x_px, y0 = *y_px;
  std::vector<double> rows, rhs;
  for (int y = window.y; y < window.y + window.height; ++y) {
    const float* row = image.ptr<float>(y);
    const uint8_t* sat_row = saturated.ptr<uint8_t>(y);
    for (int x = window.x; x < window.x + window.width; ++x) {
      const double v = row[x] - background;
      if (sat_row[x] || !(v > min_height)) continue;
      const double dx = x + 0.5 - x0, dy = y + 0.5 - y0;
      // Weight v: the rows are scaled by sqrt of the weight v^2.
      rows.insert(rows.end(), {v, v * dx, v * dy, v * (dx * dx + dy * dy)});
      rhs.push_back(v * std::log(v));
    }
  }
  const int n = static_cast<int>(rhs.size());
  if (n < 6) return false;
  cv::Mat a(n, 4, CV_64F, rows.data()), b(n, 1, CV_64F, rhs.data()), p;
  if (!cv::solve(a, b, p, cv::DECOMP_QR)) return false;
  const double a3 = p.at<double>(3);
  if (!(a3 < 0.0)) return false;
  const double cx = x0 - p.at<double>(1) / (2.0 * a3), cy = y0 - p.at<double>(2) / (2.0 * a3);
  // A bell's plateau surrounds its centre, so the centre lies within the plateau's pixels.
  if (!(cx >= plateau.x && cx <= plateau.x + plateau.width && cy >= plateau.y &&
        cy <= plateau.y + plateau.height))
    return false;
  *x_px = cx;
  *y_px = cy;
  return true;
}

// The image bilinearly interpolated at (x_px, y_px) between the four pixel centres around it;
// false when one of them is outside the image or bad.
bool MirrorValue(const cv::Mat& image, const cv::Mat& bad, double x_px, double y_px, double* value) {
  const double u = x_px - 0.5, v = y_px - 0.5;
  const int x0 = static_cast<int>(std::floor(u)), y0 = static_cast<int>(std::floor(v));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= image.cols || y0 + 1 >= image.rows) return false;
  const double fx = u - x0, fy = v - y0;
  double sum = 0.0;
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 2; ++i) {
      if (bad.at<uint8_t>(y0 + j, x0 + i)) return false;
      sum += (i ? fx : 1.0 - fx) * (j ? fy : 1.0 - fy) * image.at<float>(y0 + j, x0 + i);
    }
  *value = sum;
  return true;
}

// The fixed point of the Gaussian-window centroid (see the header), started at (*x_px, *y_px).
// Returns the iterations taken; leaves the start when the weights vanish or it runs away.
// Pixels marked in `bad` (CV_8U, or empty for none) take the value of their mirror image through
// the current centre, interpolated bilinearly between the four pixel centres around it (or are
// left out when one of those is bad or outside): for a point-symmetric spot that is the value
// they would have, so a missing pixel neither pulls nor pushes the centroid.
int RefineCentre(const cv::Mat& image,
                 const cv::Mat& bad,
                 double background,
                 double s,
                 const SpotDetectorOptions& options,
                 double* x_px,
                 double* y_px) {
  const int radius = static_cast<int>(std::ceil(4.0 * s));
  const double inv_two_s2 = 1.0 / (2.0 * s * s);
  const double x_start = *x_px, y_start = *y_px;
  double cx = x_start, cy = y_start;
  int it = 0;
  while (it < options.max_iterations) {
    ++it;
    const int px = static_cast<int>(std::floor(cx)), py = static_cast<int>(std::floor(cy));
    // Near the frame's edge the window is cut symmetrically about the centre (to the pixels whose
    // centres lie closer to it than the edge does): a window cut on one side only pulls the
    // centroid away from the edge, by up to a pixel (measured before this rule).
    const double hx = std::max(0.5, std::min(cx, image.cols - cx));
    const double hy = std::max(0.5, std::min(cy, image.rows - cy));
    int x0 = std::max(0, px - radius), x1 = std::min(image.cols - 1, px + radius);
    int y0 = std::max(0, py - radius), y1 = std::min(image.rows - 1, py + radius);
    if (hx < radius + 0.5) {
      x0 = std::max(x0, static_cast<int>(std::ceil(cx - hx - 0.5)));
      x1 = std::min(x1, static_cast<int>(std::floor(cx + hx - 0.5)));
    }
    if (hy < radius + 0.5) {
      y0 = std::max(y0, static_cast<int>(std::ceil(cy - hy - 0.5)));
      y1 = std::min(y1, static_cast<int>(std::floor(cy + hy - 0.5)));
    }
    double sw = 0.0, sx = 0.0, sy = 0.0;
    for (int y = y0; y <= y1; ++y) {
      const float* row = image.ptr<float>(y);
      const uint8_t* bad_row = bad.empty() ? nullptr : bad.ptr<uint8_t>(y);
      const double dy = y + 0.5 - cy;
      for (int x = x0; x <= x1; ++x) {
        const double dx = x + 0.5 - cx;
        double value = row[x];
        if (bad_row && bad_row[x] && !MirrorValue(image, bad, cx - dx, cy - dy, &value)) continue;
        const double w = std::exp(-(dx * dx + dy * dy) * inv_two_s2) * (value - background);
        sw += w;
        sx += w * dx;
        sy += w * dy;
      }
    }
    if (!(sw > 0.0)) break;
    const double step_x = sx / sw, step_y = sy / sw;
    cx += step_x;
    cy += step_y;
    if (std::hypot(cx - x_start, cy - y_start) > 2.0 * radius) break;
    if (std::hypot(step_x, step_y) < options.tolerance_px) {
      *x_px = cx;
      *y_px = cy;
      return it;
    }
  }
  if (std::hypot(cx - x_start, cy - y_start) <= 2.0 * radius && std::isfinite(cx) &&
      std::isfinite(cy)) {
    *x_px = cx;
    *y_px = cy;
  }
  return it;
}

// One pixel of the beam fit: its column and row, its value, and whether that value is only a
// lower bound (a channel was saturated, so the channel mean is at most the true mean).
struct BeamPixel {
  int x = 0;
  int y = 0;
  double value = 0.0;
  bool at_least = false;
};

// Widest window of the beam fit (pixels per axis).
constexpr int kMaxBeamWindow = 48;
// Bounds of the beam model: the reflection's sigma, and the glow's scale l over that sigma.
constexpr double kMinBeamSigmaPx = 0.25;
constexpr double kMinGlowToBeamWidth = 1.5;
constexpr double kMinGlowWidthPx = 1.0;
// Most Levenberg-Marquardt iterations of one beam fit.
constexpr int kMaxBeamIterations = 50;
// The starts of sigma and l of the beam fit (pixels).
constexpr std::array kBeamSigmaGridPx{0.5, 0.7, 1.0, 1.4, 2.0, 3.0};
constexpr std::array kGlowWidthGridPx{1.5, 4.0, 10.0};

// The beam model of the header, in parameters relative to a start (x0, y0) and a height scale h
// (so that every parameter is of order one):
//   p = (cx - x0, cy - y0, ln(A / h), ln sigma, ln(B / h), ln l, (b0 - b) / h, e1, e2),
//   m_i / h = A/h gx_i gy_i + B/h q_i^2 (1 + re_i^2 / l^2)^(-3/2) + (b0 - b)/h,
// gx_i = the mass of N(cx, sigma^2) on [x_i, x_i + 1) (gy_i likewise); for the offset (dx, dy) of
// the pixel's centre from (cx, cy), re_i^2 = (1 + e1) dx^2 + (1 - e1) dy^2 + 2 e2 dx dy (an
// ellipse; a circle when e1 = e2 = 0) and q_i^2 = re_i^2 / (dx^2 + dy^2). The residual is
// (m_i - I_i) / h; for a saturated pixel it is min(0, m_i - I_i) / h (the model may exceed the
// clipped value, not fall short of it). A and B are positive through their logarithms (of
// opposite signs, a reflection and a glow could cancel each other anywhere), and the parameters
// are kept to sigma >= kMinBeamSigmaPx, l >= kMinGlowWidthPx, l >= kMinGlowToBeamWidth sigma
// (else the glow could play the reflection) and e1^2 + e2^2 < 0.81: outside, the cost is
// infinite, which makes Levenberg-Marquardt reject the step. With a fixed sigma (the sweep's
// beam, SpotDetectorOptions::beam_sigma_px) the reflection's sigma is that, whatever p[3] holds,
// and the Jacobian's column of ln sigma is zero.
class BeamCost {
 public:
  static constexpr int kNumParameters = 9;
  using Parameters = Eigen::Matrix<double, kNumParameters, 1>;

  BeamCost(const std::vector<BeamPixel>& pixels,
           const cv::Rect& window,
           double x0,
           double y0,
           double background,
           double scale,
           double fixed_sigma_px = 0.0)
      : pixels_(pixels),
        window_(window),
        x0_(x0),
        y0_(y0),
        b_(background),
        inv_h_(1.0 / scale),
        log_fixed_sigma_(fixed_sigma_px > 0.0 ? std::log(fixed_sigma_px) : 0.0),
        fixed_sigma_(fixed_sigma_px > 0.0) {}

  // The sum of squared residuals at p (infinity outside the bounds); with `residuals` (n) and
  // `jacobian` (n x 9, column-major), also the residuals and their Jacobian there.
  double Evaluate(const Parameters& p,
                  double* residuals = nullptr,
                  double* jacobian = nullptr) const {
    const int n = static_cast<int>(pixels_.size());
    const double log_sigma = fixed_sigma_ ? log_fixed_sigma_ : p[3];
    // Outside the bounds (see above) the model is no beam.
    if (!(log_sigma > std::log(kMinBeamSigmaPx) && log_sigma < std::log(20.0) &&
          p[5] - log_sigma > std::log(kMinGlowToBeamWidth) && p[5] > std::log(kMinGlowWidthPx) &&
          p[5] < std::log(200.0) && p[7] * p[7] + p[8] * p[8] < 0.81 && p[2] < 30.0 &&
          p[4] < 30.0)) {
      if (residuals) std::fill_n(residuals, n, std::numeric_limits<double>::quiet_NaN());
      return std::numeric_limits<double>::infinity();
    }
    const double cx = x0_ + p[0], cy = y0_ + p[1];
    const double sigma = std::exp(log_sigma), l = std::exp(p[5]);
    // Per column and row: the Gaussian's mass over the pixel and its derivatives by the centre
    // and by ln sigma, from erf and the density at the pixel's two edges.
    double gx[kMaxBeamWindow], dgx_c[kMaxBeamWindow], dgx_s[kMaxBeamWindow];
    double gy[kMaxBeamWindow], dgy_c[kMaxBeamWindow], dgy_s[kMaxBeamWindow];
    Masses(window_.x, window_.width, cx, sigma, gx, dgx_c, dgx_s);
    Masses(window_.y, window_.height, cy, sigma, gy, dgy_c, dgy_s);
    const double a = std::exp(p[2]), glow = std::exp(p[4]), inv_l2 = 1.0 / (l * l);
    const double e1 = p[7], e2 = p[8];
    double sum_sq = 0.0;
    Parameters row;
    for (int i = 0; i < n; ++i) {
      const BeamPixel& px = pixels_[i];
      const int ix = px.x - window_.x, iy = px.y - window_.y;
      const double dx = px.x + 0.5 - cx, dy = px.y + 0.5 - cy;
      // The glow: the Plummer profile of the elliptic distance re, times the anisotropy's
      // q^2 = re^2 / r^2 (synth/profile_set.h's form; 1 when isotropic).
      const double ex = (1.0 + e1) * dx + e2 * dy, ey = (1.0 - e1) * dy + e2 * dx;
      const double re2 = ex * dx + ey * dy;
      const double rr = dx * dx + dy * dy;
      const double u = 1.0 + re2 * inv_l2;
      const double pl = 1.0 / (u * std::sqrt(u));  // u^(-3/2)
      double q2 = 1.0, dq2_x = 0.0, dq2_y = 0.0, dq2_e1 = 0.0, dq2_e2 = 0.0;
      if (rr > 1e-12) {
        const double inv = 1.0 / rr;
        q2 = re2 * inv;
        dq2_x = 2.0 * (dx * q2 - ex) * inv;
        dq2_y = 2.0 * (dy * q2 - ey) * inv;
        dq2_e1 = (dx * dx - dy * dy) * inv;
        dq2_e2 = 2.0 * dx * dy * inv;
      }
      const double glow_value = glow * q2 * pl;
      const double reflection = a * gx[ix] * gy[iy];
      const double r = reflection + glow_value + p[6] - (px.value - b_) * inv_h_;
      // A saturated pixel only bounds the model from below.
      if (px.at_least && r > 0.0) {
        if (residuals) residuals[i] = 0.0;
        if (jacobian)
          for (int k = 0; k < kNumParameters; ++k) jacobian[k * n + i] = 0.0;
        continue;
      }
      sum_sq += r * r;
      if (residuals) residuals[i] = r;
      if (!jacobian) continue;
      const double k5 = glow * q2 * pl * inv_l2 / u;  // B q^2 u^(-5/2) / l^2
      row << a * dgx_c[ix] * gy[iy] + glow * dq2_x * pl + 3.0 * k5 * ex,
          a * gx[ix] * dgy_c[iy] + glow * dq2_y * pl + 3.0 * k5 * ey, reflection,
          fixed_sigma_ ? 0.0 : a * (dgx_s[ix] * gy[iy] + gx[ix] * dgy_s[iy]), glow_value,
          3.0 * k5 * re2, 1.0, glow * dq2_e1 * pl - 1.5 * k5 * (dx * dx - dy * dy),
          glow * dq2_e2 * pl - 3.0 * k5 * dx * dy;
      for (int k = 0; k < kNumParameters; ++k) jacobian[k * n + i] = row[k];
    }
    return std::isfinite(sum_sq) ? sum_sq : std::numeric_limits<double>::infinity();
  }

  // ceres::TinySolver's interface: the residuals and (column-major) their Jacobian.
  using Scalar = double;
  enum { NUM_RESIDUALS = Eigen::Dynamic, NUM_PARAMETERS = kNumParameters };
  int NumResiduals() const { return static_cast<int>(pixels_.size()); }
  bool operator()(const double* p, double* residuals, double* jacobian) const {
    Evaluate(Eigen::Map<const Parameters>(p), residuals, jacobian);
    return true;
  }

  // The reflection's share of the model (above b) at the window's brightest model pixel.
  double ReflectionShare(const Parameters& p) const {
    const double cx = x0_ + p[0], cy = y0_ + p[1];
    const double sigma = std::exp(fixed_sigma_ ? log_fixed_sigma_ : p[3]), l = std::exp(p[5]);
    double gx[kMaxBeamWindow], gy[kMaxBeamWindow], unused_c[kMaxBeamWindow],
        unused_s[kMaxBeamWindow];
    Masses(window_.x, window_.width, cx, sigma, gx, unused_c, unused_s);
    Masses(window_.y, window_.height, cy, sigma, gy, unused_c, unused_s);
    double brightest = -std::numeric_limits<double>::infinity(), share = 0.0;
    for (const BeamPixel& px : pixels_) {
      const double dx = px.x + 0.5 - cx, dy = px.y + 0.5 - cy;
      const double ex = (1.0 + p[7]) * dx + p[8] * dy, ey = (1.0 - p[7]) * dy + p[8] * dx;
      const double re2 = ex * dx + ey * dy, rr = dx * dx + dy * dy;
      const double u = 1.0 + re2 / (l * l);
      const double glow = std::exp(p[4]) * (rr > 1e-12 ? re2 / rr : 1.0) / (u * std::sqrt(u));
      const double reflection = std::exp(p[2]) * gx[px.x - window_.x] * gy[px.y - window_.y];
      const double m = reflection + glow + p[6];
      if (m > brightest) {
        brightest = m;
        share = reflection / m;
      }
    }
    return share;
  }

  // The mass of N(c, sigma^2) on [start + k, start + k + 1) for k < count, its derivative by c
  // and by ln sigma.
  static void Masses(
      int start, int count, double c, double sigma, double* mass, double* d_c, double* d_s) {
    const double k = 1.0 / (sigma * std::numbers::sqrt2);
    const double density = 1.0 / (sigma * std::sqrt(2.0 * std::numbers::pi));
    double u = start - c;
    double e0 = 0.5 * std::erf(u * k), n0 = density * std::exp(-u * u * k * k), m0 = u * n0;
    for (int i = 0; i < count; ++i) {
      u += 1.0;
      const double e1 = 0.5 * std::erf(u * k), n1 = density * std::exp(-u * u * k * k);
      const double m1 = u * n1;
      mass[i] = e1 - e0;
      d_c[i] = n0 - n1;
      d_s[i] = m0 - m1;
      e0 = e1, n0 = n1, m0 = m1;
    }
  }

 private:
  const std::vector<BeamPixel>& pixels_;
  cv::Rect window_;
  double x0_, y0_, b_, inv_h_, log_fixed_sigma_;
  bool fixed_sigma_;
};

// A fitted centre less than this beyond the frame's edge is taken as on the edge (pixels).
constexpr double kOutsideMarginPx = 0.2;
// A beam fit by the edge whose reflection is less than this share of the model at the brightest
// pixel (BeamFit::reflection_share) is also started kBeyondEdgeStartPx beyond the edge. Spots
// inside the frame, by the edge, have 0.58-0.86 on the analytic scenes (reflection 1.4-2.5x
// the glow); the glows of spots beyond the edge, fitted inside, 0-0.75, most below 0.35.
constexpr double kBeyondStartShare = 0.5;
constexpr int kBeyondEdgeStartPx = 1;

// The point kBeyondEdgeStartPx beyond the edge of a frame of `size` nearest to p, level with p.
cv::Point2d BeyondNearestEdge(const cv::Point2d& p, const cv::Size& size) {
  const double w = size.width, h = size.height, d = kBeyondEdgeStartPx;
  const std::array<double, 4> distance{p.x, w - p.x, p.y, h - p.y};
  switch (std::min_element(distance.begin(), distance.end()) - distance.begin()) {
    case 0:
      return {-d, p.y};
    case 1:
      return {w + d, p.y};
    case 2:
      return {p.x, -d};
    default:
      return {p.x, h + d};
  }
}

// True when (x_px, y_px) lies inside a frame of `size` or less than kOutsideMarginPx beyond it.
bool InsideFrame(double x_px, double y_px, const cv::Size& size) {
  return x_px > -kOutsideMarginPx && y_px > -kOutsideMarginPx &&
         x_px < size.width + kOutsideMarginPx && y_px < size.height + kOutsideMarginPx;
}

// The beam fit's result in frame units.
struct BeamFit {
  double x_px = 0.0;
  double y_px = 0.0;
  // The reflection's sigma (pixels).
  double sigma_px = 0.0;
  int iterations = 0;
  // The fitted parameters of BeamCost and their reference (x0, y0), and the cost there.
  Eigen::Matrix<double, 9, 1> params;
  double x0 = 0.0, y0 = 0.0;
  double cost = 0.0;
  // The reflection's share of the model at the brightest pixel (BeamCost::ReflectionShare, or
  // the local model's after RefineOnBeam).
  double reflection_share = 0.0;
  // The reflection's flux A (frame units: the sum of the reflection over the pixels).
  double reflection_flux = 0.0;
};

// Fits the beam model (BeamCost) to the pixels of `window` that are not bad, from each of
// `starts` (centres in pixel units; the first is the reference): the linear parameters (A, B, b0)
// by least squares for each (sigma, l) of a small grid (saturated pixels taken at their clipped
// value), the best of them by the cost, then Levenberg-Marquardt over all nine parameters; the
// start that ends lowest wins (a start whose fit moves less than 0.5 px and ends at least
// all_starts_within_px from the frame's edge ends the search). False when fewer than 10 unsaturated
// pixels remain or the fit ends on no beam (a centre that moved more than max_move_px from the
// first start to a place inside the frame, non-finite values); a fit that ran out of the frame
// says the spot lies outside it.
bool FitBeam(const cv::Mat& image,
             const cv::Mat& bad,
             const cv::Mat& saturated,
             const cv::Rect& window,
             std::span<const cv::Point2d> starts,
             double background,
             double height,
             double max_move_px,
             double all_starts_within_px,
             double beam_sigma_px,
             BeamFit* fit) {
  std::vector<BeamPixel> pixels;
  pixels.reserve(window.area());
  int saturated_pixels = 0;
  for (int y = window.y; y < window.y + window.height; ++y) {
    const float* row = image.ptr<float>(y);
    const uint8_t* sat_row = saturated.ptr<uint8_t>(y);
    const uint8_t* bad_row = bad.empty() ? nullptr : bad.ptr<uint8_t>(y);
    for (int x = window.x; x < window.x + window.width; ++x) {
      if ((bad_row && bad_row[x]) || !std::isfinite(row[x])) continue;
      pixels.push_back({x, y, row[x], sat_row[x] != 0});
      if (sat_row[x]) ++saturated_pixels;
    }
  }
  if (static_cast<int>(pixels.size()) - saturated_pixels < 10) return false;
  const double x0 = starts[0].x, y0 = starts[0].y;
  const BeamCost cost(pixels, window, x0, y0, background, height, beam_sigma_px);
  using Parameters = BeamCost::Parameters;
  ceres::TinySolver<BeamCost> solver;
  solver.options.max_num_iterations = kMaxBeamIterations;
  solver.options.parameter_tolerance = 1e-4;
  solver.options.function_tolerance = 1e-14;
  solver.options.gradient_tolerance = 1e-14;

  Parameters best;
  double best_cost = std::numeric_limits<double>::infinity();
  int iterations = 0;
  for (const cv::Point2d& start : starts) {
    Parameters initial;
    double initial_cost = std::numeric_limits<double>::infinity();
    // The linear parameters for each (sigma, l) of the grid (sigma: the sweep's where known).
    const std::span<const double> sigma_grid = beam_sigma_px > 0.0
                                                   ? std::span<const double>(&beam_sigma_px, 1)
                                                   : std::span<const double>(kBeamSigmaGridPx);
    for (double sigma : sigma_grid) {
      double gx[kMaxBeamWindow], gy[kMaxBeamWindow], unused_c[kMaxBeamWindow],
          unused_s[kMaxBeamWindow];
      BeamCost::Masses(window.x, window.width, start.x, sigma, gx, unused_c, unused_s);
      BeamCost::Masses(window.y, window.height, start.y, sigma, gy, unused_c, unused_s);
      for (double l : kGlowWidthGridPx) {
        if (l < kMinGlowToBeamWidth * sigma * 1.01) continue;
        Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
        Eigen::Vector3d atb = Eigen::Vector3d::Zero();
        double btb = 0.0;
        // (Saturated pixels count as if they held their clipped value: a start whose
        // reflection reaches up to the plateau.)
        for (const BeamPixel& px : pixels) {
          const double dx = px.x + 0.5 - start.x, dy = px.y + 0.5 - start.y;
          const double q = 1.0 + (dx * dx + dy * dy) / (l * l);
          const Eigen::Vector3d row(
              gx[px.x - window.x] * gy[px.y - window.y], 1.0 / (q * std::sqrt(q)), 1.0);
          const double v = (px.value - background) / height;
          ata += row * row.transpose();
          atb += row * v;
          btb += v * v;
        }
        const Eigen::Vector3d lin = ata.ldlt().solve(atb);
        if (!lin.allFinite()) continue;
        // The linear fit's residual sum of squares, from the normal equations (the cost itself
        // where saturated pixels or a floored amplitude make it another).
        const double c_linear = btb - lin.dot(atb);
        // Both terms start positive (and stay so, in logarithms): a reflection and a glow of
        // opposite signs could cancel each other anywhere.
        constexpr double kFloor = 1e-3;
        Parameters p;
        p << start.x - x0, start.y - y0, std::log(std::max(lin[0], kFloor)), std::log(sigma),
            std::log(std::max(lin[1], kFloor)), std::log(l), lin[2], 0.0, 0.0;
        const double c = saturated_pixels > 0 || lin[0] < kFloor || lin[1] < kFloor
                             ? cost.Evaluate(p)
                             : c_linear;
        if (c < initial_cost) {
          initial_cost = c;
          initial = p;
        }
      }
    }
    if (!std::isfinite(initial_cost)) continue;
    // Cost changes below 1e-7 of the start's end a fit.
    solver.Solve(cost, &initial);
    iterations += solver.summary.iterations;
    const double c = cost.Evaluate(initial);
    if (c < best_cost) {
      best_cost = c;
      best = initial;
    }
    // A fit that stays near its start, and ends farther than all_starts_within_px from the
    // frame's edge, needs no other start.
    const double cx = x0 + initial[0], cy = y0 + initial[1];
    const double edge_px = std::min({cx, cy, image.cols - cx, image.rows - cy});
    if (std::hypot(cx - start.x, cy - start.y) < 0.5 && edge_px >= all_starts_within_px) break;
  }
  if (!std::isfinite(best_cost)) return false;
  if (!best.allFinite() || (std::hypot(best[0], best[1]) > max_move_px &&
                            InsideFrame(x0 + best[0], y0 + best[1], image.size())))
    return false;
  fit->x_px = x0 + best[0];
  fit->y_px = y0 + best[1];
  fit->sigma_px = beam_sigma_px > 0.0 ? beam_sigma_px : std::exp(best[3]);
  fit->iterations = iterations;
  fit->params = best;
  fit->x0 = x0;
  fit->y0 = y0;
  fit->cost = best_cost;
  fit->reflection_share = cost.ReflectionShare(best);
  fit->reflection_flux = std::exp(best[2]) * height;
  return true;
}

// The local beam model of the refinement (see the header): the reflection and a quadratic
// surface for whatever lies under it, in parameters relative to a start (x0, y0) and a height
// scale h:
//   p = (cx - x0, cy - y0, ln(A / h), ln sigma, c0..c5),
//   m_i / h = A/h gx_i gy_i + c0 + c1 u + c2 v + c3 u^2 + c4 u v + c5 v^2,
// (u, v) = the offset of the pixel's centre from (x0, y0), gx_i and gy_i as in BeamCost. A
// saturated pixel only bounds the model from below, as there; sigma stays within
// [kMinBeamSigmaPx, kMaxLocalSigmaPx] (else the cost is infinite).
constexpr double kMaxLocalSigmaPx = 4.0;
class LocalBeamCost {
 public:
  static constexpr int kNumParameters = 10;
  using Parameters = Eigen::Matrix<double, kNumParameters, 1>;

  // fixed_sigma_px > 0: the reflection's sigma is that, not p[3] (whose Jacobian column is 0).
  LocalBeamCost(const std::vector<BeamPixel>& pixels,
                const cv::Rect& window,
                double x0,
                double y0,
                double background,
                double scale,
                double fixed_sigma_px)
      : pixels_(pixels),
        window_(window),
        x0_(x0),
        y0_(y0),
        b_(background),
        inv_h_(1.0 / scale),
        fixed_sigma_px_(fixed_sigma_px) {}

  double Evaluate(const Parameters& p,
                  double* residuals = nullptr,
                  double* jacobian = nullptr) const {
    const int n = static_cast<int>(pixels_.size());
    if (!(p[3] > std::log(kMinBeamSigmaPx) && p[3] < std::log(kMaxLocalSigmaPx) && p[2] < 30.0)) {
      if (residuals) std::fill_n(residuals, n, std::numeric_limits<double>::quiet_NaN());
      return std::numeric_limits<double>::infinity();
    }
    const bool fixed_sigma = fixed_sigma_px_ > 0.0;
    const double sigma = fixed_sigma ? fixed_sigma_px_ : std::exp(p[3]), a = std::exp(p[2]);
    double gx[kMaxBeamWindow], dgx_c[kMaxBeamWindow], dgx_s[kMaxBeamWindow];
    double gy[kMaxBeamWindow], dgy_c[kMaxBeamWindow], dgy_s[kMaxBeamWindow];
    BeamCost::Masses(window_.x, window_.width, x0_ + p[0], sigma, gx, dgx_c, dgx_s);
    BeamCost::Masses(window_.y, window_.height, y0_ + p[1], sigma, gy, dgy_c, dgy_s);
    double sum_sq = 0.0;
    Parameters row;
    for (int i = 0; i < n; ++i) {
      const BeamPixel& px = pixels_[i];
      const int ix = px.x - window_.x, iy = px.y - window_.y;
      const double u = px.x + 0.5 - x0_, v = px.y + 0.5 - y0_;
      const double reflection = a * gx[ix] * gy[iy];
      const double under = p[4] + p[5] * u + p[6] * v + p[7] * u * u + p[8] * u * v + p[9] * v * v;
      const double r = reflection + under - (px.value - b_) * inv_h_;
      if (px.at_least && r > 0.0) {
        if (residuals) residuals[i] = 0.0;
        if (jacobian)
          for (int k = 0; k < kNumParameters; ++k) jacobian[k * n + i] = 0.0;
        continue;
      }
      sum_sq += r * r;
      if (residuals) residuals[i] = r;
      if (!jacobian) continue;
      row << a * dgx_c[ix] * gy[iy], a * gx[ix] * dgy_c[iy], reflection,
          fixed_sigma ? 0.0 : a * (dgx_s[ix] * gy[iy] + gx[ix] * dgy_s[iy]), 1.0, u, v, u * u,
          u * v, v * v;
      for (int k = 0; k < kNumParameters; ++k) jacobian[k * n + i] = row[k];
    }
    return std::isfinite(sum_sq) ? sum_sq : std::numeric_limits<double>::infinity();
  }

  using Scalar = double;
  enum { NUM_RESIDUALS = Eigen::Dynamic, NUM_PARAMETERS = kNumParameters };
  int NumResiduals() const { return static_cast<int>(pixels_.size()); }
  bool operator()(const double* p, double* residuals, double* jacobian) const {
    Evaluate(Eigen::Map<const Parameters>(p), residuals, jacobian);
    return true;
  }

  // The reflection's share of the model (above b) at the window's brightest model pixel.
  double ReflectionShare(const Parameters& p) const {
    const double sigma = fixed_sigma_px_ > 0.0 ? fixed_sigma_px_ : std::exp(p[3]);
    double gx[kMaxBeamWindow], gy[kMaxBeamWindow], unused_c[kMaxBeamWindow],
        unused_s[kMaxBeamWindow];
    BeamCost::Masses(window_.x, window_.width, x0_ + p[0], sigma, gx, unused_c, unused_s);
    BeamCost::Masses(window_.y, window_.height, y0_ + p[1], sigma, gy, unused_c, unused_s);
    double brightest = -std::numeric_limits<double>::infinity(), share = 0.0;
    for (const BeamPixel& px : pixels_) {
      const double u = px.x + 0.5 - x0_, v = px.y + 0.5 - y0_;
      const double reflection = std::exp(p[2]) * gx[px.x - window_.x] * gy[px.y - window_.y];
      const double m =
          reflection + p[4] + p[5] * u + p[6] * v + p[7] * u * u + p[8] * u * v + p[9] * v * v;
      if (m > brightest) {
        brightest = m;
        share = reflection / m;
      }
    }
    return share;
  }

 private:
  const std::vector<BeamPixel>& pixels_;
  cv::Rect window_;
  double x0_, y0_, b_, inv_h_, fixed_sigma_px_;
};

// Half-width of the refinement's window: this many of the fitted sigmas, at least
// kMinLocalRadius pixels (5 x 5 for a beam of sigma <= 0.8 px).
constexpr double kLocalRadiusSigmas = 2.5;
constexpr int kMinLocalRadius = 2;
// The refinement needs this many unsaturated pixels (the model has ten parameters), and at most
// this many saturated ones: a larger plateau hides the reflection's bell, and the beam fit, which
// also uses the rim around it, does better (spot_detector_test.cc, a reflection 5x the glow
// saturated at a quarter of its peak, 5-6 px plateaus: border 0.16 px RMS refined, 0.05 not).
constexpr int kMinLocalPixels = 16;
constexpr int kMaxLocalSaturatedPx = 4;
// A refinement that moves the centre farther than this from its start (pixels) is no refinement.
constexpr double kMaxLocalMovePx = 1.0;
// A spot's reflection must be at least this share of the model at its brightest pixel (the local
// model's, or the beam fit's). Measured: true spots at physical brightness (reflection 1-5x the
// glow beside it) >= 0.40 on the frames of spot_detector_test.cc and >= 0.58 (all but 3 of 4,960)
// on the analytic scenes; the glow of a spot 1-3 px beyond the edge, fitted as a reflection in
// the outermost rows, 0-0.35.
constexpr double kMinReflectionShare = 0.3;

// The refinement (see the header, step 5): the local beam model (LocalBeamCost) over the square of
// half-width max(kMinLocalRadius, kLocalRadiusSigmas * sigma) around the pixel that holds the beam
// fit's centre, moved inside the frame where the edge cuts it; from the beam fit's centre and from
// each of `other_starts`, the linear parameters by least squares there, sigma = beam_sigma_px
// when > 0 (then held), else the beam fit's. The lowest cost of the fits that end within
// kMaxLocalMovePx of their start replaces the beam fit's centre (and sigma) in *fit, unless the
// beam fit explains the window's pixels at least as well or the local reflection is less than
// kMinReflectionShare of the model at its brightest pixel. False (nothing changed) then, or
// when fewer than kMinLocalPixels unsaturated or more than kMaxLocalSaturatedPx saturated pixels
// are in the window.
bool RefineOnBeam(const cv::Mat& image,
                  const cv::Mat& bad,
                  const cv::Mat& saturated,
                  std::span<const cv::Point2d> other_starts,
                  double background,
                  double height,
                  double beam_sigma_px,
                  BeamFit* fit) {
  std::vector<cv::Point2d> starts{cv::Point2d(fit->x_px, fit->y_px)};
  starts.insert(starts.end(), other_starts.begin(), other_starts.end());
  const int radius = std::min(
      std::max(kMinLocalRadius, static_cast<int>(std::ceil(kLocalRadiusSigmas * fit->sigma_px))),
      (kMaxBeamWindow - 1) / 2);
  const int side = 2 * radius + 1;
  if (image.cols < side || image.rows < side) return false;
  const int cx =
      std::clamp(static_cast<int>(std::floor(fit->x_px)), radius, image.cols - 1 - radius);
  const int cy =
      std::clamp(static_cast<int>(std::floor(fit->y_px)), radius, image.rows - 1 - radius);
  const cv::Rect window(cx - radius, cy - radius, side, side);
  std::vector<BeamPixel> pixels;
  pixels.reserve(window.area());
  int unsaturated = 0;
  for (int y = window.y; y < window.y + window.height; ++y) {
    const float* row = image.ptr<float>(y);
    const uint8_t* sat_row = saturated.ptr<uint8_t>(y);
    const uint8_t* bad_row = bad.empty() ? nullptr : bad.ptr<uint8_t>(y);
    for (int x = window.x; x < window.x + window.width; ++x) {
      if ((bad_row && bad_row[x]) || !std::isfinite(row[x])) continue;
      pixels.push_back({x, y, row[x], sat_row[x] != 0});
      if (!sat_row[x]) ++unsaturated;
    }
  }
  if (unsaturated < kMinLocalPixels ||
      static_cast<int>(pixels.size()) - unsaturated > kMaxLocalSaturatedPx)
    return false;
  // The reference of the parameters: the beam fit's centre.
  const double x0 = fit->x_px, y0 = fit->y_px;
  const double sigma =
      beam_sigma_px > 0.0
          ? beam_sigma_px
          : std::clamp(fit->sigma_px, 1.01 * kMinBeamSigmaPx, 0.99 * kMaxLocalSigmaPx);
  const LocalBeamCost cost(pixels, window, x0, y0, background, height, beam_sigma_px);
  ceres::TinySolver<LocalBeamCost> solver;
  solver.options.max_num_iterations = kMaxBeamIterations;
  solver.options.parameter_tolerance = 1e-4;
  solver.options.function_tolerance = 1e-14;
  solver.options.gradient_tolerance = 1e-14;
  LocalBeamCost::Parameters best;
  double best_cost = std::numeric_limits<double>::infinity();
  for (const cv::Point2d& start : starts) {
    // The linear parameters (A/h, c0..c5) at the start, saturated pixels at their clipped value.
    double gx[kMaxBeamWindow], gy[kMaxBeamWindow], unused_c[kMaxBeamWindow],
        unused_s[kMaxBeamWindow];
    BeamCost::Masses(window.x, window.width, start.x, sigma, gx, unused_c, unused_s);
    BeamCost::Masses(window.y, window.height, start.y, sigma, gy, unused_c, unused_s);
    using Linear = Eigen::Matrix<double, 7, 1>;
    Eigen::Matrix<double, 7, 7> ata = Eigen::Matrix<double, 7, 7>::Zero();
    Linear atb = Linear::Zero();
    for (const BeamPixel& px : pixels) {
      const double u = px.x + 0.5 - x0, v = px.y + 0.5 - y0;
      Linear row;
      row << gx[px.x - window.x] * gy[px.y - window.y], 1.0, u, v, u * u, u * v, v * v;
      ata += row * row.transpose();
      atb += row * ((px.value - background) / height);
    }
    const Linear lin = ata.ldlt().solve(atb);
    if (!lin.allFinite() || !(lin[0] > 0.0)) continue;
    LocalBeamCost::Parameters p;
    p << start.x - x0, start.y - y0, std::log(lin[0]), std::log(sigma), lin.tail<6>();
    solver.Solve(cost, &p);
    fit->iterations += solver.summary.iterations;
    const double c = cost.Evaluate(p);
    // A fit that runs away from its start is no refinement.
    if (!p.allFinite() || !std::isfinite(c) ||
        std::hypot(x0 + p[0] - start.x, y0 + p[1] - start.y) > kMaxLocalMovePx)
      continue;
    if (c < best_cost) {
      best_cost = c;
      best = p;
    }
  }
  if (!std::isfinite(best_cost)) return false;
  // The beam fit stays where it explains the window's pixels at least as well, its reflection
  // held to the refinement's sigma where that is the sweep's (so that the two differ only in
  // what lies under the reflection: a glow or a quadratic surface; the saturated beam fit's
  // sigma is free).
  const double beam_cost =
      BeamCost(pixels, window, fit->x0, fit->y0, background, height, beam_sigma_px)
          .Evaluate(fit->params);
  if (beam_cost <= best_cost) return false;
  // And where the local model's reflection is no spot: less than kMinReflectionShare of the
  // model at its brightest pixel (the glow's rise by the edge of a spot outside the frame).
  const double fitted_sigma = beam_sigma_px > 0.0 ? beam_sigma_px : std::exp(best[3]);
  const double share = cost.ReflectionShare(best);
  if (!(share >= kMinReflectionShare)) return false;
  fit->x_px = x0 + best[0];
  fit->y_px = y0 + best[1];
  fit->sigma_px = fitted_sigma;
  fit->reflection_share = share;
  fit->reflection_flux = std::exp(best[2]) * height;
  return true;
}

// The window of the beam fit: the pixels within `radius` of the pixel that holds (x_px, y_px),
// inside a frame of `size`.
cv::Rect BeamWindow(double x_px, double y_px, int radius, const cv::Size& size) {
  const int cx = static_cast<int>(std::floor(x_px)), cy = static_cast<int>(std::floor(y_px));
  return cv::Rect(cx - radius, cy - radius, 2 * radius + 1, 2 * radius + 1) &
         cv::Rect(0, 0, size.width, size.height);
}

// Largest half-width of the beam fit's window; saturated spots use the plateau's rim and at
// least this half-width around their centre.
constexpr int kMaxBeamRadius = (kMaxBeamWindow - 1) / 2;
constexpr int kSaturatedBeamRadius = 4;
// The unsaturated fit's window reaches this many window sigmas (SpotDetectorOptions::
// window_sigma_px, or the spot's own from its half-maximum area) from the centre's pixel (a
// smaller window, 3 sigmas, lost the glow's shape: spots by the edge and outside it failed).
constexpr double kBeamRadiusSigmas = 4.0;
// An unsaturated fit that ends within this of the frame's edge (pixels) is also started from the
// peak pixel's centre.
constexpr double kAllStartsWithinPx = 1.5;

// Ends a located spot: found when its centre lies inside the frame or less than kOutsideMarginPx
// beyond its edge (then moved onto the edge: by the edge, and most in a corner, the fit errs by
// up to ~0.2 px), outside otherwise.
SpotDetection Located(double x_px, double y_px, const cv::Size& size, SpotDetection* result) {
  const double max_x = std::nextafter(static_cast<double>(size.width), 0.0);
  const double max_y = std::nextafter(static_cast<double>(size.height), 0.0);
  const bool inside = InsideFrame(x_px, y_px, size);
  result->x_px = inside ? std::clamp(x_px, 0.0, max_x) : x_px;
  result->y_px = inside ? std::clamp(y_px, 0.0, max_y) : y_px;
  result->status = inside ? SpotStatus::kFound : SpotStatus::kOutside;
  return *result;
}

// True when a blob of pixels (the non-zero pixels of `mask`) is a line rather than a spot: the
// ratio of the axes of its second moments (each pixel a unit square, which adds 1/12 to both)
// exceeds max_elongation. Five pixels in a row are 5:1; a compact plateau is below 2:1.
bool IsLine(const cv::Mat& mask, double max_elongation) {
  const cv::Moments m = cv::moments(mask, /*binaryImage=*/true);
  if (!(m.m00 > 0.0)) return false;
  const double a = m.mu20 / m.m00 + 1.0 / 12.0, c = m.mu02 / m.m00 + 1.0 / 12.0;
  const double b = m.mu11 / m.m00;
  const double mean = 0.5 * (a + c), spread = std::hypot(0.5 * (a - c), b);
  return mean + spread > max_elongation * max_elongation * (mean - spread);
}

// True when the spot's blob holds a second spot: a local maximum (3 x 3; a plateau of equal
// values counts once) other than the peak's that stands second_spot_ratio of the peak's height
// above the background and that the blob, thresholded at `dip` below it, separates from the peak;
// dip = max(second_spot_dip of its own height, second_spot_snr noise sigmas). Noise on the flank
// of one spot makes local maxima too, but none with such a dip.
bool HasSecondPeak(const cv::Mat& image,
                   const cv::Mat& labels,
                   int spot_label,
                   const cv::Rect& blob,
                   cv::Point peak,
                   double background,
                   double height,
                   double blob_threshold,
                   double noise_sigma,
                   const SpotDetectorOptions& options) {
  // Candidates by a plain loop (this runs on every frame; cv::dilate and a labelling of the
  // maxima made the detector 10-25 % slower): a pixel of the blob at least as high as its eight
  // neighbours; of a plateau of equal values only the pixels without an equal neighbour earlier
  // in raster order, which keeps at least one per plateau.
  const double min_value = background + options.second_spot_ratio * height;
  for (int y = blob.y; y < blob.y + blob.height; ++y) {
    const float* row = image.ptr<float>(y);
    const int* label_row = labels.ptr<int>(y);
    for (int x = blob.x; x < blob.x + blob.width; ++x) {
      const float v = row[x];
      if (label_row[x] != spot_label || !(v > min_value) || (x == peak.x && y == peak.y)) continue;
      bool is_max = true;
      for (int dy = -1; dy <= 1 && is_max; ++dy) {
        const int yy = y + dy;
        if (yy < 0 || yy >= image.rows) continue;
        const float* nrow = image.ptr<float>(yy);
        for (int dx = -1; dx <= 1; ++dx) {
          const int xx = x + dx;
          if ((dx == 0 && dy == 0) || xx < 0 || xx >= image.cols) continue;
          const bool earlier = dy < 0 || (dy == 0 && dx < 0);
          if (nrow[xx] > v || (earlier && nrow[xx] == v)) {
            is_max = false;
            break;
          }
        }
      }
      if (!is_max) continue;
      const double level = std::min(background + (1.0 - options.second_spot_dip) * (v - background),
                                    v - options.second_spot_snr * noise_sigma);
      // At or below the blob's own threshold the two are joined by the blob itself.
      if (!(level > blob_threshold)) continue;
      cv::Mat split_labels;
      cv::connectedComponents((image(blob) > level) & (labels(blob) == spot_label),
                              split_labels,
                              8,
                              CV_32S);
      if (split_labels.at<int>(y - blob.y, x - blob.x) !=
          split_labels.at<int>(peak.y - blob.y, peak.x - blob.x))
        return true;
    }
  }
  return false;
}

}  // namespace

bool SpotDetectorOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(saturation > 0.0)) return fail("saturation must be > 0");
  if (!(noise_floor >= 0.0) || !std::isfinite(noise_floor))
    return fail("noise_floor must be finite and >= 0");
  if (!(min_snr > 0.0) || !std::isfinite(min_snr)) return fail("min_snr must be finite and > 0");
  if (!(second_spot_ratio > 0.0 && second_spot_ratio < 1.0))
    return fail("second_spot_ratio must be in (0, 1)");
  if (!(second_spot_snr >= 0.0) || !std::isfinite(second_spot_snr))
    return fail("second_spot_snr must be finite and >= 0");
  if (!(second_spot_dip > 0.0 && second_spot_dip < 1.0))
    return fail("second_spot_dip must be in (0, 1)");
  if (min_spot_area_px < 1) return fail("min_spot_area_px must be at least 1");
  if (max_hot_pixels < 0) return fail("max_hot_pixels must be >= 0");
  if (max_saturated_area_px < 1) return fail("max_saturated_area_px must be at least 1");
  if (!(max_saturated_elongation >= 1.0) || !std::isfinite(max_saturated_elongation))
    return fail("max_saturated_elongation must be finite and >= 1");
  if (!(rim_min_fraction > 0.0 && rim_min_fraction < 1.0))
    return fail("rim_min_fraction must be in (0, 1)");
  if (!(max_bad_pixel_fraction >= 0.0 && max_bad_pixel_fraction <= 1.0))
    return fail("max_bad_pixel_fraction must be in [0, 1]");
  if (!(window_sigma_px >= 0.5 && window_sigma_px <= 10.0))
    return fail("window_sigma_px must be in [0.5, 10]");
  if (!(beam_sigma_px == 0.0 || (beam_sigma_px >= 0.25 && beam_sigma_px <= 4.0)))
    return fail("beam_sigma_px must be 0 (fitted) or in [0.25, 4]");
  if (!(min_reflection_flux == -1.0 ||
        (min_reflection_flux >= 0.0 && std::isfinite(min_reflection_flux))))
    return fail("min_reflection_flux must be 0 (estimated from the sweep), -1 (off) or > 0");
  if (max_iterations < 1) return fail("max_iterations must be at least 1");
  if (!(tolerance_px > 0.0)) return fail("tolerance_px must be > 0");
  return true;
}

std::ostream& operator<<(std::ostream& os, const SpotDetectorOptions& o) {
  return os << "SpotDetectorOptions{saturation=" << o.saturation
            << ", noise_floor=" << o.noise_floor << ", min_snr=" << o.min_snr
            << ", second_spot_ratio=" << o.second_spot_ratio
            << ", second_spot_snr=" << o.second_spot_snr
            << ", second_spot_dip=" << o.second_spot_dip
            << ", min_spot_area_px=" << o.min_spot_area_px
            << ", max_hot_pixels=" << o.max_hot_pixels
            << ", max_saturated_area_px=" << o.max_saturated_area_px
            << ", max_saturated_elongation=" << o.max_saturated_elongation
            << ", rim_min_fraction=" << o.rim_min_fraction
            << ", max_bad_pixel_fraction=" << o.max_bad_pixel_fraction
            << ", window_sigma_px=" << o.window_sigma_px << ", beam_sigma_px=" << o.beam_sigma_px
            << ", min_reflection_flux=" << o.min_reflection_flux << "}";
}

std::string_view ToString(SpotStatus status) {
  switch (status) {
    case SpotStatus::kFound:
      return "found";
    case SpotStatus::kNoSpot:
      return "no_spot";
    case SpotStatus::kTwoSpots:
      return "two_spots";
    case SpotStatus::kSaturatedBlobTooLarge:
      return "saturated_blob_too_large";
    case SpotStatus::kTooManyBadPixels:
      return "too_many_bad_pixels";
    case SpotStatus::kOutside:
      return "outside";
  }
  return "unknown";
}

std::ostream& operator<<(std::ostream& os, SpotStatus status) { return os << ToString(status); }

std::ostream& operator<<(std::ostream& os, const SpotDetection& d) {
  os << "SpotDetection{" << d.status;
  if (d.found() || d.status == SpotStatus::kOutside)
    os << " at (" << d.x_px << ", " << d.y_px << ")";
  os << ", quality=" << d.quality << ", peak=" << d.peak << ", background=" << d.background
     << ", noise_sigma=" << d.noise_sigma << ", blobs=" << d.num_blobs;
  if (d.saturated) os << ", saturated " << d.saturated_area_px << " px";
  if (d.clipped_by_edge) os << ", clipped by the edge";
  if (std::isfinite(d.beam_sigma_px)) os << ", beam_sigma=" << d.beam_sigma_px << " px";
  if (std::isfinite(d.reflection_share)) os << ", reflection_share=" << d.reflection_share;
  if (std::isfinite(d.reflection_flux)) os << ", reflection_flux=" << d.reflection_flux;
  if (d.hot_pixels > 0) os << ", hot_pixels=" << d.hot_pixels;
  if (d.saturated_line_px > 0) os << ", saturated_line_px=" << d.saturated_line_px;
  return os << ", non_finite=" << d.non_finite_values << ", iterations=" << d.iterations << "}";
}

SpotDetection DetectSpot(const Frame& frame, const SpotDetectorOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw ConfigError("spot detector: " + why);
  const int channels = frame.num_channels();
  const size_t expected =
      static_cast<size_t>(std::max(frame.width, 0)) * std::max(frame.height, 0) * channels;
  if (frame.width < 1 || frame.height < 1 || channels < 1 || frame.pixels.size() != expected)
    throw DataError("spot detector: frame has " + std::to_string(frame.pixels.size()) +
                    " values, not width x height x channels = " + std::to_string(expected));

  SpotDetection result;
  // The channel mean, the saturated pixels (any channel), and the count of non-finite values.
  cv::Mat image(frame.height, frame.width, CV_32F);
  cv::Mat saturated = cv::Mat::zeros(frame.height, frame.width, CV_8U);
  const float saturation = static_cast<float>(std::min(options.saturation, 3.0e38));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int y = 0; y < frame.height; ++y) {
    float* row = image.ptr<float>(y);
    uint8_t* sat_row = saturated.ptr<uint8_t>(y);
    for (int x = 0; x < frame.width; ++x) {
      const float* p = &frame.pixels[frame.index(x, y)];
      double sum = 0.0;
      bool finite = true;
      for (int ch = 0; ch < channels; ++ch) {
        if (!std::isfinite(p[ch])) {
          finite = false;
          ++result.non_finite_values;
        } else if (p[ch] >= saturation) {
          sat_row[x] = 1;
        }
        sum += p[ch];
      }
      row[x] = finite ? static_cast<float>(sum / channels) : nan;
      if (!finite) sat_row[x] = 0;
    }
  }
  if (result.non_finite_values > options.max_bad_pixel_fraction * static_cast<double>(expected)) {
    result.status = SpotStatus::kTooManyBadPixels;
    return result;
  }
  const double background = FiniteMedian(image);
  // Bad pixels (non-finite, hot, saturated lines) are set to the background and marked here, so
  // that the refinement leaves them out; empty while there are none.
  cv::Mat bad;
  auto mark_bad = [&](const cv::Rect& box, const cv::Mat& mask) {
    if (bad.empty()) bad = cv::Mat::zeros(image.size(), CV_8U);
    bad(box).setTo(1, mask);
    image(box).setTo(background, mask);
    saturated(box).setTo(0, mask);
  };
  if (result.non_finite_values > 0) {
    // (cv::compare does not see NaN as unequal to itself.)
    cv::Mat non_finite = cv::Mat::zeros(image.size(), CV_8U);
    for (int y = 0; y < image.rows; ++y) {
      const float* row = image.ptr<float>(y);
      uint8_t* mask_row = non_finite.ptr<uint8_t>(y);
      for (int x = 0; x < image.cols; ++x) mask_row[x] = std::isnan(row[x]) ? 1 : 0;
    }
    mark_bad(cv::Rect(0, 0, image.cols, image.rows), non_finite);
  }
  // Saturated lines (rows or columns clipped by the sensor, a scratch that glints) are not spots:
  // a saturated blob whose second moments are more than max_saturated_elongation : 1 is marked
  // bad, and the spot is looked for elsewhere.
  if (cv::countNonZero(saturated) > 0) {
    cv::Mat sat_labels, sat_stats, sat_centroids;
    const int n =
        cv::connectedComponentsWithStats(saturated, sat_labels, sat_stats, sat_centroids, 8, CV_32S);
    for (int label = 1; label < n; ++label) {
      const cv::Rect box(sat_stats.at<int>(label, cv::CC_STAT_LEFT),
                         sat_stats.at<int>(label, cv::CC_STAT_TOP),
                         sat_stats.at<int>(label, cv::CC_STAT_WIDTH),
                         sat_stats.at<int>(label, cv::CC_STAT_HEIGHT));
      const cv::Mat component = sat_labels(box) == label;
      if (!IsLine(component, options.max_saturated_elongation)) continue;
      result.saturated_line_px += sat_stats.at<int>(label, cv::CC_STAT_AREA);
      mark_bad(box, component);
    }
  }
  result.background = background;
  result.noise_sigma = options.noise_floor > 0.0 ? options.noise_floor : ImageNoiseSigma(image);

  // The peak, and the blobs above the spot threshold. A peak whose blob has fewer than
  // min_spot_area_px pixels is a hot pixel (or a small cluster): it is set to the background
  // and the search repeated, so it is neither the spot nor a second one.
  double max_value = 0.0, height = 0.0, threshold = 0.0;
  cv::Point max_loc;
  cv::Mat labels, stats, centroids;
  int num_labels = 0, spot_label = 0;
  for (;;) {
    cv::minMaxLoc(image, nullptr, &max_value, nullptr, &max_loc);
    height = max_value - background;
    result.peak = max_value;
    if (!(height > 0.0) || !(height > options.min_snr * result.noise_sigma)) {
      result.status = SpotStatus::kNoSpot;
      result.quality = height > 0.0 && result.noise_sigma > 0.0 ? height / result.noise_sigma : 0.0;
      return result;
    }
    threshold = background + std::max(options.second_spot_ratio * height,
                                                   options.second_spot_snr * result.noise_sigma);
    cv::Mat above;
    cv::threshold(image, above, threshold, 255.0, cv::THRESH_BINARY);
    above.convertTo(above, CV_8U);
    above.at<uint8_t>(max_loc) = 255;
    num_labels = cv::connectedComponentsWithStats(above, labels, stats, centroids, 8, CV_32S);
    spot_label = labels.at<int>(max_loc);
    if (stats.at<int>(spot_label, cv::CC_STAT_AREA) >= options.min_spot_area_px) break;
    const cv::Mat hot = labels == spot_label;
    result.hot_pixels += cv::countNonZero(hot);
    if (result.hot_pixels > options.max_hot_pixels) {
      result.status = SpotStatus::kTooManyBadPixels;
      return result;
    }
    mark_bad(cv::Rect(0, 0, image.cols, image.rows), hot);
  }
  result.quality = std::min(kMaxQuality, height / std::max(result.noise_sigma, 1e-300));

  // Every blob but the peak's is another spot.
  result.num_blobs = 1;
  for (int label = 1; label < num_labels; ++label)
    if (label != spot_label && stats.at<int>(label, cv::CC_STAT_AREA) >= options.min_spot_area_px)
      ++result.num_blobs;
  if (result.num_blobs > 1) {
    result.status = SpotStatus::kTwoSpots;
    return result;
  }
  const cv::Rect blob(stats.at<int>(spot_label, cv::CC_STAT_LEFT),
                      stats.at<int>(spot_label, cv::CC_STAT_TOP),
                      stats.at<int>(spot_label, cv::CC_STAT_WIDTH),
                      stats.at<int>(spot_label, cv::CC_STAT_HEIGHT));
  // Two spots whose glows join above the threshold make one blob with two peaks.
  if (HasSecondPeak(image,
                    labels,
                    spot_label,
                    blob,
                    max_loc,
                    background,
                    height,
                    threshold,
                    result.noise_sigma,
                    options)) {
    result.num_blobs = 2;
    result.status = SpotStatus::kTwoSpots;
    return result;
  }
  // The blob with a margin of two pixels, inside the frame.
  const cv::Rect window = cv::Rect(blob.x - 2, blob.y - 2, blob.width + 4, blob.height + 4) &
                          cv::Rect(0, 0, frame.width, frame.height);

  // Saturated pixels of the spot's blob.
  cv::Mat in_blob = (labels == spot_label) & (saturated != 0);
  result.saturated_area_px = cv::countNonZero(in_blob);
  if (result.saturated_area_px > 0) {
    result.saturated = true;
    if (result.saturated_area_px > options.max_saturated_area_px) {
      result.status = SpotStatus::kSaturatedBlobTooLarge;
      return result;
    }
    // The plateau itself only fixes the centre to a fraction of its size; the unsaturated
    // pixels of its rim still follow the reflection's bell. Fit log(I - b) = a + b x + c y +
    // d (x^2 + y^2) to them (a Gaussian, weighted by (I - b)^2 for the log's noise); fall
    // back to the blob's centroid when too few rim pixels remain or the fit is not a bell.
    const cv::Moments m = cv::moments(in_blob, /*binaryImage=*/true);
    double x = m.m10 / m.m00 + 0.5;
    double y = m.m01 / m.m00 + 0.5;
    const cv::Point2d plateau_centroid(x, y);
    double clip = 0.0;
    cv::minMaxLoc(image, nullptr, &clip, nullptr, nullptr, in_blob);
    const cv::Rect unclipped_rim(blob.x - 3, blob.y - 3, blob.width + 6, blob.height + 6);
    const cv::Rect rim = unclipped_rim & cv::Rect(0, 0, frame.width, frame.height);
    result.clipped_by_edge = rim != unclipped_rim;
    if (FitRimBell(image,
                   saturated,
                   rim,
                   cv::boundingRect(in_blob),
                   background,
                   std::max(options.min_snr * result.noise_sigma,
                            options.rim_min_fraction * (clip - background)),
                   &x,
                   &y))
      result.iterations = 1;
    // Then the beam model on the unsaturated shoulder, the plateau only bounding it from below.
    const cv::Rect beam = BeamWindow(x, y, kSaturatedBeamRadius, image.size()) | rim;
    BeamFit fit;
    // From the bell's centre and from the plateau's centroid (the bell's can lie off by more
    // than its basin where the rim is no bell: a narrow reflection on a bright glow).
    const std::array starts{cv::Point2d(x, y), plateau_centroid};
    if (beam.width <= kMaxBeamWindow && beam.height <= kMaxBeamWindow &&
        FitBeam(image,
                bad,
                saturated,
                beam,
                starts,
                background,
                clip - background,
                kSaturatedBeamRadius,
                /*all_starts_within_px=*/std::numeric_limits<double>::infinity(),
                // (sigma free: held to the sweep's, the plateau's rim placed it worse on the
                // frames of spot_detector_test.cc, skin1 glow 1x the reflection saturated at half
                // its peak: border 0.094 px RMS held, 0.053 free; the refinement holds it.)
                /*beam_sigma_px=*/0.0,
                &fit)) {
      const std::array refine_starts{plateau_centroid};
      RefineOnBeam(image,
                   bad,
                   saturated,
                   refine_starts,
                   background,
                   clip - background,
                   options.beam_sigma_px,
                   &fit);
      x = fit.x_px;
      y = fit.y_px;
      result.beam_sigma_px = fit.sigma_px;
      result.reflection_share = fit.reflection_share;
      result.reflection_flux = fit.reflection_flux;
      result.iterations = fit.iterations;
    } else if (result.clipped_by_edge) {
      // No beam fit, and the edge cuts the plateau: its centroid (or the rim's bell) is pulled
      // inwards by what the edge hides, by up to several pixels in a corner (a glow saturated
      // at a quarter of the peak, spot_detector_test.cc: 4.7 px). Skipped, not misplaced.
      result.status = SpotStatus::kSaturatedBlobTooLarge;
      return result;
    }
    return Located(x, y, image.size(), &result);
  }

  // Unsaturated: start at the centroid of the blob above half height, refine with the window.
  double x = max_loc.x + 0.5, y = max_loc.y + 0.5;
  ClippedCentroid(image, window, max_value, background + 0.5 * height, &x, &y);
  // The window follows the spot's size (a Gaussian's half-maximum area is 2 pi ln 2 sigma^2),
  // so a wide spot is not measured by its noisy top alone.
  const cv::Mat half = (labels == spot_label) & (image > background + 0.5 * height);
  const double spot_sigma_px =
      std::sqrt(cv::countNonZero(half) / (2.0 * std::numbers::pi * std::numbers::ln2));
  const double window_sigma_px = std::clamp(spot_sigma_px, options.window_sigma_px, 10.0);
  result.iterations = RefineCentre(image, bad, background, window_sigma_px, options, &x, &y);
  // Then the beam model (reflection and glow, see the header) from there.
  const int radius =
      std::min(static_cast<int>(std::ceil(kBeamRadiusSigmas * window_sigma_px)), kMaxBeamRadius);
  const cv::Rect beam = BeamWindow(x, y, radius, image.size());
  result.clipped_by_edge = beam.width < 2 * radius + 1 || beam.height < 2 * radius + 1;
  BeamFit fit;
  // From the refined centroid and, by the edge (where that is pulled inwards), from the peak
  // pixel's centre.
  const cv::Point2d peak(max_loc.x + 0.5, max_loc.y + 0.5);
  const std::array starts{cv::Point2d(x, y), peak};
  bool fitted = FitBeam(image,
                        bad,
                        saturated,
                        beam,
                        starts,
                        background,
                        height,
                        radius,
                        /*all_starts_within_px=*/kAllStartsWithinPx,
                        options.beam_sigma_px,
                        &fit);
  // Where the beam's sigma is known (so that a reflection is the beam's, not a wide share of the
  // glow), a fit by the edge that found no clear reflection inside the frame (or none at all) is
  // also started beyond the edge nearest to the peak: the glow of a spot outside the frame lies
  // in another basin of the cost. The lower cost wins.
  const bool known_beam = options.beam_sigma_px > 0.0;
  if (known_beam && result.clipped_by_edge &&
      (!fitted || (InsideFrame(fit.x_px, fit.y_px, image.size()) &&
                   fit.reflection_share < kBeyondStartShare))) {
    const std::array beyond_start{BeyondNearestEdge(peak, image.size())};
    BeamFit beyond;
    if (FitBeam(image,
                bad,
                saturated,
                beam,
                beyond_start,
                background,
                height,
                radius + kBeyondEdgeStartPx,
                /*all_starts_within_px=*/0.0,
                options.beam_sigma_px,
                &beyond) &&
        (!fitted || beyond.cost < fit.cost)) {
      beyond.iterations += fitted ? fit.iterations : 0;
      fit = beyond;
      fitted = true;
    } else if (fitted) {
      fit.iterations += beyond.iterations;
    }
  }
  if (fitted) {
    const std::array refine_starts{peak};
    RefineOnBeam(
        image, bad, saturated, refine_starts, background, height, options.beam_sigma_px, &fit);
    x = fit.x_px;
    y = fit.y_px;
    result.beam_sigma_px = fit.sigma_px;
    result.iterations += fit.iterations;
    result.reflection_share = fit.reflection_share;
    result.reflection_flux = fit.reflection_flux;
    // Where the sweep's least reflection is given, a spot with a fainter one is not the laser's
    // (step 6): where the light is brightest in the outermost pixels, the glow of a spot beyond
    // the edge; elsewhere, light without the beam's reflection (a stray glint).
    if (options.min_reflection_flux > 0.0 && fit.reflection_flux < options.min_reflection_flux) {
      if (max_loc.x == 0 || max_loc.y == 0 || max_loc.x == image.cols - 1 ||
          max_loc.y == image.rows - 1) {
        Located(x, y, image.size(), &result);
        result.status = SpotStatus::kOutside;
      } else {
        result.status = SpotStatus::kNoSpot;
      }
      return result;
    }
  }
  return Located(x, y, image.size(), &result);
}

namespace {

// A found, unsaturated spot whose window the edge does not cut: what the sweep's beam is read from.
bool IsCleanSpot(const SpotDetection& d) { return d.found() && !d.saturated && !d.clipped_by_edge; }

// The median of `values` (reordered); 0 for none.
double Median(std::vector<double>& values) {
  if (values.empty()) return 0.0;
  const auto mid = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), mid, values.end());
  return *mid;
}

}  // namespace

double SweepBeamSigma(std::span<const SpotDetection> detections) {
  std::vector<double> sigmas;
  for (const SpotDetection& d : detections)
    if (IsCleanSpot(d) && std::isfinite(d.beam_sigma_px)) sigmas.push_back(d.beam_sigma_px);
  if (static_cast<int>(sigmas.size()) < kMinBeamSigmaSpots) return 0.0;
  const double sigma = Median(sigmas);
  return sigma > 0.0 ? std::clamp(sigma, 0.25, 4.0) : 0.0;
}

std::vector<size_t> BeamSampleFrames(size_t num_frames) {
  const size_t n = std::min(num_frames, kBeamSampleFrames);
  std::vector<size_t> frames(n);
  for (size_t k = 0; k < n; ++k) frames[k] = k * num_frames / n;
  return frames;
}

double SweepMinReflectionFlux(std::span<const SpotDetection> detections, double* spread) {
  std::vector<double> logs;
  // Every unsaturated spot, those by the edge too: the rule judges them, and a sweep's few
  // interior spots may all happen to lie on one medium.
  for (const SpotDetection& d : detections)
    if (d.found() && !d.saturated && d.reflection_flux > 0.0 && std::isfinite(d.reflection_flux))
      logs.push_back(std::log(d.reflection_flux));
  if (spread) *spread = std::numeric_limits<double>::quiet_NaN();
  if (static_cast<int>(logs.size()) < kMinBeamSigmaSpots) return -1.0;
  const double median = Median(logs);
  for (double& v : logs) v = std::abs(v - median);
  const double s = 1.4826 * Median(logs);
  if (spread) *spread = s;
  return s <= kMaxReflectionSpread ? kMinReflectionFraction * std::exp(median) : -1.0;
}

SweepBeam EstimateSweepBeam(const SpotDetectorOptions& options,
                            std::span<const Frame> sample_frames) {
  SweepBeam beam{options};
  SpotDetectorOptions& o = beam.options;
  auto detect_all = [sample_frames](SpotDetectorOptions each) {
    each.min_reflection_flux = -1.0;
    std::vector<SpotDetection> spots;
    for (const Frame& frame : sample_frames) spots.push_back(DetectSpot(frame, each));
    return spots;
  };
  if (o.beam_sigma_px == 0.0) {
    o.beam_sigma_px = SweepBeamSigma(detect_all(o));
    beam.beam_sigma_estimated = o.beam_sigma_px > 0.0;
  }
  if (o.min_reflection_flux == 0.0) {
    // (Without the beam's sigma the fit's reflection is no flux of the beam: off.)
    o.min_reflection_flux = o.beam_sigma_px > 0.0
                                ? SweepMinReflectionFlux(detect_all(o), &beam.reflection_spread)
                                : -1.0;
    beam.min_reflection_flux_estimated = o.min_reflection_flux > 0.0;
  }
  return beam;
}

}  // namespace lucent
