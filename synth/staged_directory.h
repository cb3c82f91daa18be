#pragma once

// A sweep directory built in a hidden sibling (".NAME.tmp-PID") and renamed into place, so that
// an interrupted or failed synth leaves nothing (SPEC.md §5): the planar writer
// (synth/sweep_writer.cc) and the mesh writer (synth/mesh_scene.cc) share it.

#include <filesystem>
#include <string>
#include <vector>

namespace lucent {

class StagedDirectory {
 public:
  // Refuses OUT when it exists and is not an empty folder, unless `overwrite` (ConfigError,
  // before any work); a file of that name is refused always.
  static void CheckTarget(const std::string& out_dir, bool overwrite);

  // Creates the hidden sibling of out_dir with the given sub-folders (DataError when it cannot).
  StagedDirectory(const std::string& out_dir, const std::vector<std::string>& subdirs);
  // Removes the hidden tree unless Commit() moved it into place.
  ~StagedDirectory();
  StagedDirectory(const StagedDirectory&) = delete;
  StagedDirectory& operator=(const StagedDirectory&) = delete;

  // Where to write.
  const std::filesystem::path& path() const { return temp_; }

  // Moves the tree into place: an existing OUT is moved aside first and removed only once the
  // new one is there (DataError when a rename fails; OUT is then as it was).
  void Commit();

 private:
  std::string out_dir_;
  std::filesystem::path target_;
  std::filesystem::path parent_;
  std::filesystem::path temp_;
  bool committed_ = false;
};

}  // namespace lucent
