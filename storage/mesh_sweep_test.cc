#include "storage/mesh_sweep.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>

#include "storage/errors.h"

namespace lucent {
namespace {

namespace fs = std::filesystem;

std::string PathOf(const std::string& name) {
  return (fs::current_path() / ("mesh_sweep_test_" + name)).string();
}

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = PathOf(name);
  std::ofstream(path) << text;
  return path;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const DataError& e) {
    return e.what();
  }
  return "no error";
}

TEST(MeshSweep, LightsWriteAndReadBack) {
  const std::vector<MeshLightRow> rows = {{0, 5, {1.25, -2, 3e-3}}, {2, 7, {0, 0, 1.0 / 3.0}}};
  const std::string path = PathOf("lights.csv");
  WriteMeshLightsCsv(path, "frame", rows);
  const auto back = ReadMeshLightsCsv(path, "frame", 8);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].frame, 2);
  EXPECT_EQ(back[1].vertex, 7);
  EXPECT_NEAR(back[1].position_mm[2], 1.0 / 3.0, 1e-9);
  EXPECT_EQ(back[0].position_mm, rows[0].position_mm);
  WriteMeshLightsCsv(path, "id", rows);
  EXPECT_EQ(ReadMeshLightsCsv(path, "id", 8).size(), 2u);
}

TEST(MeshSweep, RelightWritesAndReadsBack) {
  const std::string path = PathOf("relight.csv");
  WriteRelightCsv(path, {{0, {{0, 0, -20}, 100.0}}, {1, {{20, 0, 0}, 50.0}}});
  const auto back = ReadRelightCsv(path);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].light.position_mm[2], -20);
  EXPECT_EQ(back[1].light.power, 50.0);
}

TEST(MeshSweep, BadTablesNameFileAndLine) {
  std::string p = Write("h.csv", "id,vertex,x_mm,y_mm,z_mm\n0,1,0,0,0\n");
  EXPECT_EQ(ErrorOf([&] { ReadMeshLightsCsv(p, "frame", 4); }),
            p + ": line 1: expected the header 'frame,vertex,x_mm,y_mm,z_mm', got "
                "'id,vertex,x_mm,y_mm,z_mm'");
  p = Write("range.csv", "frame,vertex,x_mm,y_mm,z_mm\n0,1,0,0,0\n1,4,0,0,0\n");
  EXPECT_EQ(ErrorOf([&] { ReadMeshLightsCsv(p, "frame", 4); }),
            p + ": line 3: vertex 4 out of range (the mesh has 4 vertices)");
  p = Write("dup.csv", "frame,vertex,x_mm,y_mm,z_mm\n0,1,0,0,0\n0,2,0,0,0\n");
  EXPECT_EQ(ErrorOf([&] { ReadMeshLightsCsv(p, "frame", 4); }),
            p + ": line 3: frame 0 appears twice");
  p = Write("nan.csv", "frame,vertex,x_mm,y_mm,z_mm\n0,1,nan,0,0\n");
  EXPECT_EQ(ErrorOf([&] { ReadMeshLightsCsv(p, "frame", 4); }),
            p + ": line 2: expected frame,vertex,x_mm,y_mm,z_mm (frame 0..2147483647, a vertex "
                "index, finite positions), got '0,1,nan,0,0'");
  p = Write("empty.csv", "frame,vertex,x_mm,y_mm,z_mm\n");
  EXPECT_EQ(ErrorOf([&] { ReadMeshLightsCsv(p, "frame", 4); }), p + ": no lights listed");
  p = Write("none.csv", "");
  EXPECT_EQ(ErrorOf([&] { ReadMeshLightsCsv(p, "frame", 4); }),
            p + ": empty (expected the header 'frame,vertex,x_mm,y_mm,z_mm')");
  p = Write("power.csv", "id,x_mm,y_mm,z_mm,power\n0,0,0,0,-1\n");
  EXPECT_EQ(ErrorOf([&] { ReadRelightCsv(p); }),
            p + ": line 2: expected id,x_mm,y_mm,z_mm,power (id 0..9999, finite positions, "
                "power > 0), got '0,0,0,0,-1'");
  EXPECT_EQ(ErrorOf([&] { ReadRelightCsv(PathOf("absent.csv")); }),
            PathOf("absent.csv") + ": cannot be read");
}

}  // namespace
}  // namespace lucent
