#include "synth/staged_directory.h"

#include <unistd.h>

#include "storage/errors.h"

namespace lucent {

namespace fs = std::filesystem;

namespace {

// The folder `out_dir` names (a trailing slash allowed).
fs::path Target(const std::string& out_dir) {
  const fs::path out = fs::path(out_dir).lexically_normal();
  return out.filename().empty() ? out.parent_path() : out;
}

// ".NAME" + suffix + PID: a hidden sibling of NAME owned by this process.
std::string Hidden(const fs::path& target, const std::string& suffix) {
  // Appended piecewise: g++ 12 warns (-Wrestrict, a false positive) on the one-line sum.
  std::string out = ".";
  out.append(target.filename().string());
  out.append(suffix);
  out.append(std::to_string(getpid()));
  return out;
}

}  // namespace

void StagedDirectory::CheckTarget(const std::string& out_dir, bool overwrite) {
  const fs::path target = Target(out_dir);
  std::error_code ec;
  if (!fs::exists(target, ec)) return;
  const bool empty_dir = fs::is_directory(target, ec) && fs::is_empty(target, ec);
  if (!empty_dir && !overwrite)
    throw ConfigError(out_dir + ": already exists and is not empty (overwrite is off)");
  if (!fs::is_directory(target, ec)) throw ConfigError(out_dir + ": exists and is not a folder");
}

StagedDirectory::StagedDirectory(const std::string& out_dir,
                                 const std::vector<std::string>& subdirs)
    : out_dir_(out_dir), target_(Target(out_dir)) {
  parent_ = target_.has_parent_path() ? target_.parent_path() : fs::path(".");
  std::error_code ec;
  fs::create_directories(parent_, ec);
  if (ec) throw DataError(parent_.string() + ": cannot create (" + ec.message() + ")");
  temp_ = parent_ / Hidden(target_, ".tmp-");
  fs::remove_all(temp_, ec);
  fs::create_directories(temp_, ec);
  for (const std::string& sub : subdirs) fs::create_directories(temp_ / sub, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove_all(temp_, ignored);
    throw DataError(temp_.string() + ": cannot create (" + ec.message() + ")");
  }
}

StagedDirectory::~StagedDirectory() {
  if (committed_) return;
  std::error_code ignored;
  fs::remove_all(temp_, ignored);
}

void StagedDirectory::Commit() {
  std::error_code ec;
  if (fs::exists(target_, ec)) {
    const fs::path old = parent_ / Hidden(target_, ".old-");
    fs::remove_all(old, ec);
    fs::rename(target_, old, ec);
    if (ec) throw DataError(out_dir_ + ": cannot replace (" + ec.message() + ")");
    fs::rename(temp_, target_, ec);
    if (ec) {
      std::error_code ignored;
      fs::rename(old, target_, ignored);
      throw DataError(out_dir_ + ": cannot replace (" + ec.message() + ")");
    }
    fs::remove_all(old, ec);
  } else {
    fs::rename(temp_, target_, ec);
    if (ec) throw DataError(out_dir_ + ": cannot create (" + ec.message() + ")");
  }
  committed_ = true;
}

}  // namespace lucent
