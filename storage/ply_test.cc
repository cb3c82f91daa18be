#include "storage/ply.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>

#include "storage/errors.h"

namespace lucent {
namespace {

namespace fs = std::filesystem;

std::string PathOf(const std::string& name) {
  return (fs::current_path() / ("ply_test_" + name)).string();
}

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = PathOf(name);
  std::ofstream(path, std::ios::binary) << text;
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

TEST(Ply, WriteThenReadGivesTheSameMeshAndColours) {
  const TriangleMesh m = IcoSphere(1.5, 2);
  std::vector<std::array<uint8_t, 3>> colours(m.positions.size());
  for (size_t i = 0; i < colours.size(); ++i)
    colours[i] = {static_cast<uint8_t>(i), static_cast<uint8_t>(2 * i), 7};
  const std::string path = PathOf("round.ply");
  WritePly(path, m, colours);
  const PlyMesh back = ReadPly(path);
  ASSERT_EQ(back.mesh.num_vertices(), m.num_vertices());
  ASSERT_EQ(back.mesh.triangles, m.triangles);
  for (int i = 0; i < m.num_vertices(); ++i)
    for (int k = 0; k < 3; ++k)
      EXPECT_EQ(back.mesh.positions[i][k], static_cast<float>(m.positions[i][k]));
  EXPECT_EQ(back.colours, colours);
  WritePly(path, m);
  EXPECT_TRUE(ReadPly(path).colours.empty());
  EXPECT_THROW(WritePly(path, m, {{1, 2, 3}}), std::invalid_argument);
}

TEST(Ply, ReadsAsciiWithQuadsAndExtraProperties) {
  const std::string path = Write("ascii.ply",
                                 "ply\r\nformat ascii 1.0\ncomment a unit square\n"
                                 "element vertex 4\nproperty double x\nproperty double y\n"
                                 "property double z\nproperty float confidence\n"
                                 "element face 1\nproperty list uchar uint vertex_index\n"
                                 "end_header\n0 0 0 1\n1 0 0 1\n1 1 0 1\n0 1 0 1\n4 0 1 2 3\n");
  const PlyMesh p = ReadPly(path);
  EXPECT_EQ(p.mesh.num_vertices(), 4);
  ASSERT_EQ(p.mesh.num_triangles(), 2);
  EXPECT_EQ(p.mesh.triangles[1], (std::array<int32_t, 3>{0, 2, 3}));
  EXPECT_EQ(p.mesh.positions[2], (Vec3{1, 1, 0}));
}

TEST(Ply, BadFilesAreOneLineDataErrors) {
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                           "property float y\nproperty float z\nelement face 1\n"
                           "property list uchar int vertex_indices\nend_header\n";
  const std::string good = head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
  EXPECT_EQ(ErrorOf([&] { ReadPly(Write("good.ply", good)); }), "no error");
  std::string p = Write("range.ply", head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n");
  EXPECT_EQ(ErrorOf([&] { ReadPly(p); }),
            p + ": face 0: vertex index 9 out of range (3 vertices)");
  p = Write("short.ply", head + "0 0 0\n1 0 0\n0 1");
  EXPECT_EQ(ErrorOf([&] { ReadPly(p); }), p + ": truncated (the body ends early)");
  p = Write("nan.ply", head + "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n");
  EXPECT_EQ(ErrorOf([&] { ReadPly(p); }), p + ": vertex 1: position is not finite");
  p = Write("big.ply", "ply\nformat binary_big_endian 1.0\nend_header\n");
  EXPECT_EQ(ErrorOf([&] { ReadPly(p); }), p + ": line 2: unsupported format 'binary_big_endian'");
  p = Write("nohead.ply", "ply\nformat ascii 1.0\nelement vertex 3\n");
  EXPECT_EQ(ErrorOf([&] { ReadPly(p); }), p + ": truncated (the header has no end_header)");
  p = Write("notply.ply", "solid cube\n");
  EXPECT_EQ(ErrorOf([&] { ReadPly(p); }),
            p + ": not a PLY file (it does not start with 'ply')");
  p = Write("count.ply", "ply\nformat ascii 1.0\nelement vertex 99999999999\nend_header\n");
  EXPECT_EQ(ErrorOf([&] { ReadPly(p); }),
            p + ": line 3: element count '99999999999' out of range");
  p = Write("noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                         "element face 0\nproperty list uchar int vertex_indices\nend_header\n1\n");
  EXPECT_EQ(ErrorOf([&] { ReadPly(p); }),
            p + ": element vertex lacks one of the properties x, y, z");
  EXPECT_EQ(ErrorOf([&] { ReadPly(PathOf("missing.ply")); }),
            PathOf("missing.ply") + ": cannot be read");
  // A truncated binary file (a WritePly output cut in half).
  const std::string whole = PathOf("whole.ply");
  WritePly(whole, IcoSphere(1.0, 1));
  const auto size = fs::file_size(whole);
  fs::resize_file(whole, size / 2);
  EXPECT_EQ(ErrorOf([&] { ReadPly(whole); }), whole + ": truncated (the body ends early)");
}

}  // namespace
}  // namespace lucent
