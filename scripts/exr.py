"""A small OpenEXR reader (stdlib zlib + numpy) for the scripts: enough for Lucent's own frames.

Reads single-part scanline files with NO_COMPRESSION, ZIPS (one line per zlib block) or ZIP
(16 lines per block), HALF, FLOAT or UINT channels, any data window; every channel is returned
as a float64 array of the data window's size. Anything else (tiled, multi-part, deep, RLE, PIZ,
PXR24, B44, DWA, sub-sampled channels) raises ExrError naming the file and what it has, as does
a truncated or corrupt file. `lucent synth` writes HALF + ZIP sweep frames and FLOAT held-out
truth (storage/exr_io.h); `scripts/exr_test.py` reads both back.

The layout, after the OpenEXR file-layout document:

    magic 76 2f 31 01 | version (int32: 2, flag 0x200 tiled, 0x800 deep, 0x1000 multi-part)
    header: attributes (name\\0 type\\0 int32 size, value), ended by a \\0 byte;
            channels (chlist): per channel name\\0, int32 pixel type (0 UINT, 1 HALF, 2 FLOAT),
            uint8 pLinear, 3 reserved, int32 x/y sampling; ended by \\0
    offset table: one uint64 file offset per block of lines (ceil(height / lines per block))
    block: int32 y of its first line, int32 size, data: per line, per channel in chlist order,
           the line's values (little-endian).

ZIP/ZIPS data is zlib-compressed; after inflating, a byte-wise delta predictor is undone
(t[i] = t[i-1] + t[i] - 128, mod 256) and the two halves are interleaved (the first half holds
the even bytes, the second the odd). A block whose compressed size would not be smaller than
the raw one is stored raw (its size equals the raw size).

    channels, (x0, y0) = read_exr("frames/000000.exr")      # {"R": array(h, w), ...}
"""

import struct
import zlib

import numpy as np

_COMPRESSIONS = {0: "NONE", 1: "RLE", 2: "ZIPS", 3: "ZIP", 4: "PIZ", 5: "PXR24", 6: "B44",
                 7: "B44A", 8: "DWAA", 9: "DWAB"}
_LINES_PER_BLOCK = {0: 1, 2: 1, 3: 16}
_PIXEL_TYPES = {0: ("UINT", np.dtype("<u4")), 1: ("HALF", np.dtype("<f2")),
                2: ("FLOAT", np.dtype("<f4"))}


class ExrError(Exception):
    """A file this reader cannot read: the message names the file and the reason."""


def _cstring(data, pos, path):
    end = data.find(b"\0", pos)
    if end < 0:
        raise ExrError(f"{path}: truncated or corrupt EXR (unterminated header string)")
    return data[pos:end].decode("latin-1"), end + 1


def _parse_channels(value, path):
    channels = []
    pos = 0
    while pos < len(value) and value[pos] != 0:
        name, pos = _cstring(value, pos, path)
        if pos + 16 > len(value):
            raise ExrError(f"{path}: truncated or corrupt EXR (channel list)")
        ptype, _, xs, ys = struct.unpack_from("<iB3xii", value, pos)
        pos += 16
        if ptype not in _PIXEL_TYPES:
            raise ExrError(f"{path}: channel '{name}' has unknown pixel type {ptype}")
        if xs != 1 or ys != 1:
            raise ExrError(f"{path}: channel '{name}' is sub-sampled ({xs} x {ys}); not supported")
        channels.append((name, ptype))
    return channels


def read_header(data, path="<bytes>"):
    """Parses the header: (channels [(name, pixel type)], compression, (x0, y0, x1, y1), end)."""
    if len(data) < 8 or data[:4] != b"\x76\x2f\x31\x01":
        raise ExrError(f"{path}: not an OpenEXR file (bad magic number)")
    version = struct.unpack_from("<I", data, 4)[0]
    if version & 0xFF != 2:
        raise ExrError(f"{path}: unsupported OpenEXR version {version & 0xFF}")
    if version & 0x200:
        raise ExrError(f"{path}: tiled EXR; this reader reads scanline files only")
    if version & 0x800:
        raise ExrError(f"{path}: deep EXR; not supported")
    if version & 0x1000:
        raise ExrError(f"{path}: multi-part EXR; not supported")
    pos = 8
    attrs = {}
    while True:
        if pos >= len(data):
            raise ExrError(f"{path}: truncated or corrupt EXR (header)")
        if data[pos] == 0:
            pos += 1
            break
        name, pos = _cstring(data, pos, path)
        kind, pos = _cstring(data, pos, path)
        if pos + 4 > len(data):
            raise ExrError(f"{path}: truncated or corrupt EXR (header)")
        size = struct.unpack_from("<i", data, pos)[0]
        pos += 4
        if size < 0 or pos + size > len(data):
            raise ExrError(f"{path}: truncated or corrupt EXR (attribute '{name}')")
        attrs[name] = (kind, data[pos : pos + size])
        pos += size
    for key in ("channels", "compression", "dataWindow"):
        if key not in attrs:
            raise ExrError(f"{path}: corrupt EXR (no '{key}' attribute)")
    channels = _parse_channels(attrs["channels"][1], path)
    compression = attrs["compression"][1][0]
    if compression not in _LINES_PER_BLOCK:
        name = _COMPRESSIONS.get(compression, str(compression))
        raise ExrError(f"{path}: {name} compression; this reader reads NONE, ZIPS and ZIP")
    window = struct.unpack("<iiii", attrs["dataWindow"][1][:16])
    if window[2] < window[0] or window[3] < window[1]:
        raise ExrError(f"{path}: empty data window {window}")
    return channels, compression, window, pos


def _unzip(raw, expected, path, y):
    try:
        t = np.frombuffer(zlib.decompress(raw), dtype=np.uint8)
    except zlib.error as e:
        raise ExrError(f"{path}: truncated or corrupt EXR (block at line {y}: {e})") from None
    if t.size != expected:
        raise ExrError(f"{path}: corrupt EXR (block at line {y}: {t.size} bytes, expected "
                       f"{expected})")
    # The predictor: each byte was stored as the difference to its predecessor plus 128.
    t = np.cumsum(t.astype(np.int64) - 128) + 128  # t[0] stays; t[i] = t[i-1] + d[i] - 128
    t = (t & 0xFF).astype(np.uint8)
    out = np.empty(expected, dtype=np.uint8)
    half = (expected + 1) // 2
    out[0::2] = t[:half]
    out[1::2] = t[half:]
    return out.tobytes()


def read_exr(path):
    """Reads every channel of a scanline EXR: ({name: float64 array (h, w)}, (x0, y0))."""
    with open(path, "rb") as f:
        data = f.read()
    channels, compression, (x0, y0, x1, y1), pos = read_header(data, path)
    width = x1 - x0 + 1
    height = y1 - y0 + 1
    lines = _LINES_PER_BLOCK[compression]
    blocks = (height + lines - 1) // lines
    if pos + 8 * blocks > len(data):
        raise ExrError(f"{path}: truncated or corrupt EXR (offset table)")
    offsets = struct.unpack_from(f"<{blocks}Q", data, pos)
    dtypes = [_PIXEL_TYPES[t][1] for _, t in channels]
    line_bytes = width * sum(d.itemsize for d in dtypes)
    out = [np.empty((height, width), dtype=np.float64) for _ in channels]
    for b, offset in enumerate(offsets):
        if offset + 8 > len(data):
            raise ExrError(f"{path}: truncated or corrupt EXR (block {b} past the end)")
        y, size = struct.unpack_from("<ii", data, offset)
        first = y - y0
        if first != b * lines:
            raise ExrError(f"{path}: corrupt EXR (block {b} starts at line {y})")
        count = min(lines, height - first)
        expected = count * line_bytes
        if size < 0 or offset + 8 + size > len(data):
            raise ExrError(f"{path}: truncated or corrupt EXR (block at line {y})")
        raw = data[offset + 8 : offset + 8 + size]
        if compression != 0 and size < expected:
            raw = _unzip(raw, expected, path, y)
        elif size != expected:
            raise ExrError(f"{path}: corrupt EXR (block at line {y}: {size} bytes, expected "
                           f"{expected})")
        block = np.frombuffer(raw, dtype=np.uint8).reshape(count, line_bytes)
        at = 0
        for c, dtype in enumerate(dtypes):
            n = width * dtype.itemsize
            out[c][first : first + count] = block[:, at : at + n].copy().view(dtype)
            at += n
    return {name: out[c] for c, (name, _) in enumerate(channels)}, (x0, y0)


def read_channels(path, names):
    """The named channels stacked as (h, w, len(names)) float64; ExrError when one is missing."""
    channels, _ = read_exr(path)
    missing = [n for n in names if n not in channels]
    if missing:
        raise ExrError(f"{path}: missing channel '{missing[0]}' (has {', '.join(sorted(channels))})")
    return np.stack([channels[n] for n in names], axis=-1)


def main(argv):
    """`exr.py FILE [CHANNEL...]`: the file's data window and channels as JSON on stdout (the
    check of tests/scipy_baseline_test.cc against Lucent's writer)."""
    import json

    if not argv:
        raise SystemExit("usage: exr.py FILE [CHANNEL...]")
    try:
        channels, (x0, y0) = read_exr(argv[0])
    except (ExrError, OSError) as e:
        raise SystemExit(f"exr.py: error: {e}") from None
    names = argv[1:] or list(channels)
    missing = [n for n in names if n not in channels]
    if missing:
        raise SystemExit(f"exr.py: error: {argv[0]}: missing channel '{missing[0]}'")
    h, w = channels[names[0]].shape
    print(json.dumps({"width": w, "height": h, "origin": [x0, y0],
                      "channels": {n: channels[n].ravel().tolist() for n in names}}))


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
