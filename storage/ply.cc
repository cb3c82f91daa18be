#include "storage/ply.h"

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "storage/errors.h"

namespace lucent {

namespace {

namespace fs = std::filesystem;

// The most vertices or faces a file may declare: far above any scanned object, low enough that a
// corrupt count cannot make the reader allocate the machine away.
constexpr int64_t kMaxElements = 50'000'000;

enum class PlyType { kChar, kUChar, kShort, kUShort, kInt, kUInt, kFloat, kDouble };

bool ParseType(const std::string& name, PlyType* type) {
  static const std::pair<const char*, PlyType> kNames[] = {
      {"char", PlyType::kChar},     {"int8", PlyType::kChar},      {"uchar", PlyType::kUChar},
      {"uint8", PlyType::kUChar},   {"short", PlyType::kShort},    {"int16", PlyType::kShort},
      {"ushort", PlyType::kUShort}, {"uint16", PlyType::kUShort},  {"int", PlyType::kInt},
      {"int32", PlyType::kInt},     {"uint", PlyType::kUInt},      {"uint32", PlyType::kUInt},
      {"float", PlyType::kFloat},   {"float32", PlyType::kFloat},  {"double", PlyType::kDouble},
      {"float64", PlyType::kDouble}};
  for (const auto& [n, t] : kNames) {
    if (name == n) {
      *type = t;
      return true;
    }
  }
  return false;
}

int TypeSize(PlyType t) {
  switch (t) {
    case PlyType::kChar:
    case PlyType::kUChar:
      return 1;
    case PlyType::kShort:
    case PlyType::kUShort:
      return 2;
    case PlyType::kInt:
    case PlyType::kUInt:
    case PlyType::kFloat:
      return 4;
    case PlyType::kDouble:
      return 8;
  }
  return 0;
}

bool IsIntegral(PlyType t) { return t != PlyType::kFloat && t != PlyType::kDouble; }

struct Property {
  std::string name;
  PlyType type = PlyType::kFloat;
  bool is_list = false;
  PlyType count_type = PlyType::kUChar;
};

struct Element {
  std::string name;
  int64_t count = 0;
  std::vector<Property> properties;
};

// Reads values one at a time from the body, ascii or binary little-endian.
class BodyReader {
 public:
  BodyReader(std::istream& in, bool ascii, const std::string& path)
      : in_(in), ascii_(ascii), path_(path) {}

  double Read(PlyType type) {
    if (ascii_) {
      std::string token;
      if (!(in_ >> token)) throw DataError(path_ + ": truncated (the body ends early)");
      char* end = nullptr;
      const double v = std::strtod(token.c_str(), &end);
      if (*end != '\0') throw DataError(path_ + ": '" + token + "' is not a number");
      return v;
    }
    unsigned char bytes[8];
    const int n = TypeSize(type);
    if (!in_.read(reinterpret_cast<char*>(bytes), n))
      throw DataError(path_ + ": truncated (the body ends early)");
    // The machines Lucent runs on are little-endian, as is the format it reads.
    switch (type) {
      case PlyType::kChar: {
        int8_t v;
        std::memcpy(&v, bytes, 1);
        return v;
      }
      case PlyType::kUChar:
        return bytes[0];
      case PlyType::kShort: {
        int16_t v;
        std::memcpy(&v, bytes, 2);
        return v;
      }
      case PlyType::kUShort: {
        uint16_t v;
        std::memcpy(&v, bytes, 2);
        return v;
      }
      case PlyType::kInt: {
        int32_t v;
        std::memcpy(&v, bytes, 4);
        return v;
      }
      case PlyType::kUInt: {
        uint32_t v;
        std::memcpy(&v, bytes, 4);
        return v;
      }
      case PlyType::kFloat: {
        float v;
        std::memcpy(&v, bytes, 4);
        return v;
      }
      case PlyType::kDouble: {
        double v;
        std::memcpy(&v, bytes, 8);
        return v;
      }
    }
    return 0.0;
  }

 private:
  std::istream& in_;
  bool ascii_;
  const std::string& path_;
};

std::string At(const std::string& path, int line) {
  return path + ": line " + std::to_string(line) + ": ";
}

}  // namespace

PlyMesh ReadPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path + ": cannot be read");
  std::string line;
  int number = 0;
  auto next_line = [&]() {
    if (!std::getline(in, line)) throw DataError(path + ": truncated (the header has no end_header)");
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
  };
  next_line();
  if (line != "ply") throw DataError(path + ": not a PLY file (it does not start with 'ply')");
  bool ascii = false;
  bool have_format = false;
  std::vector<Element> elements;
  while (true) {
    next_line();
    std::istringstream words(line);
    std::string word;
    if (!(words >> word)) continue;
    if (word == "end_header") break;
    if (word == "comment" || word == "obj_info") continue;
    if (word == "format") {
      std::string format, version;
      words >> format >> version;
      if (format == "ascii") {
        ascii = true;
      } else if (format == "binary_little_endian") {
        ascii = false;
      } else {
        throw DataError(At(path, number) + "unsupported format '" + format + "'");
      }
      have_format = true;
    } else if (word == "element") {
      Element e;
      std::string count;
      if (!(words >> e.name >> count))
        throw DataError(At(path, number) + "expected 'element NAME COUNT'");
      char* end = nullptr;
      const long long c = std::strtoll(count.c_str(), &end, 10);
      if (*end != '\0' || c < 0 || c > kMaxElements)
        throw DataError(At(path, number) + "element count '" + count + "' out of range");
      e.count = c;
      elements.push_back(e);
    } else if (word == "property") {
      if (elements.empty()) throw DataError(At(path, number) + "property before any element");
      Property p;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string count_type, item_type;
        words >> count_type >> item_type >> p.name;
        p.is_list = true;
        if (!ParseType(count_type, &p.count_type) || !IsIntegral(p.count_type) ||
            !ParseType(item_type, &p.type))
          throw DataError(At(path, number) + "unsupported list property '" + line + "'");
      } else {
        words >> p.name;
        if (!ParseType(type, &p.type))
          throw DataError(At(path, number) + "unknown property type '" + type + "'");
      }
      if (p.name.empty()) throw DataError(At(path, number) + "property without a name");
      elements.back().properties.push_back(p);
    } else {
      throw DataError(At(path, number) + "unknown header line '" + line + "'");
    }
  }
  if (!have_format) throw DataError(path + ": the header has no format line");

  PlyMesh out;
  bool have_vertices = false, have_faces = false;
  BodyReader body(in, ascii, path);
  for (const Element& e : elements) {
    if (e.name == "vertex") {
      int ix = -1, iy = -1, iz = -1, ir = -1, ig = -1, ib = -1;
      for (int k = 0; k < static_cast<int>(e.properties.size()); ++k) {
        const Property& p = e.properties[k];
        if (p.is_list) continue;
        if (p.name == "x") ix = k;
        if (p.name == "y") iy = k;
        if (p.name == "z") iz = k;
        if (p.name == "red") ir = k;
        if (p.name == "green") ig = k;
        if (p.name == "blue") ib = k;
      }
      if (ix < 0 || iy < 0 || iz < 0)
        throw DataError(path + ": element vertex lacks one of the properties x, y, z");
      const bool colours = ir >= 0 && ig >= 0 && ib >= 0;
      out.mesh.positions.resize(e.count);
      if (colours) out.colours.resize(e.count);
      std::vector<double> values(e.properties.size());
      for (int64_t i = 0; i < e.count; ++i) {
        for (size_t k = 0; k < e.properties.size(); ++k) {
          const Property& p = e.properties[k];
          if (p.is_list) {
            const double n = body.Read(p.count_type);
            for (int64_t j = 0; j < static_cast<int64_t>(n); ++j) body.Read(p.type);
          } else {
            values[k] = body.Read(p.type);
          }
        }
        out.mesh.positions[i] = {values[ix], values[iy], values[iz]};
        if (colours) {
          auto to_byte = [](double v) {
            return static_cast<uint8_t>(std::min(255.0, std::max(0.0, v)));
          };
          out.colours[i] = {to_byte(values[ir]), to_byte(values[ig]), to_byte(values[ib])};
        }
      }
      have_vertices = true;
    } else if (e.name == "face") {
      int list = -1;
      for (int k = 0; k < static_cast<int>(e.properties.size()); ++k) {
        const Property& p = e.properties[k];
        if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) list = k;
      }
      if (list < 0) throw DataError(path + ": element face lacks a vertex_indices list");
      if (!IsIntegral(e.properties[list].type))
        throw DataError(path + ": face vertex indices are not integers");
      std::vector<int64_t> corners;
      for (int64_t f = 0; f < e.count; ++f) {
        for (size_t k = 0; k < e.properties.size(); ++k) {
          const Property& p = e.properties[k];
          if (!p.is_list) {
            body.Read(p.type);
            continue;
          }
          const double n = body.Read(p.count_type);
          if (static_cast<int>(k) != list) {
            for (int64_t j = 0; j < static_cast<int64_t>(n); ++j) body.Read(p.type);
            continue;
          }
          if (n < 3 || n > 255)
            throw DataError(path + ": face " + std::to_string(f) + ": " +
                            std::to_string(static_cast<int64_t>(n)) + " corners (3..255 allowed)");
          corners.resize(static_cast<size_t>(n));
          for (auto& c : corners) {
            const double v = body.Read(p.type);
            if (v < 0 || v >= static_cast<double>(out.mesh.positions.size()) || !have_vertices)
              throw DataError(path + ": face " + std::to_string(f) + ": vertex index " +
                              std::to_string(static_cast<int64_t>(v)) + " out of range (" +
                              std::to_string(out.mesh.positions.size()) + " vertices)");
            c = static_cast<int64_t>(v);
          }
          for (size_t j = 1; j + 1 < corners.size(); ++j) {
            out.mesh.triangles.push_back({static_cast<int32_t>(corners[0]),
                                          static_cast<int32_t>(corners[j]),
                                          static_cast<int32_t>(corners[j + 1])});
          }
        }
      }
      have_faces = true;
    } else {
      // Another element (edges, materials): read past it.
      for (int64_t i = 0; i < e.count; ++i) {
        for (const Property& p : e.properties) {
          if (p.is_list) {
            const double n = body.Read(p.count_type);
            for (int64_t j = 0; j < static_cast<int64_t>(n); ++j) body.Read(p.type);
          } else {
            body.Read(p.type);
          }
        }
      }
    }
  }
  if (!have_vertices) throw DataError(path + ": the file has no vertex element");
  if (!have_faces) throw DataError(path + ": the file has no face element");
  std::string why;
  if (!out.mesh.Check(&why)) throw DataError(path + ": " + why);
  return out;
}

void WritePly(const std::string& path,
              const TriangleMesh& mesh,
              const std::vector<std::array<uint8_t, 3>>& colours) {
  if (!colours.empty() && colours.size() != mesh.positions.size())
    throw std::invalid_argument("WritePly: " + std::to_string(colours.size()) +
                                " colours for " + std::to_string(mesh.positions.size()) +
                                " vertices");
  static std::atomic<int> counter{0};
  const fs::path target(path);
  fs::path temp = target;
  temp += ".tmp-" + std::to_string(getpid()) + "-" + std::to_string(counter.fetch_add(1));
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    if (!out) throw DataError(path + ": cannot be written");
    out << "ply\nformat binary_little_endian 1.0\ncomment written by lucent, positions in mm\n"
        << "element vertex " << mesh.positions.size() << "\n"
        << "property float x\nproperty float y\nproperty float z\n";
    if (!colours.empty())
      out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    out << "element face " << mesh.triangles.size() << "\n"
        << "property list uchar int vertex_indices\nend_header\n";
    for (size_t i = 0; i < mesh.positions.size(); ++i) {
      for (int k = 0; k < 3; ++k) {
        const float v = static_cast<float>(mesh.positions[i][k]);
        out.write(reinterpret_cast<const char*>(&v), 4);
      }
      if (!colours.empty()) out.write(reinterpret_cast<const char*>(colours[i].data()), 3);
    }
    for (const auto& t : mesh.triangles) {
      const uint8_t n = 3;
      out.write(reinterpret_cast<const char*>(&n), 1);
      out.write(reinterpret_cast<const char*>(t.data()), 12);
    }
    out.flush();
    if (!out) {
      std::error_code ec;
      fs::remove(temp, ec);
      throw DataError(path + ": cannot be written");
    }
  }
  std::error_code ec;
  fs::rename(temp, target, ec);
  if (ec) {
    fs::remove(temp, ec);
    throw DataError(path + ": cannot be written (" + ec.message() + ")");
  }
}

}  // namespace lucent
