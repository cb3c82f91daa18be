#pragma once

// Typed reading of the YAML files Lucent takes (sweep.yaml, scenes, fit presets) with the rule of
// Unknown keys are errors (pbrt's ReportUnused). Every error is a ConfigError whose
// message names the file and the key: "configs/fit/fast.yaml: key 'fitting.max_terms': expected
// an integer, got 'three'". yaml-cpp stays behind this header.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "storage/errors.h"

namespace lucent {

// One YAML mapping and the keys read from it so far.
class YamlMap {
 public:
  // Parses a file; throws ConfigError when it cannot be read, is not YAML or not a mapping.
  static YamlMap LoadFile(const std::string& path);
  // Parses text; `where` names it in messages (a file name, or "<string>").
  static YamlMap FromString(const std::string& text, const std::string& where);

  // Whether the key is present (does not count as reading it).
  bool Has(const std::string& key) const;
  // Reads an optional key into *value and returns true, or leaves *value alone and returns false
  // when absent; throws ConfigError when present with the wrong type.
  bool Get(const std::string& key, double* value) const;
  bool Get(const std::string& key, int* value) const;
  bool Get(const std::string& key, uint64_t* value) const;
  bool Get(const std::string& key, bool* value) const;
  bool Get(const std::string& key, std::string* value) const;
  bool Get(const std::string& key, std::vector<double>* value) const;
  bool Get(const std::string& key, std::vector<std::string>* value) const;
  // A nested mapping; false when absent. Its keys are reported as "parent.child".
  bool Get(const std::string& key, YamlMap* value) const;
  // As Get, but an absent key is a ConfigError ("missing required key 'KEY'").
  template <typename T>
  void Require(const std::string& key, T* value) const {
    if (!Get(key, value)) Fail(key, "missing required key");
  }

  // Throws ConfigError naming the first key of this mapping (and of the nested mappings read
  // through Get) that was never read: a misspelt or unknown option.
  void CheckAllUsed() const;

  // "FILE" for the top level; used as the start of messages.
  const std::string& where() const { return where_; }
  // Throws ConfigError "WHERE: key 'PREFIXKEY': WHAT".
  [[noreturn]] void Fail(const std::string& key, const std::string& what) const;

  YamlMap();
  ~YamlMap();
  YamlMap(const YamlMap&);
  YamlMap& operator=(const YamlMap&);

  // The parsed node and its read keys (yaml_config.cc).
  struct Impl;

 private:
  std::shared_ptr<Impl> impl_;
  std::string where_;
  std::string prefix_;
};

}  // namespace lucent
