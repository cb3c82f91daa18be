#include "storage/run_file.h"

#include <hdf5.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace lucent {
namespace {

// Bits of the progress record's done_flags: write-once datasets that are complete.
constexpr int64_t kDoneSelection = 1;
constexpr int64_t kDoneSummary = 4;
// The texture of variant v is bit kDoneTextureBit + v (bit 2 was the single texture of
// lucent-run/1); RunInfo::Check limits the variants to kMaxRunVariants so the bits fit.
constexpr int kDoneTextureBit = 8;
int64_t TextureFlag(int variant) { return int64_t{1} << (kDoneTextureBit + variant); }

// Rows per chunk of the frames table (unfiltered, so a rewrite never changes committed bytes).
constexpr hsize_t kFrameChunkRows = 256;
// Target bytes per chunk of the unfiltered per-point tables.
constexpr size_t kPointChunkBytes = 64 * 1024;

// ---------------------------------------------------------------------------------------------
// HDF5 plumbing.

// Collects the descriptions of the HDF5 error stack, outermost first.
herr_t CollectError(unsigned, const H5E_error2_t* error, void* data) {
  auto* lines = static_cast<std::vector<std::string>*>(data);
  if (error->desc != nullptr) lines->push_back(error->desc);
  return 0;
}

// The outermost and innermost descriptions of the current HDF5 error stack, then clears it.
std::string TakeH5Error() {
  std::vector<std::string> lines;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, CollectError, &lines);
  H5Eclear2(H5E_DEFAULT);
  if (lines.empty()) return "HDF5 error";
  if (lines.size() == 1) return lines.front();
  return lines.front() + " (" + lines.back() + ")";
}

// HDF5 prints its error stack by default; the error stack is per thread.
void SilenceHdf5() {
  thread_local bool silenced = false;
  if (!silenced) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    silenced = true;
  }
}

// Owns one HDF5 identifier and closes it with the right function.
class Hid {
 public:
  Hid() = default;
  Hid(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Hid(const Hid&) = delete;
  Hid& operator=(const Hid&) = delete;
  Hid(Hid&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Hid& operator=(Hid&& o) noexcept {
    if (this != &o) {
      Reset();
      id_ = o.id_;
      close_ = o.close_;
      o.id_ = -1;
    }
    return *this;
  }
  ~Hid() { Reset(); }
  void Reset() {
    if (id_ >= 0 && close_ != nullptr) close_(id_);
    id_ = -1;
  }
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

// Throws DataError "WHERE: WHAT: HDF5 message" when status < 0.
void Must(herr_t status, const std::string& where, const std::string& what) {
  if (status < 0) throw DataError(where + ": " + what + ": " + TakeH5Error());
}
Hid MustId(hid_t id, herr_t (*close)(hid_t), const std::string& where, const std::string& what) {
  if (id < 0) throw DataError(where + ": " + what + ": " + TakeH5Error());
  return Hid(id, close);
}

Hid Type(hid_t id) { return Hid(id, H5Tclose); }

// A packed compound type built field by field; records are packed by hand with memcpy.
class Compound {
 public:
  // Adds a field of `type` (not owned) and returns its byte offset.
  size_t Add(const char* name, hid_t type) {
    const size_t offset = size_;
    fields_.push_back({name, type, offset});
    size_ += H5Tget_size(type);
    return offset;
  }
  // Adds an array field of `type` with the given dimensions; owns the array type.
  size_t AddArray(const char* name, hid_t type, std::vector<hsize_t> dims) {
    owned_.push_back(Type(H5Tarray_create2(type, static_cast<unsigned>(dims.size()), dims.data())));
    return Add(name, owned_.back().get());
  }
  size_t size() const { return size_; }
  // The HDF5 compound type (used as both memory and file type).
  Hid Build() const {
    Hid t = Type(H5Tcreate(H5T_COMPOUND, size_));
    for (const Field& f : fields_) H5Tinsert(t.get(), f.name.c_str(), f.offset, f.type);
    return t;
  }

 private:
  struct Field {
    std::string name;
    hid_t type;
    size_t offset;
  };
  std::vector<Field> fields_;
  std::vector<Hid> owned_;
  size_t size_ = 0;
};

template <typename T>
void Put(unsigned char* rec, size_t offset, const T& value) {
  std::memcpy(rec + offset, &value, sizeof(T));
}
template <typename T>
T Get(const unsigned char* rec, size_t offset) {
  T value;
  std::memcpy(&value, rec + offset, sizeof(T));
  return value;
}

uint64_t Fnv1a(const unsigned char* data, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= data[i];
    h *= 1099511628211ull;
  }
  return h;
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }
bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (!SameBits(a[i], b[i])) return false;
  return true;
}

Hid FixedString(size_t bytes) {
  Hid t = Type(H5Tcopy(H5T_C_S1));
  H5Tset_size(t.get(), bytes);
  H5Tset_strpad(t.get(), H5T_STR_NULLTERM);
  return t;
}
Hid VarString() {
  Hid t = Type(H5Tcopy(H5T_C_S1));
  H5Tset_size(t.get(), H5T_VARIABLE);
  H5Tset_cset(t.get(), H5T_CSET_UTF8);
  return t;
}

// ---- attributes (written only while building the skeleton, before SWMR) ----

void WriteAttr(
    hid_t obj, const char* name, hid_t type, const void* value, const std::string& where) {
  Hid space = MustId(H5Screate(H5S_SCALAR), H5Sclose, where, "dataspace");
  Hid attr = MustId(H5Acreate2(obj, name, type, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                    H5Aclose,
                    where,
                    std::string("cannot create attribute ") + name);
  Must(H5Awrite(attr.get(), type, value), where, std::string("cannot write attribute ") + name);
}
void WriteAttr(hid_t obj, const char* name, int64_t value, const std::string& where) {
  WriteAttr(obj, name, H5T_NATIVE_INT64, &value, where);
}
void WriteAttr(hid_t obj, const char* name, double value, const std::string& where) {
  WriteAttr(obj, name, H5T_NATIVE_DOUBLE, &value, where);
}
void WriteAttr(hid_t obj, const char* name, const std::string& value, const std::string& where) {
  Hid t = VarString();
  const char* p = value.c_str();
  WriteAttr(obj, name, t.get(), &p, where);
}
void WriteAttr(hid_t obj,
               const char* name,
               const std::vector<std::string>& values,
               const std::string& where) {
  Hid t = VarString();
  const hsize_t n = values.size();
  Hid space = MustId(n == 0 ? H5Screate(H5S_NULL) : H5Screate_simple(1, &n, nullptr),
                     H5Sclose,
                     where,
                     "dataspace");
  Hid attr = MustId(H5Acreate2(obj, name, t.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                    H5Aclose,
                    where,
                    std::string("cannot create attribute ") + name);
  if (n == 0) return;
  std::vector<const char*> ptrs;
  for (const std::string& v : values) ptrs.push_back(v.c_str());
  Must(H5Awrite(attr.get(), t.get(), ptrs.data()),
       where,
       std::string("cannot write attribute ") + name);
}

Hid OpenAttr(hid_t obj, const char* name, const std::string& where) {
  if (H5Aexists(obj, name) <= 0) {
    H5Eclear2(H5E_DEFAULT);
    throw DataError(where + ": not a Lucent run file (no attribute '" + name + "')");
  }
  return MustId(H5Aopen(obj, name, H5P_DEFAULT),
                H5Aclose,
                where,
                std::string("cannot open attribute ") + name);
}
template <typename T>
T ReadNumberAttr(hid_t obj, const char* name, hid_t mem_type, const std::string& where) {
  Hid attr = OpenAttr(obj, name, where);
  T value{};
  Must(H5Aread(attr.get(), mem_type, &value), where, std::string("cannot read attribute ") + name);
  return value;
}
std::vector<std::string> ReadStringsAttr(hid_t obj, const char* name, const std::string& where) {
  Hid attr = OpenAttr(obj, name, where);
  Hid space = MustId(H5Aget_space(attr.get()), H5Sclose, where, "dataspace");
  const hssize_t n = H5Sget_simple_extent_npoints(space.get());
  std::vector<std::string> out;
  if (n <= 0) return out;
  Hid file_type = MustId(H5Aget_type(attr.get()), H5Tclose, where, "attribute type");
  if (H5Tget_class(file_type.get()) != H5T_STRING)
    throw DataError(where + ": attribute '" + name + "' is not a string");
  Hid t = VarString();
  std::vector<char*> ptrs(static_cast<size_t>(n), nullptr);
  Must(H5Aread(attr.get(), t.get(), ptrs.data()),
       where,
       std::string("cannot read attribute ") + name);
  for (char* p : ptrs) out.emplace_back(p ? p : "");
  H5Dvlen_reclaim(t.get(), space.get(), H5P_DEFAULT, ptrs.data());
  return out;
}
std::string ReadStringAttr(hid_t obj, const char* name, const std::string& where) {
  std::vector<std::string> v = ReadStringsAttr(obj, name, where);
  return v.empty() ? std::string() : v.front();
}

// ---- datasets ----

Hid Dcpl() { return Hid(H5Pcreate(H5P_DATASET_CREATE), H5Pclose); }

// A dataset of `rank` dims; maxdims may hold H5S_UNLIMITED.
Hid CreateDataset(hid_t loc,
                  const char* name,
                  hid_t type,
                  const std::vector<hsize_t>& dims,
                  const std::vector<hsize_t>& maxdims,
                  hid_t dcpl,
                  const std::string& where) {
  Hid space = MustId(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), maxdims.data()),
                     H5Sclose,
                     where,
                     "dataspace");
  return MustId(H5Dcreate2(loc, name, type, space.get(), H5P_DEFAULT, dcpl, H5P_DEFAULT),
                H5Dclose,
                where,
                std::string("cannot create dataset ") + name);
}

// Opens a dataset without a raw-data chunk cache: every H5Dwrite goes to the file at once (whole
// filtered chunks, or the written bytes of an unfiltered one), so nothing but metadata waits for
// the next flush, and the crash test sees uncommitted rows on disk and must roll them back.
Hid OpenDataset(hid_t loc, const char* name, const std::string& where) {
  if (H5Lexists(loc, name, H5P_DEFAULT) <= 0) {
    H5Eclear2(H5E_DEFAULT);
    throw DataError(where + ": corrupt run file: dataset '" + name + "' is missing");
  }
  Hid dapl(H5Pcreate(H5P_DATASET_ACCESS), H5Pclose);
  H5Pset_chunk_cache(dapl.get(), 0, 0, 1.0);
  return MustId(
      H5Dopen2(loc, name, dapl.get()), H5Dclose, where, std::string("cannot open dataset ") + name);
}

hsize_t Extent0(hid_t dset) {
  Hid space(H5Dget_space(dset), H5Sclose);
  hsize_t dims[4] = {0, 0, 0, 0};
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);
  return dims[0];
}

// Writes or reads rows [first, first + count) of a 1-D dataset of records of `type`.
void RowsIo(bool write,
            hid_t dset,
            hid_t type,
            hsize_t first,
            hsize_t count,
            void* buffer,
            const std::string& where,
            const char* what) {
  if (count == 0) return;
  Hid fspace = MustId(H5Dget_space(dset), H5Sclose, where, what);
  Must(H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, &first, nullptr, &count, nullptr),
       where,
       what);
  Hid mspace = MustId(H5Screate_simple(1, &count, nullptr), H5Sclose, where, what);
  if (write) {
    Must(H5Dwrite(dset, type, mspace.get(), fspace.get(), H5P_DEFAULT, buffer),
         where,
         std::string("cannot write ") + what);
  } else {
    Must(H5Dread(dset, type, mspace.get(), fspace.get(), H5P_DEFAULT, buffer),
         where,
         std::string("cannot read ") + what);
  }
}

// Whole-dataset write/read.
void WholeIo(
    bool write, hid_t dset, hid_t type, void* buffer, const std::string& where, const char* what) {
  if (write) {
    Must(H5Dwrite(dset, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer),
         where,
         std::string("cannot write ") + what);
  } else {
    Must(H5Dread(dset, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer),
         where,
         std::string("cannot read ") + what);
  }
}

bool HasHdf5Signature(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  static const unsigned char kSig[8] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};
  // The superblock sits at 0 or after a user block of 512, 1024, 2048, ... bytes.
  for (std::streamoff offset = 0; offset <= (1 << 20); offset = offset == 0 ? 512 : offset * 2) {
    unsigned char buf[8];
    in.clear();
    in.seekg(offset);
    if (!in.read(reinterpret_cast<char*>(buf), 8)) return false;
    if (std::memcmp(buf, kSig, 8) == 0) return true;
  }
  return false;
}

bool FileExists(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return static_cast<bool>(in);
}

Hid LatestFapl(bool clear_status_flags) {
  Hid fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_LATEST, H5F_LIBVER_LATEST);
  // No metadata or small-raw-data aggregation: every block is allocated at the end of the file
  // as it is needed. With the aggregators on, one child in about 2,400 kills failed a
  // chunk write with "addr overflow, addr = EOA" (an aggregator block the file no longer had).
  H5Pset_meta_block_size(fapl.get(), 0);
  H5Pset_small_data_block_size(fapl.get(), 0);
  if (clear_status_flags) {
    // The private file-access property h5clear -s sets ("clear_status_flags", an hbool_t; it is
    // registered on every file-access list): opening read-write with it clears the flag a killed
    // SWMR writer leaves in the superblock.
    hbool_t clear = 1;
    H5Pset(fapl.get(), "clear_status_flags", &clear);
    H5Eclear2(H5E_DEFAULT);
  }
  return fapl;
}

// Opens read-only: plainly, or as a SWMR reader when a (killed) SWMR writer left its flag. On
// failure *error gets HDF5's message, taken before any other call clears the error stack.
hid_t OpenReadOnlyId(const std::string& path, std::string* error) {
  Hid fapl = LatestFapl(false);
  hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, fapl.get());
  if (id >= 0) return id;
  const std::string plain_error = TakeH5Error();
  id = H5Fopen(path.c_str(), H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, fapl.get());
  if (id < 0 && error != nullptr) {
    TakeH5Error();
    *error = plain_error;
  }
  return id;
}

// Whether the file at path is a Lucent run file (used before replacing it).
bool IsRunFile(const std::string& path) {
  if (!HasHdf5Signature(path)) return false;
  hid_t id = OpenReadOnlyId(path, nullptr);
  if (id < 0) return false;
  Hid file(id, H5Fclose);
  try {
    // Any version of the format counts: a new run may replace an older run file.
    return ReadStringAttr(file.get(), "format", path).rfind("lucent-run/", 0) == 0;
  } catch (const DataError&) {
    return false;
  }
}

// The sizes of a variant's parameter records.
struct VariantShape {
  int segments = 1;
  int profile_channels = 1;
  int terms = 1;
};

VariantShape ShapeOf(const VariantSpec& spec, int num_channels) {
  VariantShape s;
  s.segments = spec.num_segments;
  s.profile_channels = spec.shared_falloff ? 1 : num_channels;
  s.terms = spec.max_terms;
  return s;
}

const char* KindName(VariantKind kind) {
  return kind == VariantKind::kDipole ? "dipole" : "exponential";
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Value types.

std::ostream& operator<<(std::ostream& os, VariantKind kind) { return os << KindName(kind); }

std::ostream& operator<<(std::ostream& os, const VariantSpec& spec) {
  return os << "VariantSpec{" << spec.name << ", " << spec.kind << ", L=" << spec.num_segments
            << (spec.shared_falloff ? ", shared" : ", per-channel")
            << ", max_terms=" << spec.max_terms << "}";
}

bool RunInfo::Check(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (width <= 0 || height <= 0) return fail("field size must be positive");
  if (static_cast<int64_t>(width) * height > (1 << 28)) return fail("field too large");
  if (channels.empty() || channels.size() > 3) return fail("1 to 3 channels are required");
  for (const std::string& c : channels)
    if (c.empty() || c.size() > 16) return fail("bad channel name '" + c + "'");
  if (!(pixel_pitch_mm > 0.0) || !std::isfinite(pixel_pitch_mm))
    return fail("pixel_pitch_mm must be positive and finite");
  if (mesh) {
    std::string bad;
    if (!mesh->mesh.Check(&bad)) return fail("mesh: " + bad);
    if (mesh->mesh.num_vertices() != width || height != 1)
      return fail("a mesh run's field must be its vertex count x 1");
    if (mesh->frame_vertex.size() != mesh->frame_position_mm.size())
      return fail("mesh: the frame tables differ in length");
    for (int32_t v : mesh->frame_vertex)
      if (v < -1 || v >= width) return fail("mesh: a frame's lit vertex is out of range");
  }
  if (!(noise_floor >= 0.0) || !std::isfinite(noise_floor))
    return fail("noise_floor must be >= 0 and finite");
  if (!(saturation > noise_floor)) return fail("saturation must exceed the noise floor");
  if (variants.size() > static_cast<size_t>(kMaxRunVariants))
    return fail("at most " + std::to_string(kMaxRunVariants) + " variants");
  for (size_t i = 0; i < variants.size(); ++i) {
    const VariantSpec& v = variants[i];
    if (v.name.empty() || v.name.size() > kMaxRunNameBytes ||
        v.name.find_first_of("/.") != std::string::npos)
      return fail("bad variant name '" + v.name + "'");
    for (size_t j = 0; j < i; ++j)
      if (variants[j].name == v.name) return fail("duplicate variant '" + v.name + "'");
    if (v.num_segments < 1 || v.num_segments > 64)
      return fail("variant '" + v.name + "': num_segments must be 1..64");
    if (v.max_terms < 1 || v.max_terms > kMaxTerms)
      return fail("variant '" + v.name + "': max_terms must be 1.." + std::to_string(kMaxTerms));
    if (v.kind == VariantKind::kDipole && (v.num_segments != 1 || v.shared_falloff))
      return fail("variant '" + v.name + "': a dipole has one segment and no shared fall-off");
  }
  for (size_t i = 0; i < counter_names.size(); ++i) {
    const std::string& c = counter_names[i];
    if (c.empty() || c.size() > kMaxRunNameBytes) return fail("bad counter name '" + c + "'");
    for (size_t j = 0; j < i; ++j)
      if (counter_names[j] == c) return fail("duplicate counter '" + c + "'");
  }
  return true;
}

bool operator==(const MeshRunGeometry& a, const MeshRunGeometry& b) {
  auto same_position = [](const Vec3& p, const Vec3& q) {
    for (int k = 0; k < 3; ++k)
      if (!(p[k] == q[k] || (std::isnan(p[k]) && std::isnan(q[k])))) return false;
    return true;
  };
  if (a.mesh.positions != b.mesh.positions || a.mesh.triangles != b.mesh.triangles ||
      a.frame_vertex != b.frame_vertex ||
      a.frame_position_mm.size() != b.frame_position_mm.size())
    return false;
  for (size_t i = 0; i < a.frame_position_mm.size(); ++i)
    if (!same_position(a.frame_position_mm[i], b.frame_position_mm[i])) return false;
  return true;
}

std::ostream& operator<<(std::ostream& os, const MeshRunGeometry& g) {
  return os << "MeshRunGeometry{" << g.mesh << ", " << g.frame_vertex.size() << " frames}";
}

std::ostream& operator<<(std::ostream& os, const RunInfo& info) {
  os << "RunInfo{" << info.width << "x" << info.height << ", channels";
  for (const std::string& c : info.channels) os << " " << c;
  os << ", pitch " << info.pixel_pitch_mm << " mm, noise " << info.noise_floor << ", saturation "
     << info.saturation << ", " << info.variants.size() << " variants, "
     << info.counter_names.size() << " counters}";
  return os;
}

bool RunFileOptions::Check(std::string* why) const {
  if (sample_chunk_rows < 16 || sample_chunk_rows > (1 << 20)) {
    if (why) *why = "sample_chunk_rows must be 16..1048576";
    return false;
  }
  if (deflate_level < 1 || deflate_level > 9) {
    if (why) *why = "deflate_level must be 1..9";
    return false;
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const RunFileOptions& o) {
  return os << "RunFileOptions{sample_chunk_rows=" << o.sample_chunk_rows
            << ", deflate_level=" << o.deflate_level
            << ", overwrite_foreign=" << o.overwrite_foreign << "}";
}

const char* ToString(FrameStatus status) {
  switch (status) {
    case FrameStatus::kSpot:
      return "spot";
    case FrameStatus::kNoSpot:
      return "no_spot";
    case FrameStatus::kMultipleSpots:
      return "multiple_spots";
    case FrameStatus::kSaturatedBlob:
      return "saturated_blob";
    case FrameStatus::kUnreadable:
      return "unreadable";
    case FrameStatus::kBadData:
      return "bad_data";
    case FrameStatus::kOutside:
      return "outside";
  }
  return "unknown";
}
std::ostream& operator<<(std::ostream& os, FrameStatus status) { return os << ToString(status); }

bool operator==(const FrameRecord& a, const FrameRecord& b) {
  return a.index == b.index && a.name == b.name && a.status == b.status &&
         SameBits(a.spot_x_px, b.spot_x_px) && SameBits(a.spot_y_px, b.spot_y_px) &&
         SameBits(a.quality, b.quality) && a.reason == b.reason;
}
std::ostream& operator<<(std::ostream& os, const FrameRecord& r) {
  return os << "FrameRecord{" << r.index << " '" << r.name << "' " << r.status << " ("
            << r.spot_x_px << ", " << r.spot_y_px << ") q=" << r.quality
            << (r.reason.empty() ? "" : " reason '" + r.reason + "'") << "}";
}

std::ostream& operator<<(std::ostream& os, const SampleRange& r) {
  return os << "SampleRange{first_row=" << r.first_row << ", count=" << r.count << "}";
}

const char* ToString(PointStatus status) {
  switch (status) {
    case PointStatus::kNotDone:
      return "not_done";
    case PointStatus::kFitted:
      return "fitted";
    case PointStatus::kFailed:
      return "failed";
    case PointStatus::kInterpolated:
      return "interpolated";
    case PointStatus::kNoSamples:
      return "no_samples";
  }
  return "unknown";
}
std::ostream& operator<<(std::ostream& os, PointStatus status) { return os << ToString(status); }

bool operator==(const PointResult& a, const PointResult& b) {
  if (a.status != b.status || !SameBits(a.log_error, b.log_error)) return false;
  const PointModel& ma = a.model;
  const PointModel& mb = b.model;
  if (ma.num_segments != mb.num_segments || ma.num_channels != mb.num_channels ||
      ma.shared_falloff != mb.shared_falloff || !SameBits(ma.channel_scale, mb.channel_scale) ||
      ma.profiles.size() != mb.profiles.size())
    return false;
  for (size_t i = 0; i < ma.profiles.size(); ++i) {
    if (!SameBits(ma.profiles[i].c, mb.profiles[i].c) ||
        !SameBits(ma.profiles[i].falloff_per_mm, mb.profiles[i].falloff_per_mm))
      return false;
  }
  if (a.dipole.size() != b.dipole.size()) return false;
  for (size_t i = 0; i < a.dipole.size(); ++i) {
    const Medium& x = a.dipole[i].medium;
    const Medium& y = b.dipole[i].medium;
    if (!SameBits(x.sigma_s_per_mm, y.sigma_s_per_mm) ||
        !SameBits(x.sigma_a_per_mm, y.sigma_a_per_mm) || !SameBits(x.g, y.g) ||
        !SameBits(x.eta, y.eta) || !SameBits(a.dipole[i].log_scale, b.dipole[i].log_scale))
      return false;
  }
  return true;
}

std::ostream& operator<<(std::ostream& os, const PointResult& r) {
  os << "PointResult{" << r.status;
  if (!r.model.profiles.empty()) os << ", " << r.model;
  for (const DipoleParams& d : r.dipole) os << ", " << d.medium << " k=" << d.log_scale;
  os << ", logE";
  for (double e : r.log_error) os << " " << e;
  return os << "}";
}

bool operator==(const VariantSummary& a, const VariantSummary& b) {
  return a.num_fitted == b.num_fitted && a.num_failed == b.num_failed &&
         a.num_interpolated == b.num_interpolated && a.num_no_samples == b.num_no_samples &&
         SameBits(a.mean_log_error, b.mean_log_error) &&
         SameBits(a.mean_num_terms, b.mean_num_terms);
}
std::ostream& operator<<(std::ostream& os, const VariantSummary& s) {
  os << "VariantSummary{fitted " << s.num_fitted << ", failed " << s.num_failed << ", interpolated "
     << s.num_interpolated << ", no samples " << s.num_no_samples << ", logE";
  for (double e : s.mean_log_error) os << " " << e;
  return os << ", n " << s.mean_num_terms << ", " << s.ms_per_point << " ms/point}";
}

// ---------------------------------------------------------------------------------------------
// The implementation.

struct RunFile::Impl {
  std::string path;
  RunInfo info;
  RunFileOptions options;
  bool read_only = false;
  Hid file;

  // Record types and the offsets of their fields.
  Hid frame_type, sample_type, index_type, state_type, progress_type, summary_type;
  struct {
    size_t index, name, status, x, y, quality, reason;
  } fo{};
  struct {
    size_t point, r, theta, value;
  } so{};
  struct {
    size_t first, count, commit;
  } io{};
  struct {
    size_t status, commit;
  } sto{};
  struct {
    size_t seq, frames, rows, flags, counters, checksum;
  } po{};
  struct {
    size_t fitted, failed, interp, nosamples, terms, ms, loge;
  } smo{};

  // Per variant: parameter record type and field offsets.
  struct Variant {
    VariantShape shape;
    Hid params_type;
    size_t size = 0;
    // Exponential: has_model, num_terms[S][Cp], c, d [S][Cp][K], channel_scale[C], log_error[C].
    // Dipole: has_model, sigma_s, sigma_a, g, eta, log_scale, log_error, each [C].
    size_t has_model = 0, n = 0, c = 0, d = 0, scale = 0, sigma_s = 0, sigma_a = 0, g = 0, eta = 0,
           log_scale = 0, loge = 0;
    Hid state, params, rho, count;
    std::vector<PointStatus> status;  // Per point, this session's view.
  };
  std::vector<Variant> variants;
  Hid ds_frames, ds_selection, ds_rows, ds_index, ds_summary, ds_progress;

  // Bookkeeping: committed commit count and this session's state.
  int64_t seq = 0;
  int64_t frames_written = 0;
  int64_t frames_done = 0;
  int64_t rows_end = 0;
  int64_t done_flags = 0;
  std::vector<int64_t> counters;
  std::vector<SampleRange> ranges;  // Per point; first_row -1 when absent.

  const std::string& where() const { return path; }
  int C() const { return info.num_channels(); }
  hsize_t P() const { return static_cast<hsize_t>(info.num_points()); }

  void BuildTypes() {
    const int C_ = C();
    {
      Compound t;
      Hid name = FixedString(kMaxFrameNameBytes + 1);
      Hid status = Type(H5Tenum_create(H5T_NATIVE_INT8));
      for (int s = 0; s <= static_cast<int>(FrameStatus::kOutside); ++s) {
        const int8_t v = static_cast<int8_t>(s);
        H5Tenum_insert(status.get(), ToString(static_cast<FrameStatus>(s)), &v);
      }
      fo.index = t.Add("index", H5T_NATIVE_INT32);
      fo.name = t.Add("name", name.get());
      fo.status = t.Add("status", status.get());
      fo.x = t.Add("spot_x_px", H5T_NATIVE_DOUBLE);
      fo.y = t.Add("spot_y_px", H5T_NATIVE_DOUBLE);
      fo.quality = t.Add("quality", H5T_NATIVE_DOUBLE);
      Hid reason = FixedString(kMaxFrameReasonBytes + 1);
      fo.reason = t.Add("reason", reason.get());
      frame_type = t.Build();
    }
    {
      Compound t;
      so.point = t.Add("point", H5T_NATIVE_INT32);
      so.r = t.Add("r_mm", H5T_NATIVE_FLOAT);
      so.theta = t.Add("theta", H5T_NATIVE_FLOAT);
      so.value = t.AddArray("value", H5T_NATIVE_FLOAT, {static_cast<hsize_t>(C_)});
      sample_type = t.Build();
    }
    {
      Compound t;
      io.first = t.Add("first_row", H5T_NATIVE_INT64);
      io.count = t.Add("count", H5T_NATIVE_INT64);
      io.commit = t.Add("commit", H5T_NATIVE_INT64);
      index_type = t.Build();
    }
    {
      Compound t;
      sto.status = t.Add("status", H5T_NATIVE_INT8);
      sto.commit = t.Add("commit", H5T_NATIVE_INT64);
      state_type = t.Build();
    }
    {
      Compound t;
      po.seq = t.Add("commit", H5T_NATIVE_INT64);
      po.frames = t.Add("frames_done", H5T_NATIVE_INT64);
      po.rows = t.Add("sample_rows", H5T_NATIVE_INT64);
      po.flags = t.Add("done_flags", H5T_NATIVE_INT64);
      po.counters =
          t.AddArray("counters",
                     H5T_NATIVE_INT64,
                     {static_cast<hsize_t>(std::max<size_t>(1, info.counter_names.size()))});
      po.checksum = t.Add("checksum", H5T_NATIVE_UINT64);
      progress_type = t.Build();
    }
    {
      Compound t;
      smo.fitted = t.Add("num_fitted", H5T_NATIVE_INT64);
      smo.failed = t.Add("num_failed", H5T_NATIVE_INT64);
      smo.interp = t.Add("num_interpolated", H5T_NATIVE_INT64);
      smo.nosamples = t.Add("num_no_samples", H5T_NATIVE_INT64);
      smo.terms = t.Add("mean_num_terms", H5T_NATIVE_DOUBLE);
      smo.ms = t.Add("ms_per_point", H5T_NATIVE_DOUBLE);
      smo.loge = t.AddArray("mean_log_error", H5T_NATIVE_DOUBLE, {static_cast<hsize_t>(C_)});
      summary_type = t.Build();
    }
    variants.clear();
    for (const VariantSpec& spec : info.variants) {
      Variant v;
      v.shape = ShapeOf(spec, C_);
      const hsize_t S = v.shape.segments, Cp = v.shape.profile_channels, K = v.shape.terms;
      const hsize_t Ch = static_cast<hsize_t>(C_);
      Compound t;
      v.has_model = t.Add("has_model", H5T_NATIVE_INT8);
      if (spec.kind == VariantKind::kExponential) {
        v.n = t.AddArray("num_terms", H5T_NATIVE_INT8, {S, Cp});
        v.c = t.AddArray("c", H5T_NATIVE_DOUBLE, {S, Cp, K});
        v.d = t.AddArray("falloff_per_mm", H5T_NATIVE_DOUBLE, {S, Cp, K});
        v.scale = t.AddArray("channel_scale", H5T_NATIVE_DOUBLE, {Ch});
      } else {
        v.sigma_s = t.AddArray("sigma_s_per_mm", H5T_NATIVE_DOUBLE, {Ch});
        v.sigma_a = t.AddArray("sigma_a_per_mm", H5T_NATIVE_DOUBLE, {Ch});
        v.g = t.AddArray("g", H5T_NATIVE_DOUBLE, {Ch});
        v.eta = t.AddArray("eta", H5T_NATIVE_DOUBLE, {Ch});
        v.log_scale = t.AddArray("log_scale", H5T_NATIVE_DOUBLE, {Ch});
      }
      v.loge = t.AddArray("log_error", H5T_NATIVE_DOUBLE, {Ch});
      v.size = t.size();
      v.params_type = t.Build();
      variants.push_back(std::move(v));
    }
  }

  // Chunk of an unfiltered per-point table with records of `bytes`.
  hsize_t PointChunk(size_t bytes) const {
    return std::clamp<hsize_t>(kPointChunkBytes / std::max<size_t>(bytes, 1), 1, P());
  }

  Hid FilteredDcpl(int rank, const hsize_t* chunk) const {
    Hid dcpl = Dcpl();
    H5Pset_chunk(dcpl.get(), rank, chunk);
    H5Pset_shuffle(dcpl.get());
    H5Pset_deflate(dcpl.get(), static_cast<unsigned>(options.deflate_level));
    return dcpl;
  }
  // Allocated and filled at creation and rewritten in place: writing the write-once datasets
  // again after a crash allocates and frees nothing.
  Hid ContiguousDcpl(hid_t type, const void* fill) const {
    Hid dcpl = Dcpl();
    H5Pset_layout(dcpl.get(), H5D_CONTIGUOUS);
    H5Pset_alloc_time(dcpl.get(), H5D_ALLOC_TIME_EARLY);
    if (fill != nullptr) H5Pset_fill_value(dcpl.get(), type, fill);
    return dcpl;
  }
  Hid UnfilteredDcpl(hsize_t chunk, hid_t type, const void* fill) const {
    Hid dcpl = Dcpl();
    H5Pset_chunk(dcpl.get(), 1, &chunk);
    if (fill != nullptr) H5Pset_fill_value(dcpl.get(), type, fill);
    return dcpl;
  }

  // The mesh run's geometry as /mesh/{positions, triangles, frame_vertex, frame_position_mm},
  // contiguous and written with the skeleton (before SWMR; never changed after).
  void WriteMeshGroup(hid_t f, const MeshRunGeometry& g, const std::string& w) const {
    Hid group = MustId(H5Gcreate2(f, "mesh", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                       H5Gclose,
                       w,
                       "cannot create group mesh");
    auto write = [&](const char* name, hid_t type, std::vector<hsize_t> dims, const void* data) {
      // HDF5 cannot make a contiguous dataset with a zero dimension: a run without lit frames
      // stores one unused row and the count attribute below.
      for (hsize_t& d : dims) d = std::max<hsize_t>(d, 1);
      Hid dcpl = ContiguousDcpl(-1, nullptr);
      Hid ds = CreateDataset(group.get(), name, type, dims, dims, dcpl.get(), w);
      if (data != nullptr) WholeIo(true, ds.get(), type, const_cast<void*>(data), w, name);
    };
    const hsize_t V = g.mesh.positions.size(), F = g.mesh.triangles.size();
    const hsize_t N = g.frame_vertex.size();
    write("positions", H5T_NATIVE_DOUBLE, {V, 3}, g.mesh.positions.data());
    write("triangles", H5T_NATIVE_INT32, {F, 3}, g.mesh.triangles.data());
    std::vector<int32_t> vertex = g.frame_vertex;
    std::vector<Vec3> position = g.frame_position_mm;
    if (N == 0) {
      vertex.push_back(-1);
      position.push_back({0, 0, 0});
    }
    write("frame_vertex", H5T_NATIVE_INT32, {N}, vertex.data());
    write("frame_position_mm", H5T_NATIVE_DOUBLE, {N, 3}, position.data());
    WriteAttr(group.get(), "num_frames", static_cast<int64_t>(N), w);
  }

  static MeshRunGeometry ReadMeshGroup(hid_t f, const std::string& w) {
    Hid group = MustId(H5Gopen2(f, "mesh", H5P_DEFAULT), H5Gclose, w, "cannot open group mesh");
    auto read = [&](const char* name, hid_t type, int columns, size_t element_bytes) {
      Hid ds = OpenDataset(group.get(), name, w);
      Hid space(H5Dget_space(ds.get()), H5Sclose);
      hsize_t dims[2] = {0, 0};
      const int rank = H5Sget_simple_extent_ndims(space.get());
      H5Sget_simple_extent_dims(space.get(), dims, nullptr);
      if (rank != (columns > 1 ? 2 : 1) || (columns > 1 && dims[1] != hsize_t(columns)) ||
          dims[0] > (hsize_t(1) << 28))
        throw DataError(w + ": corrupt run file: dataset 'mesh/" + name + "' has a bad shape");
      std::vector<unsigned char> bytes(dims[0] * columns * element_bytes);
      WholeIo(false, ds.get(), type, bytes.data(), w, name);
      return std::make_pair(static_cast<size_t>(dims[0]), bytes);
    };
    MeshRunGeometry g;
    {
      auto [n, bytes] = read("positions", H5T_NATIVE_DOUBLE, 3, sizeof(double));
      g.mesh.positions.resize(n);
      std::memcpy(g.mesh.positions.data(), bytes.data(), bytes.size());
    }
    {
      auto [n, bytes] = read("triangles", H5T_NATIVE_INT32, 3, sizeof(int32_t));
      g.mesh.triangles.resize(n);
      std::memcpy(g.mesh.triangles.data(), bytes.data(), bytes.size());
    }
    const auto frames =
        static_cast<size_t>(ReadNumberAttr<int64_t>(group.get(), "num_frames", H5T_NATIVE_INT64, w));
    {
      auto [n, bytes] = read("frame_vertex", H5T_NATIVE_INT32, 1, sizeof(int32_t));
      if (n != std::max<size_t>(frames, 1))
        throw DataError(w + ": corrupt run file: dataset 'mesh/frame_vertex' has a bad shape");
      g.frame_vertex.resize(n);
      std::memcpy(g.frame_vertex.data(), bytes.data(), bytes.size());
      g.frame_vertex.resize(frames);
    }
    {
      auto [n, bytes] = read("frame_position_mm", H5T_NATIVE_DOUBLE, 3, sizeof(double));
      if (n != std::max<size_t>(frames, 1))
        throw DataError(w + ": corrupt run file: dataset 'mesh/frame_position_mm' has a bad shape");
      g.frame_position_mm.resize(n);
      std::memcpy(g.frame_position_mm.data(), bytes.data(), bytes.size());
      g.frame_position_mm.resize(frames);
    }
    return g;
  }

  // Builds every dataset and attribute of a new file (before SWMR).
  void BuildSkeleton() {
    const std::string& w = where();
    const hid_t f = file.get();
    WriteAttr(f, "format", std::string(kRunFileFormat), w);
    WriteAttr(f, "sweep_fingerprint", info.sweep_fingerprint, w);
    WriteAttr(f, "config_fingerprint", info.config_fingerprint, w);
    WriteAttr(f, "width", static_cast<int64_t>(info.width), w);
    WriteAttr(f, "height", static_cast<int64_t>(info.height), w);
    WriteAttr(f, "channels", info.channels, w);
    WriteAttr(f, "pixel_pitch_mm", info.pixel_pitch_mm, w);
    WriteAttr(f, "noise_floor", info.noise_floor, w);
    WriteAttr(f, "saturation", info.saturation, w);
    WriteAttr(f, "counter_names", info.counter_names, w);
    std::vector<std::string> names;
    for (const VariantSpec& v : info.variants) names.push_back(v.name);
    WriteAttr(f, "variant_names", names, w);
    WriteAttr(f, "sample_chunk_rows", static_cast<int64_t>(options.sample_chunk_rows), w);

    const hsize_t H = info.height, W = info.width, Ch = C();
    {
      Hid dcpl = UnfilteredDcpl(kFrameChunkRows, frame_type.get(), nullptr);
      CreateDataset(f, "frames", frame_type.get(), {0}, {H5S_UNLIMITED}, dcpl.get(), w);
    }
    {
      const int32_t fill = -1;
      Hid dcpl = ContiguousDcpl(H5T_NATIVE_INT32, &fill);
      CreateDataset(f, "selection", H5T_NATIVE_INT32, {H, W}, {H, W}, dcpl.get(), w);
    }
    {
      Hid g = MustId(H5Gcreate2(f, "samples", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                     H5Gclose,
                     w,
                     "cannot create group samples");
      const hsize_t chunk = static_cast<hsize_t>(options.sample_chunk_rows);
      Hid dcpl = FilteredDcpl(1, &chunk);
      CreateDataset(g.get(), "rows", sample_type.get(), {0}, {H5S_UNLIMITED}, dcpl.get(), w);
      std::vector<unsigned char> fill(H5Tget_size(index_type.get()), 0);
      Put<int64_t>(fill.data(), io.first, -1);
      Hid dcpl2 = UnfilteredDcpl(PointChunk(fill.size()), index_type.get(), fill.data());
      CreateDataset(g.get(), "index", index_type.get(), {P()}, {P()}, dcpl2.get(), w);
    }
    {
      Hid g = MustId(H5Gcreate2(f, "variants", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                     H5Gclose,
                     w,
                     "cannot create group variants");
      for (size_t i = 0; i < info.variants.size(); ++i) {
        const VariantSpec& spec = info.variants[i];
        Variant& v = variants[i];
        Hid vg =
            MustId(H5Gcreate2(g.get(), spec.name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                   H5Gclose,
                   w,
                   "cannot create group variants/" + spec.name);
        WriteAttr(vg.get(), "kind", std::string(KindName(spec.kind)), w);
        WriteAttr(vg.get(), "num_segments", static_cast<int64_t>(spec.num_segments), w);
        WriteAttr(vg.get(), "shared_falloff", static_cast<int64_t>(spec.shared_falloff), w);
        WriteAttr(vg.get(), "max_terms", static_cast<int64_t>(spec.max_terms), w);
        Hid d1 =
            UnfilteredDcpl(PointChunk(H5Tget_size(state_type.get())), state_type.get(), nullptr);
        CreateDataset(vg.get(), "state", state_type.get(), {P()}, {P()}, d1.get(), w);
        Hid d2 = UnfilteredDcpl(PointChunk(v.size), v.params_type.get(), nullptr);
        CreateDataset(vg.get(), "params", v.params_type.get(), {P()}, {P()}, d2.get(), w);
        // The variant's own texture (Eq. 6 with its own models), contiguous like the selection.
        const double one = 1.0;
        Hid d3 = ContiguousDcpl(H5T_NATIVE_DOUBLE, &one);
        CreateDataset(
            vg.get(), "texture_rho", H5T_NATIVE_DOUBLE, {H, W, Ch}, {H, W, Ch}, d3.get(), w);
        Hid d4 = ContiguousDcpl(-1, nullptr);
        CreateDataset(
            vg.get(), "texture_count", H5T_NATIVE_INT32, {H, W, Ch}, {H, W, Ch}, d4.get(), w);
      }
    }
    if (info.mesh) WriteMeshGroup(f, *info.mesh, w);
    {
      // One row per variant (one unused row when there are none: a dataset cannot be empty here).
      const hsize_t V = std::max<size_t>(1, info.variants.size());
      Hid dcpl = Dcpl();
      CreateDataset(f, "summary", summary_type.get(), {V}, {V}, dcpl.get(), w);
    }
    {
      Hid dcpl = ContiguousDcpl(-1, nullptr);
      CreateDataset(f, "progress", progress_type.get(), {2}, {2}, dcpl.get(), w);
    }
  }

  void OpenDatasets() {
    const std::string& w = where();
    const hid_t f = file.get();
    ds_frames = OpenDataset(f, "frames", w);
    ds_selection = OpenDataset(f, "selection", w);
    ds_rows = OpenDataset(f, "samples/rows", w);
    ds_index = OpenDataset(f, "samples/index", w);
    ds_summary = OpenDataset(f, "summary", w);
    ds_progress = OpenDataset(f, "progress", w);
    for (size_t i = 0; i < variants.size(); ++i) {
      const std::string g = "variants/" + info.variants[i].name;
      variants[i].state = OpenDataset(f, (g + "/state").c_str(), w);
      variants[i].params = OpenDataset(f, (g + "/params").c_str(), w);
      variants[i].rho = OpenDataset(f, (g + "/texture_rho").c_str(), w);
      variants[i].count = OpenDataset(f, (g + "/texture_count").c_str(), w);
    }
  }

  void CloseDatasets() {
    ds_frames.Reset();
    ds_selection.Reset();
    ds_rows.Reset();
    ds_index.Reset();
    ds_summary.Reset();
    ds_progress.Reset();
    for (Variant& v : variants) {
      v.state.Reset();
      v.params.Reset();
      v.rho.Reset();
      v.count.Reset();
    }
  }

  // Reads the RunInfo and options the file was created with.
  void ReadStoredInfo() {
    const std::string& w = where();
    const hid_t f = file.get();
    const std::string format = ReadStringAttr(f, "format", w);
    if (format != kRunFileFormat && format.rfind("lucent-run/", 0) == 0)
      throw DataError(w + ": run file of another format version ('" + format + "', expected '" +
                      kRunFileFormat + "'); fit the sweep again");
    if (format != kRunFileFormat)
      throw DataError(w + ": not a Lucent run file (format '" + format + "', expected '" +
                      kRunFileFormat + "')");
    info = RunInfo{};
    info.sweep_fingerprint = ReadStringAttr(f, "sweep_fingerprint", w);
    info.config_fingerprint = ReadStringAttr(f, "config_fingerprint", w);
    info.width = static_cast<int>(ReadNumberAttr<int64_t>(f, "width", H5T_NATIVE_INT64, w));
    info.height = static_cast<int>(ReadNumberAttr<int64_t>(f, "height", H5T_NATIVE_INT64, w));
    info.channels = ReadStringsAttr(f, "channels", w);
    info.pixel_pitch_mm = ReadNumberAttr<double>(f, "pixel_pitch_mm", H5T_NATIVE_DOUBLE, w);
    info.noise_floor = ReadNumberAttr<double>(f, "noise_floor", H5T_NATIVE_DOUBLE, w);
    info.saturation = ReadNumberAttr<double>(f, "saturation", H5T_NATIVE_DOUBLE, w);
    info.counter_names = ReadStringsAttr(f, "counter_names", w);
    options.sample_chunk_rows =
        static_cast<int>(ReadNumberAttr<int64_t>(f, "sample_chunk_rows", H5T_NATIVE_INT64, w));
    for (const std::string& name : ReadStringsAttr(f, "variant_names", w)) {
      const std::string g = "variants/" + name;
      if (H5Lexists(f, "variants", H5P_DEFAULT) <= 0 || H5Lexists(f, g.c_str(), H5P_DEFAULT) <= 0) {
        H5Eclear2(H5E_DEFAULT);
        throw DataError(w + ": corrupt run file: group '" + g + "' is missing");
      }
      Hid vg = MustId(H5Gopen2(f, g.c_str(), H5P_DEFAULT), H5Gclose, w, "cannot open " + g);
      VariantSpec spec;
      spec.name = name;
      spec.kind = ReadStringAttr(vg.get(), "kind", w) == "dipole" ? VariantKind::kDipole
                                                                  : VariantKind::kExponential;
      spec.num_segments =
          static_cast<int>(ReadNumberAttr<int64_t>(vg.get(), "num_segments", H5T_NATIVE_INT64, w));
      spec.shared_falloff =
          ReadNumberAttr<int64_t>(vg.get(), "shared_falloff", H5T_NATIVE_INT64, w) != 0;
      spec.max_terms =
          static_cast<int>(ReadNumberAttr<int64_t>(vg.get(), "max_terms", H5T_NATIVE_INT64, w));
      info.variants.push_back(spec);
    }
    if (H5Lexists(f, "mesh", H5P_DEFAULT) > 0) {
      info.mesh = ReadMeshGroup(f, w);
    } else {
      H5Eclear2(H5E_DEFAULT);
    }
    std::string why;
    if (!info.Check(&why)) throw DataError(w + ": corrupt run file: " + why);
  }

  // Packs and checks one progress slot; returns false when its checksum fails.
  bool ParseProgress(const unsigned char* rec, int64_t* out_seq) const {
    const size_t n = H5Tget_size(progress_type.get());
    const uint64_t sum = Get<uint64_t>(rec, po.checksum);
    if (sum != Fnv1a(rec, n - sizeof(uint64_t)) || Get<int64_t>(rec, po.seq) <= 0) return false;
    *out_seq = Get<int64_t>(rec, po.seq);
    return true;
  }

  // Loads the last complete commit (the valid slot with the highest sequence number).
  void LoadProgress() {
    const std::string& w = where();
    const size_t n = H5Tget_size(progress_type.get());
    std::vector<unsigned char> buf(2 * n, 0);
    WholeIo(false, ds_progress.get(), progress_type.get(), buf.data(), w, "progress");
    int best = -1;
    int64_t best_seq = 0;
    for (int s = 0; s < 2; ++s) {
      int64_t q = 0;
      if (ParseProgress(buf.data() + s * n, &q) && q > best_seq) {
        best = s;
        best_seq = q;
      }
    }
    counters.assign(info.counter_names.size(), 0);
    if (best < 0) {
      // A file whose first commit (made by Create) never completed cannot come from Create,
      // which renames only a complete skeleton.
      throw DataError(w + ": corrupt run file: no valid progress record");
    }
    const unsigned char* rec = buf.data() + best * n;
    seq = best_seq;
    frames_done = Get<int64_t>(rec, po.frames);
    rows_end = Get<int64_t>(rec, po.rows);
    done_flags = Get<int64_t>(rec, po.flags);
    for (size_t k = 0; k < counters.size(); ++k)
      counters[k] = Get<int64_t>(rec, po.counters + 8 * k);
  }

  // Reads the per-point tables into memory, dropping (and, when writing, erasing) every entry of
  // a commit after `seq`.
  void LoadPointTables(bool roll_back) {
    const std::string& w = where();
    const size_t isz = H5Tget_size(index_type.get());
    std::vector<unsigned char> buf(P() * isz);
    WholeIo(false, ds_index.get(), index_type.get(), buf.data(), w, "samples/index");
    ranges.assign(P(), SampleRange{});
    bool changed = false;
    for (hsize_t p = 0; p < P(); ++p) {
      unsigned char* rec = buf.data() + p * isz;
      const int64_t first = Get<int64_t>(rec, io.first);
      const int64_t count = Get<int64_t>(rec, io.count);
      const int64_t commit = Get<int64_t>(rec, io.commit);
      if (first < 0) continue;
      if (commit > seq || commit <= 0 || count < 0 || first + count > rows_end) {
        std::memset(rec, 0, isz);
        Put<int64_t>(rec, io.first, -1);
        changed = true;
        continue;
      }
      ranges[p] = SampleRange{first, count};
    }
    if (changed && roll_back)
      WholeIo(true, ds_index.get(), index_type.get(), buf.data(), w, "samples/index");

    const size_t ssz = H5Tget_size(state_type.get());
    for (Variant& v : variants) {
      std::vector<unsigned char> st(P() * ssz);
      WholeIo(false, v.state.get(), state_type.get(), st.data(), w, "variant state");
      v.status.assign(P(), PointStatus::kNotDone);
      std::vector<hsize_t> erase;
      for (hsize_t p = 0; p < P(); ++p) {
        unsigned char* rec = st.data() + p * ssz;
        const int8_t status = Get<int8_t>(rec, sto.status);
        const int64_t commit = Get<int64_t>(rec, sto.commit);
        if (status == 0) continue;
        if (commit > seq || commit <= 0 || status < 0 ||
            status > static_cast<int8_t>(PointStatus::kNoSamples)) {
          std::memset(rec, 0, ssz);
          erase.push_back(p);
          continue;
        }
        v.status[p] = static_cast<PointStatus>(status);
      }
      if (!erase.empty() && roll_back) {
        WholeIo(true, v.state.get(), state_type.get(), st.data(), w, "variant state");
        std::vector<unsigned char> zero(v.size, 0);
        for (hsize_t p : erase)
          RowsIo(true, v.params.get(), v.params_type.get(), p, 1, zero.data(), w, "variant params");
      }
    }
  }

  // Cuts the appendable tables back to the last commit.
  void TruncateToCommit() {
    const std::string& w = where();
    const hsize_t nf = Extent0(ds_frames.get());
    const hsize_t nr = Extent0(ds_rows.get());
    if (static_cast<int64_t>(nf) < frames_done || static_cast<int64_t>(nr) < rows_end)
      throw DataError(w + ": corrupt run file: the progress record counts more rows than stored");
    if (static_cast<int64_t>(nf) > frames_done) {
      const hsize_t d = static_cast<hsize_t>(frames_done);
      Must(H5Dset_extent(ds_frames.get(), &d), w, "cannot truncate frames");
    }
    if (static_cast<int64_t>(nr) > rows_end) {
      const hsize_t d = static_cast<hsize_t>(rows_end);
      Must(H5Dset_extent(ds_rows.get(), &d), w, "cannot truncate samples/rows");
    }
    frames_written = frames_done;
  }

  void Flush() { Must(H5Fflush(file.get(), H5F_SCOPE_GLOBAL), where(), "cannot flush"); }

  void WriteProgress(int64_t new_seq) {
    const size_t n = H5Tget_size(progress_type.get());
    std::vector<unsigned char> rec(n, 0);
    Put<int64_t>(rec.data(), po.seq, new_seq);
    Put<int64_t>(rec.data(), po.frames, frames_written);
    Put<int64_t>(rec.data(), po.rows, rows_end);
    Put<int64_t>(rec.data(), po.flags, done_flags);
    for (size_t k = 0; k < counters.size(); ++k)
      Put<int64_t>(rec.data(), po.counters + 8 * k, counters[k]);
    Put<uint64_t>(rec.data(), po.checksum, Fnv1a(rec.data(), n - sizeof(uint64_t)));
    RowsIo(true,
           ds_progress.get(),
           progress_type.get(),
           static_cast<hsize_t>(new_seq % 2),
           1,
           rec.data(),
           where(),
           "progress");
  }

  // Data first, flush, then the done mark, flush.
  void Commit() {
    Flush();
    WriteProgress(seq + 1);
    Flush();
    seq += 1;
    frames_done = frames_written;
  }

  void StartSwmr() { Must(H5Fstart_swmr_write(file.get()), where(), "cannot start SWMR writing"); }

  void RequireWritable() const {
    if (read_only) throw std::logic_error(path + ": run file is open read-only");
  }
  void RequirePoint(int point) const {
    if (point < 0 || static_cast<hsize_t>(point) >= P())
      throw std::invalid_argument(path + ": point " + std::to_string(point) + " out of range");
  }
  const Variant& V(int variant) const {
    if (variant < 0 || variant >= static_cast<int>(variants.size()))
      throw std::invalid_argument(path + ": variant index " + std::to_string(variant) +
                                  " out of range");
    return variants[variant];
  }
};

RunFile::RunFile(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RunFile::RunFile(RunFile&&) noexcept = default;
RunFile& RunFile::operator=(RunFile&&) noexcept = default;
RunFile::~RunFile() {
  if (impl_ && impl_->file.valid()) {
    impl_->CloseDatasets();
    impl_->file.Reset();
  }
}

RunFile RunFile::Create(const std::string& path,
                        const RunInfo& info,
                        const RunFileOptions& options) {
  SilenceHdf5();
  std::string why;
  if (!info.Check(&why)) throw ConfigError(path + ": " + why);
  if (!options.Check(&why)) throw ConfigError(path + ": " + why);
  if (FileExists(path) && !options.overwrite_foreign && !IsRunFile(path))
    throw DataError(path + ": exists and is not a Lucent run file; refusing to overwrite it");

  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->info = info;
  impl->options = options;
  impl->counters.assign(info.counter_names.size(), 0);
  impl->BuildTypes();
  const std::string partial = path + ".partial";
  {
    Hid fapl = LatestFapl(false);
    impl->file = MustId(H5Fcreate(partial.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get()),
                        H5Fclose,
                        partial,
                        "cannot create the run file");
    impl->BuildSkeleton();
    impl->OpenDatasets();
    impl->WriteProgress(1);  // Commit 1: the empty run.
    impl->CloseDatasets();
    Must(H5Fflush(impl->file.get(), H5F_SCOPE_GLOBAL), partial, "cannot flush");
    impl->file.Reset();
  }
  if (std::rename(partial.c_str(), path.c_str()) != 0)
    throw DataError(path + ": cannot rename " + partial + " into place: " + std::strerror(errno));
  Hid fapl = LatestFapl(false);
  impl->file = MustId(H5Fopen(path.c_str(), H5F_ACC_RDWR, fapl.get()),
                      H5Fclose,
                      path,
                      "cannot reopen the new run file");
  impl->StartSwmr();
  impl->OpenDatasets();
  impl->seq = 1;
  impl->ranges.assign(impl->P(), SampleRange{});
  for (Impl::Variant& v : impl->variants) v.status.assign(impl->P(), PointStatus::kNotDone);
  return RunFile(std::move(impl));
}

namespace {

// Opens an existing file for Resume/OpenReadOnly with the checks and messages of a refusal.
Hid OpenExisting(const std::string& path, bool write) {
  if (!FileExists(path)) throw DataError(path + ": no such run file");
  if (!HasHdf5Signature(path)) throw DataError(path + ": not a Lucent run file (not an HDF5 file)");
  hid_t id;
  std::string error;
  if (write) {
    Hid fapl = LatestFapl(true);
    id = H5Fopen(path.c_str(), H5F_ACC_RDWR, fapl.get());
    if (id < 0) error = TakeH5Error();
  } else {
    id = OpenReadOnlyId(path, &error);
    // A writer killed while it held the file open outside SWMR (Resume's short roll-back) leaves
    // a flag that only a read-write open may clear.
    if (id < 0 && error.find("already open for write") != std::string::npos)
      throw DataError(path +
                      ": the run was interrupted while it was being resumed; resume it "
                      "(lucent fit --resume) before reading it");
  }
  if (id < 0)
    throw DataError(path + ": cannot open the run file (truncated or corrupt?): " + error);
  return Hid(id, H5Fclose);
}

}  // namespace

namespace {

// Throws the DataError of a refused resume when the stored identity differs from `expected`.
void CheckSameRun(const std::string& path, const RunInfo& got, const RunInfo& expected) {
  if (got.sweep_fingerprint != expected.sweep_fingerprint)
    throw DataError(path +
                    ": the run file belongs to another sweep (sweep fingerprint differs); "
                    "start a new run without --resume");
  if (got.config_fingerprint != expected.config_fingerprint)
    throw DataError(path +
                    ": the run file was made with another fit config (config fingerprint "
                    "differs); start a new run without --resume");
  std::ostringstream a, b;
  a << got;
  b << expected;
  bool same_variants = got.variants.size() == expected.variants.size();
  for (size_t i = 0; same_variants && i < got.variants.size(); ++i) {
    const VariantSpec& x = got.variants[i];
    const VariantSpec& y = expected.variants[i];
    same_variants = x.name == y.name && x.kind == y.kind && x.num_segments == y.num_segments &&
                    x.shared_falloff == y.shared_falloff && x.max_terms == y.max_terms;
  }
  if (a.str() != b.str() || got.channels != expected.channels || !same_variants ||
      got.counter_names != expected.counter_names ||
      !SameBits(got.noise_floor, expected.noise_floor) ||
      !SameBits(got.pixel_pitch_mm, expected.pixel_pitch_mm) ||
      !SameBits(got.saturation, expected.saturation) || got.mesh.has_value() != expected.mesh.has_value() ||
      (got.mesh && !(*got.mesh == *expected.mesh)))
    throw DataError(path +
                    ": the run file's field, channels, variants or counters differ from "
                    "this run's (" +
                    a.str() + " vs " + b.str() + ")");
}

}  // namespace

RunFile RunFile::Resume(const std::string& path, const RunInfo& expected) {
  SilenceHdf5();
  // Refuse a foreign or other run without writing to it: check read-only first where HDF5 lets
  // us (it does not after a kill outside SWMR; the read-write open below then checks).
  if (FileExists(path) && HasHdf5Signature(path)) {
    const hid_t id = OpenReadOnlyId(path, nullptr);
    if (id >= 0) {
      Impl probe;
      probe.path = path;
      probe.file = Hid(id, H5Fclose);
      probe.ReadStoredInfo();
      CheckSameRun(path, probe.info, expected);
    }
  }
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->file = OpenExisting(path, /*write=*/true);
  impl->ReadStoredInfo();
  CheckSameRun(path, impl->info, expected);
  // What a killed writer wrote after its last flush may lie beyond the end of allocated space
  // the superblock records; allocate past all of it (h5clear --increment=0) so that no new
  // block overlaps bytes already in the file.
  Must(H5Fincrement_filesize(impl->file.get(), 0), path, "cannot set the end of the file");
  impl->BuildTypes();
  impl->OpenDatasets();
  impl->LoadProgress();
  impl->TruncateToCommit();
  impl->LoadPointTables(/*roll_back=*/true);
  impl->CloseDatasets();
  impl->Flush();
  impl->StartSwmr();
  impl->OpenDatasets();
  return RunFile(std::move(impl));
}

RunFile RunFile::OpenReadOnly(const std::string& path) {
  SilenceHdf5();
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->read_only = true;
  impl->file = OpenExisting(path, /*write=*/false);
  impl->ReadStoredInfo();
  impl->BuildTypes();
  impl->OpenDatasets();
  impl->LoadProgress();
  impl->frames_written = impl->frames_done;
  impl->LoadPointTables(/*roll_back=*/false);
  return RunFile(std::move(impl));
}

const RunInfo& RunFile::info() const { return impl_->info; }
const std::string& RunFile::path() const { return impl_->path; }
int64_t RunFile::commit_count() const { return impl_->seq; }

void RunFile::Commit() {
  impl_->RequireWritable();
  impl_->Commit();
}

// ---- frames ----

void RunFile::AppendFrame(const FrameRecord& r) {
  Impl& m = *impl_;
  m.RequireWritable();
  if (r.index != m.frames_written)
    throw std::invalid_argument(m.path + ": frame " + std::to_string(r.index) +
                                " appended out of order (expected " +
                                std::to_string(m.frames_written) + ")");
  if (r.name.size() > static_cast<size_t>(kMaxFrameNameBytes))
    throw DataError(m.path + ": frame '" + r.name + "': name longer than " +
                    std::to_string(kMaxFrameNameBytes) + " bytes");
  std::vector<unsigned char> rec(H5Tget_size(m.frame_type.get()), 0);
  Put<int32_t>(rec.data(), m.fo.index, r.index);
  std::memcpy(rec.data() + m.fo.name, r.name.data(), r.name.size());
  Put<int8_t>(rec.data(), m.fo.status, static_cast<int8_t>(r.status));
  Put<double>(rec.data(), m.fo.x, r.spot_x_px);
  Put<double>(rec.data(), m.fo.y, r.spot_y_px);
  Put<double>(rec.data(), m.fo.quality, r.quality);
  std::memcpy(rec.data() + m.fo.reason,
              r.reason.data(),
              std::min(r.reason.size(), static_cast<size_t>(kMaxFrameReasonBytes)));
  const hsize_t n = static_cast<hsize_t>(m.frames_written) + 1;
  Must(H5Dset_extent(m.ds_frames.get(), &n), m.path, "cannot extend frames");
  RowsIo(true, m.ds_frames.get(), m.frame_type.get(), n - 1, 1, rec.data(), m.path, "frames");
  m.frames_written += 1;
}

int64_t RunFile::NumFrames() const { return impl_->frames_written; }
int64_t RunFile::NumFramesDone() const { return impl_->frames_done; }

std::vector<FrameRecord> RunFile::ReadFrames() const {
  const Impl& m = *impl_;
  const size_t sz = H5Tget_size(m.frame_type.get());
  const hsize_t n = static_cast<hsize_t>(m.frames_written);
  std::vector<unsigned char> buf(n * sz);
  RowsIo(false, m.ds_frames.get(), m.frame_type.get(), 0, n, buf.data(), m.path, "frames");
  std::vector<FrameRecord> out(n);
  for (hsize_t i = 0; i < n; ++i) {
    const unsigned char* rec = buf.data() + i * sz;
    FrameRecord& r = out[i];
    r.index = Get<int32_t>(rec, m.fo.index);
    const char* name = reinterpret_cast<const char*>(rec + m.fo.name);
    r.name.assign(name, strnlen(name, kMaxFrameNameBytes + 1));
    r.status = static_cast<FrameStatus>(Get<int8_t>(rec, m.fo.status));
    r.spot_x_px = Get<double>(rec, m.fo.x);
    r.spot_y_px = Get<double>(rec, m.fo.y);
    r.quality = Get<double>(rec, m.fo.quality);
    const char* reason = reinterpret_cast<const char*>(rec + m.fo.reason);
    r.reason.assign(reason, strnlen(reason, kMaxFrameReasonBytes + 1));
  }
  return out;
}

// ---- selection ----

void RunFile::WriteSelection(const std::vector<int32_t>& frame_per_pixel) {
  Impl& m = *impl_;
  m.RequireWritable();
  if (frame_per_pixel.size() != m.P())
    throw std::invalid_argument(m.path + ": selection has " +
                                std::to_string(frame_per_pixel.size()) + " pixels, expected " +
                                std::to_string(m.P()));
  if (m.done_flags & kDoneSelection)
    throw std::logic_error(m.path + ": the selection is already written");
  WholeIo(true,
          m.ds_selection.get(),
          H5T_NATIVE_INT32,
          const_cast<int32_t*>(frame_per_pixel.data()),
          m.path,
          "selection");
  m.done_flags |= kDoneSelection;
}

bool RunFile::HasSelection() const { return impl_->done_flags & kDoneSelection; }

std::vector<int32_t> RunFile::ReadSelection() const {
  const Impl& m = *impl_;
  std::vector<int32_t> out(m.P(), -1);
  if (!HasSelection()) return out;
  WholeIo(false, m.ds_selection.get(), H5T_NATIVE_INT32, out.data(), m.path, "selection");
  return out;
}

// ---- samples ----

void RunFile::RoundToStored(PointSamples* s) {
  for (double& v : s->r_mm) v = static_cast<float>(v);
  for (double& v : s->theta) v = static_cast<float>(v);
  for (double& v : s->value) v = static_cast<float>(v);
}

void RunFile::WritePointSamples(int point, const PointSamples& s) {
  Impl& m = *impl_;
  m.RequireWritable();
  m.RequirePoint(point);
  const int C = m.C();
  const size_t n = s.r_mm.size();
  if (s.num_channels != C || s.value.size() != n * C || (!s.theta.empty() && s.theta.size() != n))
    throw std::invalid_argument(m.path + ": point " + std::to_string(point) +
                                ": samples do not match the run's " + std::to_string(C) +
                                " channels or have arrays of different sizes");
  if (m.ranges[point].first_row >= 0)
    throw std::logic_error(m.path + ": samples of point " + std::to_string(point) +
                           " are already stored");
  const int64_t chunk = m.options.sample_chunk_rows;
  const int64_t padded = (static_cast<int64_t>(n) + chunk - 1) / chunk * chunk;
  const int64_t first = m.rows_end;
  if (padded > 0) {
    const size_t sz = H5Tget_size(m.sample_type.get());
    std::vector<unsigned char> buf(static_cast<size_t>(padded) * sz, 0);
    for (int64_t i = 0; i < padded; ++i) {
      unsigned char* rec = buf.data() + i * sz;
      if (i >= static_cast<int64_t>(n)) {
        Put<int32_t>(rec, m.so.point, -1);  // Padding up to the chunk boundary.
        continue;
      }
      Put<int32_t>(rec, m.so.point, point);
      Put<float>(rec, m.so.r, static_cast<float>(s.r_mm[i]));
      Put<float>(rec, m.so.theta, s.theta.empty() ? 0.0f : static_cast<float>(s.theta[i]));
      for (int ch = 0; ch < C; ++ch)
        Put<float>(rec, m.so.value + 4 * ch, static_cast<float>(s.value[i * C + ch]));
    }
    const hsize_t end = static_cast<hsize_t>(first + padded);
    Must(H5Dset_extent(m.ds_rows.get(), &end), m.path, "cannot extend samples/rows");
    RowsIo(true,
           m.ds_rows.get(),
           m.sample_type.get(),
           static_cast<hsize_t>(first),
           static_cast<hsize_t>(padded),
           buf.data(),
           m.path,
           "samples/rows");
  }
  std::vector<unsigned char> rec(H5Tget_size(m.index_type.get()), 0);
  Put<int64_t>(rec.data(), m.io.first, first);
  Put<int64_t>(rec.data(), m.io.count, static_cast<int64_t>(n));
  Put<int64_t>(rec.data(), m.io.commit, m.seq + 1);
  RowsIo(true,
         m.ds_index.get(),
         m.index_type.get(),
         static_cast<hsize_t>(point),
         1,
         rec.data(),
         m.path,
         "samples/index");
  m.rows_end = first + padded;
  m.ranges[point] = SampleRange{first, static_cast<int64_t>(n)};
}

bool RunFile::HasSamples(int point) const {
  impl_->RequirePoint(point);
  return impl_->ranges[point].first_row >= 0;
}

SampleRange RunFile::GetSampleRange(int point) const {
  impl_->RequirePoint(point);
  return impl_->ranges[point];
}

int64_t RunFile::NumSampleRows() const { return impl_->rows_end; }

PointSamples RunFile::ReadPointSamples(int point) const {
  const Impl& m = *impl_;
  m.RequirePoint(point);
  const SampleRange range = m.ranges[point];
  PointSamples s;
  s.num_channels = m.C();
  if (range.first_row < 0 || range.count == 0) return s;
  const size_t sz = H5Tget_size(m.sample_type.get());
  std::vector<unsigned char> buf(static_cast<size_t>(range.count) * sz);
  RowsIo(false,
         m.ds_rows.get(),
         m.sample_type.get(),
         static_cast<hsize_t>(range.first_row),
         static_cast<hsize_t>(range.count),
         buf.data(),
         m.path,
         "samples/rows");
  const int C = m.C();
  s.r_mm.resize(range.count);
  s.theta.resize(range.count);
  s.value.resize(range.count * C);
  for (int64_t i = 0; i < range.count; ++i) {
    const unsigned char* rec = buf.data() + i * sz;
    if (Get<int32_t>(rec, m.so.point) != point)
      throw DataError(m.path + ": corrupt run file: sample row " +
                      std::to_string(range.first_row + i) + " does not belong to point " +
                      std::to_string(point));
    s.r_mm[i] = Get<float>(rec, m.so.r);
    s.theta[i] = Get<float>(rec, m.so.theta);
    for (int ch = 0; ch < C; ++ch) s.value[i * C + ch] = Get<float>(rec, m.so.value + 4 * ch);
  }
  return s;
}

// ---- fitted models ----

int RunFile::VariantIndex(const std::string& name) const {
  const auto& v = impl_->info.variants;
  for (size_t i = 0; i < v.size(); ++i)
    if (v[i].name == name) return static_cast<int>(i);
  return -1;
}

void RunFile::WritePointResult(int variant, int point, const PointResult& r) {
  impl_->RequirePoint(point);
  if (impl_->V(variant).status[point] != PointStatus::kNotDone)
    throw std::logic_error(impl_->path + ": variant '" + impl_->info.variants[variant].name +
                           "', point " + std::to_string(point) + ": already recorded");
  WritePointRecord(variant, point, r, /*state_first=*/false);
}

void RunFile::UpdatePointResult(int variant, int point, const PointResult& r) {
  impl_->RequirePoint(point);
  if (impl_->V(variant).status[point] == PointStatus::kNotDone)
    throw std::logic_error(impl_->path + ": variant '" + impl_->info.variants[variant].name +
                           "', point " + std::to_string(point) + ": nothing recorded to update");
  WritePointRecord(variant, point, r, /*state_first=*/true);
}

void RunFile::WritePointRecord(int variant, int point, const PointResult& r, bool state_first) {
  Impl& m = *impl_;
  m.RequireWritable();
  m.RequirePoint(point);
  const Impl::Variant& v = m.V(variant);
  const VariantSpec& spec = m.info.variants[variant];
  const int C = m.C();
  const std::string who = m.path + ": variant '" + spec.name + "', point " + std::to_string(point);
  if (r.status == PointStatus::kNotDone)
    throw std::invalid_argument(who + ": cannot record status not_done");
  if (!r.log_error.empty() && static_cast<int>(r.log_error.size()) != C)
    throw std::invalid_argument(who + ": log_error needs one value per channel");
  std::vector<unsigned char> rec(v.size, 0);
  unsigned char* p = rec.data();
  const VariantShape& sh = v.shape;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int ch = 0; ch < C; ++ch)
    Put<double>(p, v.loge + 8 * ch, r.log_error.empty() ? nan : r.log_error[ch]);
  if (spec.kind == VariantKind::kExponential) {
    const PointModel& model = r.model;
    const bool has = !model.profiles.empty();
    if (has) {
      if (model.num_segments != sh.segments || model.shared_falloff != spec.shared_falloff ||
          model.num_channels != C ||
          static_cast<int>(model.profiles.size()) != sh.segments * sh.profile_channels ||
          model.channel_scale.size() > static_cast<size_t>(C))
        throw std::invalid_argument(who + ": model shape does not match the variant");
      for (const ExpProfile& prof : model.profiles)
        if (prof.num_terms() > sh.terms || prof.falloff_per_mm.size() != prof.c.size())
          throw std::invalid_argument(who + ": profile has more than " + std::to_string(sh.terms) +
                                      " terms");
    }
    Put<int8_t>(p, v.has_model, has ? 1 : 0);
    for (int ch = 0; ch < C; ++ch) {
      const double scale =
          has && ch < static_cast<int>(model.channel_scale.size()) ? model.channel_scale[ch] : nan;
      Put<double>(p, v.scale + 8 * ch, scale);
    }
    if (has) {
      // Index [segment][profile channel][term]; PointModel indexes [channel * L + segment].
      for (int l = 0; l < sh.segments; ++l) {
        for (int cp = 0; cp < sh.profile_channels; ++cp) {
          const ExpProfile& prof = model.profiles[cp * sh.segments + l];
          const size_t slot = static_cast<size_t>(l) * sh.profile_channels + cp;
          Put<int8_t>(p, v.n + slot, static_cast<int8_t>(prof.num_terms()));
          for (int k = 0; k < prof.num_terms(); ++k) {
            Put<double>(p, v.c + 8 * (slot * sh.terms + k), prof.c[k]);
            Put<double>(p, v.d + 8 * (slot * sh.terms + k), prof.falloff_per_mm[k]);
          }
        }
      }
    }
  } else {
    const bool has = !r.dipole.empty();
    if (has && static_cast<int>(r.dipole.size()) != C)
      throw std::invalid_argument(who + ": dipole needs one entry per channel");
    Put<int8_t>(p, v.has_model, has ? 1 : 0);
    for (int ch = 0; has && ch < C; ++ch) {
      const DipoleParams& d = r.dipole[ch];
      Put<double>(p, v.sigma_s + 8 * ch, d.medium.sigma_s_per_mm);
      Put<double>(p, v.sigma_a + 8 * ch, d.medium.sigma_a_per_mm);
      Put<double>(p, v.g + 8 * ch, d.medium.g);
      Put<double>(p, v.eta + 8 * ch, d.medium.eta);
      Put<double>(p, v.log_scale + 8 * ch, d.log_scale);
    }
  }
  // A new record: parameters first, then the state that makes them count. An update: the state
  // first, marked with the coming commit, so that a kill before Commit() rolls the point back to
  // not done rather than leaving new parameters under an old committed state.
  std::vector<unsigned char> st(H5Tget_size(m.state_type.get()), 0);
  Put<int8_t>(st.data(), m.sto.status, static_cast<int8_t>(r.status));
  Put<int64_t>(st.data(), m.sto.commit, m.seq + 1);
  auto write_state = [&] {
    RowsIo(true,
           v.state.get(),
           m.state_type.get(),
           static_cast<hsize_t>(point),
           1,
           st.data(),
           m.path,
           "variant state");
  };
  if (state_first) write_state();
  RowsIo(true,
         v.params.get(),
         v.params_type.get(),
         static_cast<hsize_t>(point),
         1,
         rec.data(),
         m.path,
         "variant params");
  if (!state_first) write_state();
  m.variants[variant].status[point] = r.status;
}

PointStatus RunFile::GetPointStatus(int variant, int point) const {
  impl_->RequirePoint(point);
  return impl_->V(variant).status[point];
}

std::vector<PointStatus> RunFile::ReadPointStatuses(int variant) const {
  return impl_->V(variant).status;
}

PointResult RunFile::ReadPointResult(int variant, int point) const {
  const Impl& m = *impl_;
  m.RequirePoint(point);
  const Impl::Variant& v = m.V(variant);
  const VariantSpec& spec = m.info.variants[variant];
  PointResult r;
  r.status = v.status[point];
  if (r.status == PointStatus::kNotDone) return r;
  const int C = m.C();
  std::vector<unsigned char> rec(v.size, 0);
  RowsIo(false,
         v.params.get(),
         v.params_type.get(),
         static_cast<hsize_t>(point),
         1,
         rec.data(),
         m.path,
         "variant params");
  const unsigned char* p = rec.data();
  r.log_error.resize(C);
  for (int ch = 0; ch < C; ++ch) r.log_error[ch] = Get<double>(p, v.loge + 8 * ch);
  const bool has = Get<int8_t>(p, v.has_model) != 0;
  const VariantShape& sh = v.shape;
  if (spec.kind == VariantKind::kExponential) {
    if (!has) return r;
    PointModel& model = r.model;
    model.num_segments = sh.segments;
    model.num_channels = C;
    model.shared_falloff = spec.shared_falloff;
    model.channel_scale.clear();
    for (int ch = 0; ch < C; ++ch) {
      const double s = Get<double>(p, v.scale + 8 * ch);
      if (std::isnan(s)) break;
      model.channel_scale.push_back(s);
    }
    model.profiles.assign(static_cast<size_t>(sh.segments) * sh.profile_channels, ExpProfile{});
    for (int l = 0; l < sh.segments; ++l) {
      for (int cp = 0; cp < sh.profile_channels; ++cp) {
        ExpProfile& prof = model.profiles[cp * sh.segments + l];
        const size_t slot = static_cast<size_t>(l) * sh.profile_channels + cp;
        const int n = std::clamp<int>(Get<int8_t>(p, v.n + slot), 0, sh.terms);
        for (int k = 0; k < n; ++k) {
          prof.c.push_back(Get<double>(p, v.c + 8 * (slot * sh.terms + k)));
          prof.falloff_per_mm.push_back(Get<double>(p, v.d + 8 * (slot * sh.terms + k)));
        }
      }
    }
  } else if (has) {
    r.dipole.resize(C);
    for (int ch = 0; ch < C; ++ch) {
      DipoleParams& d = r.dipole[ch];
      d.medium.sigma_s_per_mm = Get<double>(p, v.sigma_s + 8 * ch);
      d.medium.sigma_a_per_mm = Get<double>(p, v.sigma_a + 8 * ch);
      d.medium.g = Get<double>(p, v.g + 8 * ch);
      d.medium.eta = Get<double>(p, v.eta + 8 * ch);
      d.log_scale = Get<double>(p, v.log_scale + 8 * ch);
    }
  }
  return r;
}

// ---- texture ----

void RunFile::WriteTexture(int variant, const TextureMap& t) {
  Impl& m = *impl_;
  m.RequireWritable();
  if (variant < 0 || variant >= static_cast<int>(m.variants.size()))
    throw std::invalid_argument(m.path + ": no variant " + std::to_string(variant));
  const std::string& name = m.info.variants[variant].name;
  const size_t cells = m.P() * m.C();
  if (t.width != m.info.width || t.height != m.info.height || t.num_channels != m.C() ||
      t.rho.size() != cells || t.count.size() != cells)
    throw std::invalid_argument(m.path + ": texture of " + name + " does not match the field");
  if (m.done_flags & TextureFlag(variant))
    throw std::logic_error(m.path + ": texture of " + name + " already written");
  const Impl::Variant& v = m.variants[variant];
  WholeIo(true,
          v.rho.get(),
          H5T_NATIVE_DOUBLE,
          const_cast<double*>(t.rho.data()),
          m.path,
          "texture_rho");
  std::vector<int32_t> count(t.count.begin(), t.count.end());
  WholeIo(true, v.count.get(), H5T_NATIVE_INT32, count.data(), m.path, "texture_count");
  m.done_flags |= TextureFlag(variant);
}

bool RunFile::HasTexture(int variant) const {
  const Impl& m = *impl_;
  if (variant < 0 || variant >= static_cast<int>(m.variants.size()))
    throw std::invalid_argument(m.path + ": no variant " + std::to_string(variant));
  return m.done_flags & TextureFlag(variant);
}

bool RunFile::HasTexture() const {
  for (int v = 0; v < static_cast<int>(impl_->variants.size()); ++v)
    if (!HasTexture(v)) return false;
  return true;
}

TextureMap RunFile::ReadTexture(int variant) const {
  const Impl& m = *impl_;
  const bool has = HasTexture(variant);  // Checks the index.
  TextureMap t;
  t.width = m.info.width;
  t.height = m.info.height;
  t.num_channels = m.C();
  const size_t cells = m.P() * m.C();
  t.rho.assign(cells, 1.0);
  t.count.assign(cells, 0);
  if (has) {
    const Impl::Variant& v = m.variants[variant];
    WholeIo(false, v.rho.get(), H5T_NATIVE_DOUBLE, t.rho.data(), m.path, "texture_rho");
    std::vector<int32_t> count(cells);
    WholeIo(false, v.count.get(), H5T_NATIVE_INT32, count.data(), m.path, "texture_count");
    t.count.assign(count.begin(), count.end());
  }
  t.num_empty = static_cast<int>(std::count(t.count.begin(), t.count.end(), 0));
  return t;
}

std::vector<TextureMap> RunFile::ReadTextures() const {
  std::vector<TextureMap> out;
  for (int v = 0; v < static_cast<int>(impl_->variants.size()); ++v) out.push_back(ReadTexture(v));
  return out;
}

// ---- counters and summary ----

void RunFile::SetCounter(const std::string& name, int64_t value) {
  Impl& m = *impl_;
  m.RequireWritable();
  const auto& names = m.info.counter_names;
  const auto it = std::find(names.begin(), names.end(), name);
  if (it == names.end()) throw std::invalid_argument(m.path + ": unknown counter '" + name + "'");
  m.counters[it - names.begin()] = value;
}

int64_t RunFile::GetCounter(const std::string& name) const {
  const Impl& m = *impl_;
  const auto& names = m.info.counter_names;
  const auto it = std::find(names.begin(), names.end(), name);
  if (it == names.end()) throw std::invalid_argument(m.path + ": unknown counter '" + name + "'");
  return m.counters[it - names.begin()];
}

void RunFile::WriteSummary(const std::vector<VariantSummary>& summary) {
  Impl& m = *impl_;
  m.RequireWritable();
  const int C = m.C();
  if (summary.size() != m.variants.size())
    throw std::invalid_argument(m.path + ": summary needs one entry per variant");
  if (m.done_flags & kDoneSummary) throw std::logic_error(m.path + ": summary already written");
  const size_t sz = H5Tget_size(m.summary_type.get());
  std::vector<unsigned char> buf(summary.size() * sz, 0);
  for (size_t i = 0; i < summary.size(); ++i) {
    const VariantSummary& s = summary[i];
    if (static_cast<int>(s.mean_log_error.size()) != C)
      throw std::invalid_argument(m.path + ": summary needs one mean logE per channel");
    unsigned char* rec = buf.data() + i * sz;
    Put<int64_t>(rec, m.smo.fitted, s.num_fitted);
    Put<int64_t>(rec, m.smo.failed, s.num_failed);
    Put<int64_t>(rec, m.smo.interp, s.num_interpolated);
    Put<int64_t>(rec, m.smo.nosamples, s.num_no_samples);
    Put<double>(rec, m.smo.terms, s.mean_num_terms);
    Put<double>(rec, m.smo.ms, s.ms_per_point);
    for (int ch = 0; ch < C; ++ch) Put<double>(rec, m.smo.loge + 8 * ch, s.mean_log_error[ch]);
  }
  RowsIo(true,
         m.ds_summary.get(),
         m.summary_type.get(),
         0,
         summary.size(),
         buf.data(),
         m.path,
         "summary");
  m.done_flags |= kDoneSummary;
}

bool RunFile::HasSummary() const { return impl_->done_flags & kDoneSummary; }

std::vector<VariantSummary> RunFile::ReadSummary() const {
  const Impl& m = *impl_;
  std::vector<VariantSummary> out;
  if (!HasSummary()) return out;
  const int C = m.C();
  const size_t sz = H5Tget_size(m.summary_type.get());
  std::vector<unsigned char> buf(m.variants.size() * sz, 0);
  RowsIo(false,
         m.ds_summary.get(),
         m.summary_type.get(),
         0,
         m.variants.size(),
         buf.data(),
         m.path,
         "summary");
  for (size_t i = 0; i < m.variants.size(); ++i) {
    const unsigned char* rec = buf.data() + i * sz;
    VariantSummary s;
    s.num_fitted = Get<int64_t>(rec, m.smo.fitted);
    s.num_failed = Get<int64_t>(rec, m.smo.failed);
    s.num_interpolated = Get<int64_t>(rec, m.smo.interp);
    s.num_no_samples = Get<int64_t>(rec, m.smo.nosamples);
    s.mean_num_terms = Get<double>(rec, m.smo.terms);
    s.ms_per_point = Get<double>(rec, m.smo.ms);
    for (int ch = 0; ch < C; ++ch)
      s.mean_log_error.push_back(Get<double>(rec, m.smo.loge + 8 * ch));
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace lucent
