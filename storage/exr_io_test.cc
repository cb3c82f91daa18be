#include "storage/exr_io.h"

#include "storage/errors.h"

#include <gtest/gtest.h>

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfTiledOutputFile.h>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <unistd.h>

namespace lucent {
namespace {

namespace fs = std::filesystem;

// A fresh folder per test, removed afterwards.
class ExrIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("lucent_exr_io_" + std::to_string(getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  fs::path dir_;
};

// A frame whose values span many octaves, so half rounding shows everywhere.
Frame Ramp(int width, int height, std::vector<std::string> channels) {
  Frame f = Frame::Zeros(width, height, std::move(channels));
  for (size_t i = 0; i < f.pixels.size(); ++i) {
    f.pixels[i] = static_cast<float>(std::pow(1.37, static_cast<double>(i % 40) - 20.0) *
                                     (1.0 + 0.001 * static_cast<double>(i)));
  }
  return f;
}

std::string DataErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const DataError& e) {
    return e.what();
  }
  return "no DataError";
}

TEST_F(ExrIoTest, FloatRoundTripIsExact) {
  const Frame f = Ramp(17, 9, {"R", "G", "B"});
  WriteExrFrame(Path("a.exr"), f, ExrPixelType::kFloat);
  const Frame g = ReadExrFrame(Path("a.exr"), {"R", "G", "B"});
  EXPECT_EQ(g.width, 17);
  EXPECT_EQ(g.height, 9);
  EXPECT_EQ(g.channels, f.channels);
  EXPECT_EQ(g.pixels, f.pixels);
  // Uncompressed files read back the same.
  WriteExrFrame(Path("b.exr"), f, ExrPixelType::kFloat, ExrCompression::kNone);
  EXPECT_EQ(ReadExrFrame(Path("b.exr"), {"R", "G", "B"}).pixels, f.pixels);
  // No temporary file is left beside the target.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir_)) files += e.is_regular_file();
  EXPECT_EQ(files, 2);
}

TEST_F(ExrIoTest, ReadsChannelsInTheRequestedOrder) {
  const Frame f = Ramp(4, 3, {"R", "G", "B"});
  WriteExrFrame(Path("a.exr"), f);
  const Frame g = ReadExrFrame(Path("a.exr"), {"B", "R"});
  ASSERT_EQ(g.channels, (std::vector<std::string>{"B", "R"}));
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 4; ++x) {
      EXPECT_EQ(g.at(x, y, 0), f.at(x, y, 2));
      EXPECT_EQ(g.at(x, y, 1), f.at(x, y, 0));
    }
  // An empty list reads every channel, in the file's (sorted) order.
  EXPECT_EQ(ReadExrFrame(Path("a.exr"), {}).channels, (std::vector<std::string>{"B", "G", "R"}));
  EXPECT_THROW(ReadExrFrame(Path("a.exr"), {"R", "R"}), std::invalid_argument);
}

TEST_F(ExrIoTest, HalfRoundTripIsWithinHalfPrecision) {
  const Frame f = Ramp(16, 16, {"Y"});
  WriteExrFrame(Path("h.exr"), f, ExrPixelType::kHalf);
  const Frame g = ReadExrFrame(Path("h.exr"), {"Y"});
  ASSERT_EQ(g.pixels.size(), f.pixels.size());
  double worst = 0.0;
  for (size_t i = 0; i < f.pixels.size(); ++i) {
    worst = std::max(worst, std::abs(g.pixels[i] / f.pixels[i] - 1.0));
  }
  // Half has an 11-bit significand: round-to-nearest is within 2^-11 relative (normal range).
  EXPECT_LE(worst, /*max_rel_error=*/std::ldexp(1.0, -11));
  EXPECT_GT(worst, 0.0);  // it really was stored as half
}

TEST_F(ExrIoTest, ReadsTiledFiles) {
  const Frame f = Ramp(37, 21, {"G"});
  {
    const Imath::Box2i window(Imath::V2i(0, 0), Imath::V2i(36, 20));
    Imf::Header header(window, window);
    header.channels().insert("G", Imf::Channel(Imf::FLOAT));
    header.setTileDescription(Imf::TileDescription(16, 8, Imf::ONE_LEVEL));
    Imf::TiledOutputFile out(Path("t.exr").c_str(), header);
    Imf::FrameBuffer buffer;
    buffer.insert("G",
                  Imf::Slice(Imf::FLOAT,
                             const_cast<char*>(reinterpret_cast<const char*>(f.pixels.data())),
                             sizeof(float),
                             sizeof(float) * 37));
    out.setFrameBuffer(buffer);
    out.writeTiles(0, out.numXTiles() - 1, 0, out.numYTiles() - 1);
  }
  EXPECT_TRUE(ReadExrHeader(Path("t.exr")).tiled);
  EXPECT_EQ(ReadExrFrame(Path("t.exr"), {"G"}).pixels, f.pixels);
}

TEST_F(ExrIoTest, KeepsTheDataWindowOrigin) {
  Frame f = Ramp(8, 5, {"R", "G"});
  f.origin_x = 3;
  f.origin_y = -2;
  WriteExrFrame(Path("o.exr"), f);
  const ExrHeaderInfo info = ReadExrHeader(Path("o.exr"));
  EXPECT_EQ(info.origin_x, 3) << info;
  EXPECT_EQ(info.origin_y, -2) << info;
  EXPECT_EQ(info.width, 8) << info;
  EXPECT_EQ(info.height, 5) << info;
  EXPECT_EQ(info.channels, (std::vector<std::string>{"G", "R"})) << info;
  EXPECT_FALSE(info.tiled);
  const Frame g = ReadExrFrame(Path("o.exr"), {"R", "G"});
  EXPECT_EQ(g.origin_x, 3) << g;
  EXPECT_EQ(g.origin_y, -2) << g;
  EXPECT_EQ(g.pixels, f.pixels);
}

TEST_F(ExrIoTest, KeepsNonFinitePixels) {
  Frame f = Ramp(4, 4, {"R"});
  f.at(1, 1) = std::numeric_limits<float>::quiet_NaN();
  f.at(2, 1) = std::numeric_limits<float>::infinity();
  f.at(3, 1) = -std::numeric_limits<float>::infinity();
  for (ExrPixelType type : {ExrPixelType::kFloat, ExrPixelType::kHalf}) {
    WriteExrFrame(Path("n.exr"), f, type);
    const Frame g = ReadExrFrame(Path("n.exr"), {"R"});
    EXPECT_TRUE(std::isnan(g.at(1, 1))) << type;
    EXPECT_EQ(g.at(2, 1), std::numeric_limits<float>::infinity()) << type;
    EXPECT_EQ(g.at(3, 1), -std::numeric_limits<float>::infinity()) << type;
    EXPECT_TRUE(std::isfinite(g.at(0, 1))) << type;
  }
}

TEST_F(ExrIoTest, MissingChannelNamesWhatTheFileHas) {
  WriteExrFrame(Path("rb.exr"), Ramp(4, 4, {"R", "B"}));
  EXPECT_EQ(DataErrorOf([&] {
              ReadExrFrame(Path("rb.exr"), {"R", "G", "B"});
            }),
            Path("rb.exr") + ": missing channel 'G' (has B, R)");
}

TEST_F(ExrIoTest, TruncatedFilesAreDataErrors) {
  WriteExrFrame(
      Path("full.exr"), Ramp(64, 64, {"R", "G", "B"}), ExrPixelType::kFloat, ExrCompression::kNone);
  std::ifstream in(Path("full.exr"), std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // Cut in the pixels, in the offset table and in the header.
  for (size_t keep : {bytes.size() / 2, bytes.size() - 7, size_t{400}, size_t{40}, size_t{0}}) {
    const std::string cut = Path("cut.exr");
    std::ofstream(cut, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(keep));
    const std::string message = DataErrorOf([&] { ReadExrFrame(cut, {"R"}); });
    EXPECT_EQ(message.rfind(cut + ": truncated or corrupt EXR (", 0), 0u)
        << "kept " << keep << " bytes: " << message;
    // One line, the path once (OpenEXR quotes it in some of its messages; a skipped frame's
    // reason, which is this message without its leading path, must not repeat it).
    EXPECT_EQ(message.find(cut, cut.size()), std::string::npos) << message;
    EXPECT_EQ(message.find('\n'), std::string::npos) << message;
  }
}

TEST_F(ExrIoTest, CorruptBytesAreDataErrors) {
  // Uncompressed 64 x 64 RGB float scanlines: one line per chunk, each chunk a 4-byte y, a 4-byte
  // size and 64 * 3 * 4 bytes of pixels, at the end of the file.
  WriteExrFrame(
      Path("full.exr"), Ramp(64, 64, {"R", "G", "B"}), ExrPixelType::kFloat, ExrCompression::kNone);
  std::ifstream in(Path("full.exr"), std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t chunk = 8 + 64 * 3 * 4;
  const size_t first_chunk = bytes.size() - 64 * chunk;
  std::string bad_y = bytes;  // every chunk claims another scanline
  for (size_t c = 0; c < 64; ++c) bad_y[first_chunk + c * chunk] ^= 0x55;
  std::string bad_header = bytes;  // garbage in the attributes
  for (size_t i = 0; i < 200; ++i) bad_header[10 + i] = static_cast<char>(i * 91 + 7);
  std::ofstream(Path("bad_y.exr"), std::ios::binary) << bad_y;
  std::ofstream(Path("bad_header.exr"), std::ios::binary) << bad_header;
  std::ofstream(Path("not.exr"), std::ios::binary) << "not an EXR file at all";
  for (const char* name : {"bad_y.exr", "bad_header.exr", "not.exr"}) {
    const std::string message = DataErrorOf([&] { ReadExrFrame(Path(name), {"R"}); });
    EXPECT_EQ(message.rfind(Path(name) + ": truncated or corrupt EXR (", 0), 0u) << message;
    EXPECT_EQ(message.find(Path(name), Path(name).size()), std::string::npos) << message;
    EXPECT_EQ(message.find('\n'), std::string::npos) << message;
  }
  // Garbage inside ZIP-compressed pixel data either fails to decompress (a DataError) or reads
  // as other values; it never escapes as another exception type or crashes.
  WriteExrFrame(Path("zip.exr"), Ramp(64, 64, {"R", "G", "B"}), ExrPixelType::kFloat);
  std::ifstream zin(Path("zip.exr"), std::ios::binary);
  std::string zbytes((std::istreambuf_iterator<char>(zin)), std::istreambuf_iterator<char>());
  for (size_t i = zbytes.size() - 300; i < zbytes.size(); i += 3) zbytes[i] ^= 0x3C;
  std::ofstream(Path("bad_zip.exr"), std::ios::binary) << zbytes;
  EXPECT_NO_THROW({
    try {
      ReadExrFrame(Path("bad_zip.exr"), {"R", "G", "B"});
    } catch (const DataError&) {
    }
  });
}

TEST_F(ExrIoTest, MissingFileIsADataError) {
  EXPECT_EQ(DataErrorOf([&] { ReadExrFrame(Path("none.exr"), {"R"}); }),
            Path("none.exr") + ": cannot be read (no such file)");
  EXPECT_EQ(DataErrorOf([&] { ReadExrHeader(Path("none.exr")); }),
            Path("none.exr") + ": cannot be read (no such file)");
}

TEST_F(ExrIoTest, WriteIntoAMissingFolderIsADataErrorAndLeavesNothing) {
  const std::string message =
      DataErrorOf([&] { WriteExrFrame(Path("nofolder/a.exr"), Ramp(2, 2, {"R"})); });
  EXPECT_EQ(message.rfind(Path("nofolder/a.exr") + ": cannot write EXR (", 0), 0u) << message;
  EXPECT_FALSE(fs::exists(Path("nofolder")));
}

}  // namespace
}  // namespace lucent
