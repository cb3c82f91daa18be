#include "storage/exr_io.h"

#include "storage/errors.h"

#include <Iex.h>
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <half.h>
#include <stdexcept>
#include <system_error>
#include <unistd.h>

namespace lucent {
namespace {

// Larger data windows are taken for a corrupt header rather than allocated (16 k x 16 k).
constexpr int64_t kMaxPixels = int64_t{1} << 28;

std::string Joined(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out.empty() ? std::string("none") : out;
}

ExrHeaderInfo InfoOf(const std::string& path, const Imf::Header& header) {
  const Imath::Box2i& dw = header.dataWindow();
  ExrHeaderInfo info;
  info.origin_x = dw.min.x;
  info.origin_y = dw.min.y;
  const int64_t w = int64_t{dw.max.x} - dw.min.x + 1;
  const int64_t h = int64_t{dw.max.y} - dw.min.y + 1;
  if (w <= 0 || h <= 0 || w * h > kMaxPixels) {
    throw DataError(path + ": truncated or corrupt EXR (data window " + std::to_string(w) + "x" +
                    std::to_string(h) + ")");
  }
  info.width = static_cast<int>(w);
  info.height = static_cast<int>(h);
  for (auto it = header.channels().begin(); it != header.channels().end(); ++it) {
    info.channels.push_back(it.name());
  }
  info.tiled = header.hasTileDescription();
  return info;
}

// OpenEXR's message for a file, on one line and without the file's path, which the DataError
// already leads with (some of its messages quote it: 'Error reading pixel data from image file
// "PATH". ...').
std::string LibraryMessage(const std::string& path, std::string message) {
  for (const std::string& quoted : {" \"" + path + "\"", "\"" + path + "\"", path}) {
    for (size_t at = message.find(quoted); !quoted.empty() && at != std::string::npos;
         at = message.find(quoted, at))
      message.erase(at, quoted.size());
  }
  std::replace_if(
      message.begin(), message.end(), [](char c) { return c == '\n' || c == '\r'; }, ' ');
  return message;
}

// Runs f, turning OpenEXR's and the standard library's exceptions into DataError.
template <typename F>
auto Guarded(const std::string& path, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const DataError&) {
    throw;
  } catch (const std::invalid_argument&) {
    throw;
  } catch (const Iex::BaseExc& e) {
    throw DataError(path + ": truncated or corrupt EXR (" + LibraryMessage(path, e.what()) + ")");
  } catch (const std::bad_alloc&) {
    throw DataError(path + ": truncated or corrupt EXR (out of memory reading it)");
  } catch (const std::exception& e) {
    throw DataError(path + ": truncated or corrupt EXR (" + LibraryMessage(path, e.what()) + ")");
  }
}

void CheckReadable(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw DataError(path + ": cannot be read (no such file)");
  }
}

}  // namespace

std::ostream& operator<<(std::ostream& os, ExrPixelType type) {
  return os << (type == ExrPixelType::kHalf ? "half" : "float");
}

std::ostream& operator<<(std::ostream& os, const ExrHeaderInfo& info) {
  os << "ExrHeaderInfo{" << info.width << "x" << info.height << " at (" << info.origin_x << ","
     << info.origin_y << "), " << (info.tiled ? "tiled" : "scanline") << ", channels";
  for (const std::string& c : info.channels) os << " " << c;
  return os << "}";
}

ExrHeaderInfo ReadExrHeader(const std::string& path) {
  CheckReadable(path);
  return Guarded(path, [&] {
    Imf::InputFile file(path.c_str());
    return InfoOf(path, file.header());
  });
}

Frame ReadExrFrame(const std::string& path, const std::vector<std::string>& channels) {
  CheckReadable(path);
  return Guarded(path, [&] {
    Imf::InputFile file(path.c_str());
    const ExrHeaderInfo info = InfoOf(path, file.header());
    const Imf::ChannelList& stored = file.header().channels();
    const std::vector<std::string>& wanted = channels.empty() ? info.channels : channels;
    for (size_t i = 0; i < wanted.size(); ++i) {
      if (std::find(wanted.begin() + i + 1, wanted.end(), wanted[i]) != wanted.end()) {
        throw std::invalid_argument(path + ": ReadExrFrame: channel '" + wanted[i] +
                                    "' requested twice");
      }
    }
    for (const std::string& name : wanted) {
      const Imf::Channel* channel = stored.findChannel(name);
      if (channel == nullptr) {
        throw DataError(path + ": missing channel '" + name + "' (has " + Joined(info.channels) +
                        ")");
      }
      if (channel->xSampling != 1 || channel->ySampling != 1) {
        throw DataError(path + ": channel '" + name +
                        "' is subsampled, which Lucent does not read");
      }
    }
    Frame frame = Frame::Zeros(info.width, info.height, wanted);
    frame.origin_x = info.origin_x;
    frame.origin_y = info.origin_y;
    const size_t x_stride = sizeof(float) * wanted.size();
    const size_t y_stride = x_stride * info.width;
    Imf::FrameBuffer buffer;
    for (size_t ch = 0; ch < wanted.size(); ++ch) {
      buffer.insert(wanted[ch],
                    Imf::Slice::Make(Imf::FLOAT,
                                     frame.pixels.data() + ch,
                                     file.header().dataWindow(),
                                     x_stride,
                                     y_stride));
    }
    file.setFrameBuffer(buffer);
    file.readPixels(file.header().dataWindow().min.y, file.header().dataWindow().max.y);
    if (!file.isComplete()) throw DataError(path + ": truncated or corrupt EXR (incomplete)");
    return frame;
  });
}

void WriteExrFrame(const std::string& path,
                   const Frame& frame,
                   ExrPixelType type,
                   ExrCompression compression) {
  if (frame.channels.empty() || frame.width <= 0 || frame.height <= 0 ||
      frame.pixels.size() !=
          static_cast<size_t>(frame.width) * frame.height * frame.channels.size()) {
    throw std::invalid_argument(path + ": WriteExrFrame: malformed frame (size, channels and " +
                                "pixel count disagree)");
  }
  namespace fs = std::filesystem;
  // A name unique to this process and call, beside the target so that rename stays in one
  // file system.
  static std::atomic<uint64_t> counter{0};
  const fs::path target(path);
  std::string temp_name = ".";
  temp_name += target.filename().string();
  temp_name += ".tmp-" + std::to_string(getpid()) + "-" + std::to_string(counter.fetch_add(1));
  const fs::path temp = target.parent_path() / temp_name;
  try {
    const Imath::Box2i window(
        Imath::V2i(frame.origin_x, frame.origin_y),
        Imath::V2i(frame.origin_x + frame.width - 1, frame.origin_y + frame.height - 1));
    Imf::Header header(
        window,
        window,
        1.0f,
        Imath::V2f(0, 0),
        1.0f,
        Imf::INCREASING_Y,
        compression == ExrCompression::kZip ? Imf::ZIP_COMPRESSION : Imf::NO_COMPRESSION);
    // OpenEXR converts pixel types when reading but not when writing: HALF files are written
    // from a HALF copy (round to nearest; overflow becomes Inf, NaN stays NaN).
    const bool half = type == ExrPixelType::kHalf;
    std::vector<Imath::half> halves;
    if (half) halves.assign(frame.pixels.begin(), frame.pixels.end());
    const size_t value_size = half ? sizeof(Imath::half) : sizeof(float);
    const size_t x_stride = value_size * frame.channels.size();
    const size_t y_stride = x_stride * frame.width;
    Imf::FrameBuffer buffer;
    for (size_t ch = 0; ch < frame.channels.size(); ++ch) {
      header.channels().insert(frame.channels[ch], Imf::Channel(half ? Imf::HALF : Imf::FLOAT));
      const void* base = half ? static_cast<const void*>(halves.data() + ch)
                              : static_cast<const void*>(frame.pixels.data() + ch);
      buffer.insert(
          frame.channels[ch],
          Imf::Slice::Make(half ? Imf::HALF : Imf::FLOAT, base, window, x_stride, y_stride));
    }
    {
      Imf::OutputFile file(temp.c_str(), header);
      file.setFrameBuffer(buffer);
      file.writePixels(frame.height);
    }
    fs::rename(temp, target);
  } catch (const std::exception& e) {
    std::error_code ignored;
    fs::remove(temp, ignored);
    throw DataError(path + ": cannot write EXR (" + e.what() + ")");
  }
}

}  // namespace lucent
