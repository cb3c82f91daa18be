#pragma once

// Fixtures shared by the fitters' tests and benchmarks (library lucent_model_fixtures, never
// linked into the product): camera-like sample layouts, synthetic values from a known model,
// and the NIST StRD Lanczos problems.

#include "model/exp_fitter.h"
#include "model/exp_profile.h"

#include <array>
#include <cstdint>
#include <random>

namespace lucent::fixtures {

// Every pixel centre of a grid with the given pitch within radius_mm of the lit pixel (at the
// origin), the lit pixel excluded: distances repeat up to 8 times, as on a camera. Values zero.
PointSamples GridSamples(double pitch_mm, double radius_mm, int channels);

// Fills the values of s from a model, with lognormal multiplicative noise of std `noise`.
void Synthesize(const PointModel& truth, double noise, std::mt19937* rng, PointSamples* s);
void Synthesize(const PointModel& truth, double noise, uint32_t seed, PointSamples* s);

// The NIST StRD Lanczos problems: y = b1 e^{-b2 x} + b3 e^{-b4 x} + b5 e^{-b6 x} at
// x = 0, 0.05, ..., 1.15; Lanczos1, 2, 3 are one function rounded to 13, 6 and 5 digits.
// Certified values are for plain least squares.
using LanczosValues = std::array<double, 24>;
using LanczosParameters = std::array<double, 6>;  // b1..b6

inline constexpr LanczosValues kLanczos1 = {
    2.513400000000E+00, 2.044333373291E+00, 1.668404436564E+00, 1.366418021208E+00,
    1.123232487372E+00, 9.268897180037E-01, 7.679338563728E-01, 6.388775523106E-01,
    5.337835317402E-01, 4.479363617347E-01, 3.775847884350E-01, 3.197393199326E-01,
    2.720130773746E-01, 2.324965529032E-01, 1.996589546065E-01, 1.722704126914E-01,
    1.493405660168E-01, 1.300700206922E-01, 1.138119324644E-01, 1.000415587559E-01,
    8.833209084540E-02, 7.833544019350E-02, 6.976693743449E-02, 6.239312536719E-02};
inline constexpr LanczosValues kLanczos2 = {
    2.51340E+00, 2.04433E+00, 1.66840E+00, 1.36642E+00, 1.12323E+00, 9.26890E-01,
    7.67934E-01, 6.38878E-01, 5.33784E-01, 4.47936E-01, 3.77585E-01, 3.19739E-01,
    2.72013E-01, 2.32497E-01, 1.99659E-01, 1.72270E-01, 1.49341E-01, 1.30070E-01,
    1.13812E-01, 1.00042E-01, 8.83321E-02, 7.83354E-02, 6.97669E-02, 6.23931E-02};
inline constexpr LanczosValues kLanczos3 = {
    2.5134, 2.0443, 1.6684, 1.3664, 1.1232, 0.9269, 0.7679, 0.6389, 0.5338, 0.4479, 0.3776, 0.3197,
    0.2720, 0.2325, 0.1997, 0.1723, 0.1493, 0.1301, 0.1138, 0.1000, 0.0883, 0.0783, 0.0698, 0.0624};

inline constexpr LanczosParameters kLanczosCertified1 = {9.5100000027E-02,
                                                         1.0000000001E+00,
                                                         8.6070000013E-01,
                                                         3.0000000002E+00,
                                                         1.5575999998E+00,
                                                         5.0000000001E+00};
inline constexpr LanczosParameters kLanczosCertified2 = {9.6251029939E-02,
                                                         1.0057332849E+00,
                                                         8.6424689056E-01,
                                                         3.0078283915E+00,
                                                         1.5529016879E+00,
                                                         5.0028798100E+00};
inline constexpr LanczosParameters kLanczosCertified3 = {8.6816414977E-02,
                                                         9.5498101505E-01,
                                                         8.4400777463E-01,
                                                         2.9515951832E+00,
                                                         1.5825685901E+00,
                                                         4.9863565084E+00};
// Certified residual sum of squares of Lanczos3 (final_cost is half of it).
inline constexpr double kLanczosCertifiedRss3 = 1.6117193594E-08;

// NIST's two starting points.
inline constexpr LanczosParameters kLanczosStart1 = {1.2, 0.3, 5.6, 5.5, 6.5, 7.6};
inline constexpr LanczosParameters kLanczosStart2 = {0.5, 0.7, 3.6, 4.2, 4.0, 6.3};

// The 24 abscissae x_i = 0.05 i.
LanczosValues LanczosX();

// b1..b6 as a profile ordered by decreasing fall-off.
ExpProfile LanczosProfile(const LanczosParameters& b);

// Options for certified-digit work: absolute objective, no stopping short, no order reduction,
// a QR polish, one plain LM run (no stall chunks).
ExpFitOptions LanczosOptions();

}  // namespace lucent::fixtures
