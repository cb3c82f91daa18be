#include "storage/spots_csv.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>

#include "storage/errors.h"

namespace lucent {
namespace {

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = (std::filesystem::current_path() / ("spots_csv_" + name)).string();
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

TEST(SpotsCsv, ReadsRowsWithOrWithoutHeader) {
  const auto rows = ReadSpotsCsv(Write("ok.csv", "id,x_px,y_px\n0,1.5,2.25\r\n7,10,0.5\n\n"));
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[1].id, 7);
  EXPECT_EQ(rows[0].x_px, 1.5);
  EXPECT_EQ(rows[0].y_px, 2.25);
  EXPECT_EQ(ReadSpotsCsv(Write("nohead.csv", "3,4,5\n")).front().id, 3);
}

TEST(SpotsCsv, BadRowsNameFileAndLine) {
  std::string p = Write("bad.csv", "id,x_px,y_px\n0,1,2\n1,abc,2\n");
  EXPECT_EQ(ErrorOf([&] { ReadSpotsCsv(p); }),
            p + ": line 3: expected id,x_px,y_px (id 0..9999, finite pixel positions), got "
                "'1,abc,2'");
  p = Write("dup.csv", "0,1,2\n0,3,4\n");
  EXPECT_EQ(ErrorOf([&] { ReadSpotsCsv(p); }), p + ": line 2: id 0 appears twice");
  p = Write("extra.csv", "0,1,2,3\n");
  EXPECT_NE(ErrorOf([&] { ReadSpotsCsv(p); }).find(": line 1: expected"), std::string::npos);
  p = Write("inf.csv", "0,inf,2\n");
  EXPECT_NE(ErrorOf([&] { ReadSpotsCsv(p); }).find(": line 1: expected"), std::string::npos);
  p = Write("neg.csv", "-1,1,2\n");
  EXPECT_NE(ErrorOf([&] { ReadSpotsCsv(p); }).find(": line 1: expected"), std::string::npos);
  p = Write("empty.csv", "id,x_px,y_px\n");
  EXPECT_EQ(ErrorOf([&] { ReadSpotsCsv(p); }), p + ": no spots listed");
  EXPECT_EQ(ErrorOf([] { ReadSpotsCsv("/nonexistent/h.csv"); }), "/nonexistent/h.csv: cannot be read");
}

}  // namespace
}  // namespace lucent
