#pragma once

// OpenEXR frames behind a small typed API (SPEC.md §2): scanline or tiled files, HALF, FLOAT or
// UINT channels, always read into a float Frame. OpenEXR's headers stay in exr_io.cc.
//
// Reading checks what the pipeline relies on and turns every OpenEXR failure into a DataError
// whose message names the file:
//   "frames/000012.exr: truncated or corrupt EXR (Early end of file ...)"
//   "frames/000012.exr: missing channel 'G' (has B, R)"
// The data window's origin is kept in Frame::origin_x/origin_y so that a frame with another data
// window can be told apart. Non-finite pixels (NaN, Inf) are kept as they are: the nodes count
// and skip them.
//
// Writing goes to a temporary file in the same folder that is renamed over the target, so a
// reader never sees a half-written frame, even when the writer is killed.

#include "storage/frame.h"

#include <ostream>
#include <string>
#include <vector>

namespace lucent {

// Pixel type of the channels of a written file.
enum class ExrPixelType { kHalf, kFloat };

std::ostream& operator<<(std::ostream& os, ExrPixelType type);

// Compression of a written file.
enum class ExrCompression { kNone, kZip };

// What the header of an EXR file says, read without the pixels.
struct ExrHeaderInfo {
  // Size of the data window in pixels.
  int width = 0;
  int height = 0;
  // The data window's minimum corner.
  int origin_x = 0;
  int origin_y = 0;
  // Channel names as stored (OpenEXR keeps them sorted by name).
  std::vector<std::string> channels;
  // True for a tiled file, false for scanlines.
  bool tiled = false;
};

std::ostream& operator<<(std::ostream& os, const ExrHeaderInfo& info);

// Reads the header only (size, data window, channels); throws DataError when the file cannot be
// opened or its header is corrupt.
ExrHeaderInfo ReadExrHeader(const std::string& path);

// Reads the named channels, in the order given, into a float Frame (HALF and UINT converted);
// an empty list reads every channel of the file in its stored order. Throws DataError when the
// file cannot be opened, is truncated or corrupt, or lacks a requested channel;
// std::invalid_argument when a channel is requested twice.
Frame ReadExrFrame(const std::string& path, const std::vector<std::string>& channels);

// Writes the frame with its data window origin and channel names, through a temporary file in
// the same folder renamed into place. Throws DataError naming the path when it cannot write, and
// std::invalid_argument when the frame is malformed (pixel count does not match, no channels).
void WriteExrFrame(const std::string& path,
                   const Frame& frame,
                   ExrPixelType type = ExrPixelType::kFloat,
                   ExrCompression compression = ExrCompression::kZip);

}  // namespace lucent
