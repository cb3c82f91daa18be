#include "storage/mesh_sweep.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <limits>
#include <set>
#include <sstream>

#include "storage/errors.h"

namespace lucent {

namespace {

// Splits a CSV line into fields (no quoting: the tables hold numbers only).
std::vector<std::string> Fields(const std::string& line) {
  std::vector<std::string> out;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) out.push_back(field);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

bool ParseInt(const std::string& s, long lo, long hi, int* out) {
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || v < lo || v > hi) return false;
  *out = static_cast<int>(v);
  return true;
}

bool ParseFinite(const std::string& s, double* out) {
  char* end = nullptr;
  *out = std::strtod(s.c_str(), &end);
  return !s.empty() && *end == '\0' && std::isfinite(*out);
}

// Reads the lines of a table after its header; `header` must be its first line.
template <typename RowFn>
void ReadTable(const std::string& path, const std::string& header, RowFn row) {
  std::ifstream in(path);
  if (!in) throw DataError(path + ": cannot be read");
  std::string line;
  int number = 0;
  bool have_header = false;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    if (!have_header) {
      if (line != header)
        throw DataError(path + ": line " + std::to_string(number) + ": expected the header '" +
                        header + "', got '" + line + "'");
      have_header = true;
      continue;
    }
    row(number, line);
  }
  if (!have_header) throw DataError(path + ": empty (expected the header '" + header + "')");
}

std::string LineAt(const std::string& path, int number) {
  return path + ": line " + std::to_string(number) + ": ";
}

void WriteText(const std::string& path, const std::string& text) {
  const std::string temp = path + ".tmp";
  {
    std::ofstream out(temp, std::ios::trunc);
    out << text;
    out.flush();
    if (!out) throw DataError(path + ": cannot be written");
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0) {
    std::remove(temp.c_str());
    throw DataError(path + ": cannot be written");
  }
}

}  // namespace

std::ostream& operator<<(std::ostream& os, const MeshLightRow& row) {
  return os << "MeshLightRow{" << row.frame << ", vertex " << row.vertex << ", ("
            << row.position_mm[0] << "," << row.position_mm[1] << "," << row.position_mm[2]
            << ") mm}";
}

std::ostream& operator<<(std::ostream& os, const RelightRow& row) {
  return os << "RelightRow{" << row.id << ", " << row.light << "}";
}

std::vector<MeshLightRow> ReadMeshLightsCsv(const std::string& path,
                                            const std::string& first_column,
                                            int num_vertices) {
  const std::string header = first_column + ",vertex,x_mm,y_mm,z_mm";
  // Held-out ids name files NNNN.exr; frame indices only need to fit an int.
  const long max_first = first_column == "id" ? 9999 : std::numeric_limits<int>::max();
  std::vector<MeshLightRow> rows;
  std::set<int> seen;
  ReadTable(path, header, [&](int number, const std::string& line) {
    const std::vector<std::string> f = Fields(line);
    MeshLightRow row;
    const bool ok = f.size() == 5 && ParseInt(f[0], 0, max_first, &row.frame) &&
                    ParseInt(f[1], 0, std::numeric_limits<int>::max(), &row.vertex) &&
                    ParseFinite(f[2], &row.position_mm[0]) &&
                    ParseFinite(f[3], &row.position_mm[1]) &&
                    ParseFinite(f[4], &row.position_mm[2]);
    if (!ok)
      throw DataError(LineAt(path, number) + "expected " + header + " (" + first_column +
                      " 0.." + std::to_string(max_first) +
                      ", a vertex index, finite positions), got '" + line + "'");
    if (row.vertex >= num_vertices)
      throw DataError(LineAt(path, number) + "vertex " + std::to_string(row.vertex) +
                      " out of range (the mesh has " + std::to_string(num_vertices) +
                      " vertices)");
    if (!seen.insert(row.frame).second)
      throw DataError(LineAt(path, number) + first_column + " " + std::to_string(row.frame) +
                      " appears twice");
    rows.push_back(row);
  });
  if (rows.empty()) throw DataError(path + ": no lights listed");
  return rows;
}

void WriteMeshLightsCsv(const std::string& path,
                        const std::string& first_column,
                        const std::vector<MeshLightRow>& rows) {
  std::ostringstream out;
  out << std::setprecision(9) << first_column << ",vertex,x_mm,y_mm,z_mm\n";
  for (const MeshLightRow& r : rows) {
    out << r.frame << "," << r.vertex << "," << r.position_mm[0] << "," << r.position_mm[1] << ","
        << r.position_mm[2] << "\n";
  }
  WriteText(path, out.str());
}

std::vector<RelightRow> ReadRelightCsv(const std::string& path) {
  const std::string header = "id,x_mm,y_mm,z_mm,power";
  std::vector<RelightRow> rows;
  std::set<int> seen;
  ReadTable(path, header, [&](int number, const std::string& line) {
    const std::vector<std::string> f = Fields(line);
    RelightRow row;
    const bool ok = f.size() == 5 && ParseInt(f[0], 0, 9999, &row.id) &&
                    ParseFinite(f[1], &row.light.position_mm[0]) &&
                    ParseFinite(f[2], &row.light.position_mm[1]) &&
                    ParseFinite(f[3], &row.light.position_mm[2]) &&
                    ParseFinite(f[4], &row.light.power) && row.light.power > 0.0;
    if (!ok)
      throw DataError(LineAt(path, number) + "expected " + header +
                      " (id 0..9999, finite positions, power > 0), got '" + line + "'");
    if (!seen.insert(row.id).second)
      throw DataError(LineAt(path, number) + "id " + std::to_string(row.id) + " appears twice");
    rows.push_back(row);
  });
  if (rows.empty()) throw DataError(path + ": no lights listed");
  return rows;
}

void WriteRelightCsv(const std::string& path, const std::vector<RelightRow>& rows) {
  std::ostringstream out;
  out << std::setprecision(9) << "id,x_mm,y_mm,z_mm,power\n";
  for (const RelightRow& r : rows) {
    out << r.id << "," << r.light.position_mm[0] << "," << r.light.position_mm[1] << ","
        << r.light.position_mm[2] << "," << r.light.power << "\n";
  }
  WriteText(path, out.str());
}

}  // namespace lucent
