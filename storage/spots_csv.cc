#include "storage/spots_csv.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>

#include "storage/errors.h"

namespace lucent {

std::ostream& operator<<(std::ostream& os, const SpotRow& row) {
  return os << "SpotRow{" << row.id << ", " << row.x_px << ", " << row.y_px << "}";
}

std::vector<SpotRow> ReadSpotsCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw DataError(path + ": cannot be read");
  std::vector<SpotRow> rows;
  std::set<int> ids;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    if (number == 1 && line.rfind("id", 0) == 0) continue;
    std::istringstream fields(line);
    std::string id, x, y, extra;
    SpotRow row;
    char* end = nullptr;
    bool ok = std::getline(fields, id, ',') && std::getline(fields, x, ',') &&
              std::getline(fields, y, ',') && !std::getline(fields, extra, ',');
    if (ok) {
      const long v = std::strtol(id.c_str(), &end, 10);
      ok = !id.empty() && *end == '\0' && v >= 0 && v <= 9999;
      row.id = static_cast<int>(v);
    }
    if (ok) {
      row.x_px = std::strtod(x.c_str(), &end);
      ok = !x.empty() && *end == '\0' && std::isfinite(row.x_px);
    }
    if (ok) {
      row.y_px = std::strtod(y.c_str(), &end);
      ok = !y.empty() && *end == '\0' && std::isfinite(row.y_px);
    }
    if (!ok)
      throw DataError(path + ": line " + std::to_string(number) +
                      ": expected id,x_px,y_px (id 0..9999, finite pixel positions), got '" +
                      line + "'");
    if (!ids.insert(row.id).second)
      throw DataError(path + ": line " + std::to_string(number) + ": id " +
                      std::to_string(row.id) + " appears twice");
    rows.push_back(row);
  }
  if (rows.empty()) throw DataError(path + ": no spots listed");
  return rows;
}

}  // namespace lucent
