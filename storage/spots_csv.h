#pragma once

// Spot lists as CSV (SPEC.md §2-3): `id,x_px,y_px` rows, as truth/heldout.csv and
// `lucent render --spots` use them, with an optional header line.

#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// One listed spot.
struct SpotRow {
  // 0..9999 (output files are named with it zero-padded to 4 digits); unique within a list.
  int id = 0;
  // Sub-pixel position in pixel units (SPEC.md §1).
  double x_px = 0.0;
  double y_px = 0.0;
};

std::ostream& operator<<(std::ostream& os, const SpotRow& row);

// Reads a list; DataError "PATH: line N: ..." for a malformed row, a duplicate id or an empty
// list, "PATH: cannot be read" when it cannot be opened.
std::vector<SpotRow> ReadSpotsCsv(const std::string& path);

}  // namespace lucent
