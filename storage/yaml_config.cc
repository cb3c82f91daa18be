#include "storage/yaml_config.h"

#include <yaml-cpp/yaml.h>

#include <set>
#include <sstream>

namespace lucent {

struct YamlMap::Impl {
  YAML::Node node;
  // Keys read so far; mutable through const Get, which is what reading is.
  std::set<std::string> used;
  // The nested mappings handed out by Get, checked by CheckAllUsed too.
  std::vector<std::pair<std::string, std::shared_ptr<Impl>>> children;
};

namespace {

std::string Scalar(const YAML::Node& node) {
  if (node.IsScalar()) return node.Scalar();
  if (node.IsSequence()) return "a list";
  if (node.IsMap()) return "a mapping";
  return "nothing";
}

YamlMap::Impl* Root(const YAML::Node& node, const std::string& where) {
  if (!node.IsMap()) {
    throw ConfigError(where + ": expected a YAML mapping of keys, got " +
                      (node.IsNull() ? std::string("an empty document") : Scalar(node)));
  }
  auto* impl = new YamlMap::Impl;
  impl->node = node;
  return impl;
}

}  // namespace

YamlMap::YamlMap() : impl_(std::make_shared<Impl>()) {}
YamlMap::~YamlMap() = default;
YamlMap::YamlMap(const YamlMap&) = default;
YamlMap& YamlMap::operator=(const YamlMap&) = default;

YamlMap YamlMap::LoadFile(const std::string& path) {
  YAML::Node node;
  try {
    node = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw ConfigError(path + ": cannot be read");
  } catch (const YAML::Exception& e) {
    throw ConfigError(path + ": not valid YAML (line " + std::to_string(e.mark.line + 1) +
                      ": " + e.msg + ")");
  }
  YamlMap map;
  map.impl_.reset(Root(node, path));
  map.where_ = path;
  return map;
}

YamlMap YamlMap::FromString(const std::string& text, const std::string& where) {
  YAML::Node node;
  try {
    node = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(where + ": not valid YAML (line " + std::to_string(e.mark.line + 1) +
                      ": " + e.msg + ")");
  }
  YamlMap map;
  map.impl_.reset(Root(node, where));
  map.where_ = where;
  return map;
}

void YamlMap::Fail(const std::string& key, const std::string& what) const {
  throw ConfigError(where_ + ": key '" + prefix_ + key + "': " + what);
}

bool YamlMap::Has(const std::string& key) const { return bool(impl_->node[key]); }

namespace {

// Looks the key up and marks it read; a null node means absent.
YAML::Node Lookup(YamlMap::Impl* impl, const std::string& key) {
  YAML::Node n = impl->node[key];
  if (n) impl->used.insert(key);
  return n;
}

}  // namespace

bool YamlMap::Get(const std::string& key, double* value) const {
  const YAML::Node n = Lookup(impl_.get(), key);
  if (!n) return false;
  double v = 0.0;
  if (!n.IsScalar() || !YAML::convert<double>::decode(n, v)) {
    Fail(key, "expected a number, got '" + Scalar(n) + "'");
  }
  *value = v;
  return true;
}

bool YamlMap::Get(const std::string& key, int* value) const {
  const YAML::Node n = Lookup(impl_.get(), key);
  if (!n) return false;
  int v = 0;
  if (!n.IsScalar() || !YAML::convert<int>::decode(n, v)) {
    Fail(key, "expected an integer, got '" + Scalar(n) + "'");
  }
  *value = v;
  return true;
}

bool YamlMap::Get(const std::string& key, uint64_t* value) const {
  const YAML::Node n = Lookup(impl_.get(), key);
  if (!n) return false;
  uint64_t v = 0;
  if (!n.IsScalar() || n.Scalar().find('-') != std::string::npos ||
      !YAML::convert<uint64_t>::decode(n, v)) {
    Fail(key, "expected a non-negative integer, got '" + Scalar(n) + "'");
  }
  *value = v;
  return true;
}

bool YamlMap::Get(const std::string& key, bool* value) const {
  const YAML::Node n = Lookup(impl_.get(), key);
  if (!n) return false;
  bool v = false;
  if (!n.IsScalar() || !YAML::convert<bool>::decode(n, v)) {
    Fail(key, "expected true or false, got '" + Scalar(n) + "'");
  }
  *value = v;
  return true;
}

bool YamlMap::Get(const std::string& key, std::string* value) const {
  const YAML::Node n = Lookup(impl_.get(), key);
  if (!n) return false;
  if (!n.IsScalar()) Fail(key, "expected a string, got " + Scalar(n));
  *value = n.Scalar();
  return true;
}

bool YamlMap::Get(const std::string& key, std::vector<double>* value) const {
  const YAML::Node n = Lookup(impl_.get(), key);
  if (!n) return false;
  if (!n.IsSequence()) Fail(key, "expected a list of numbers, got '" + Scalar(n) + "'");
  std::vector<double> out;
  for (const YAML::Node& e : n) {
    double v = 0.0;
    if (!e.IsScalar() || !YAML::convert<double>::decode(e, v)) {
      Fail(key, "expected a list of numbers, got an element '" + Scalar(e) + "'");
    }
    out.push_back(v);
  }
  *value = std::move(out);
  return true;
}

bool YamlMap::Get(const std::string& key, std::vector<std::string>* value) const {
  const YAML::Node n = Lookup(impl_.get(), key);
  if (!n) return false;
  if (!n.IsSequence()) Fail(key, "expected a list, got '" + Scalar(n) + "'");
  std::vector<std::string> out;
  for (const YAML::Node& e : n) {
    if (!e.IsScalar()) Fail(key, "expected a list of strings, got an element " + Scalar(e));
    out.push_back(e.Scalar());
  }
  *value = std::move(out);
  return true;
}

bool YamlMap::Get(const std::string& key, YamlMap* value) const {
  const YAML::Node n = Lookup(impl_.get(), key);
  if (!n) return false;
  if (!n.IsMap()) Fail(key, "expected a mapping of keys, got '" + Scalar(n) + "'");
  YamlMap child;
  child.impl_->node = n;
  child.where_ = where_;
  child.prefix_ = prefix_ + key + ".";
  impl_->children.emplace_back(child.prefix_, child.impl_);
  *value = child;
  return true;
}

namespace {

void CheckUsed(const YamlMap::Impl& impl, const std::string& prefix, const YamlMap& top) {
  for (auto it = impl.node.begin(); it != impl.node.end(); ++it) {
    const std::string key = it->first.as<std::string>();
    if (!impl.used.count(key)) {
      throw ConfigError(top.where() + ": key '" + prefix + key + "': unknown key");
    }
  }
  for (const auto& [child_prefix, child] : impl.children) CheckUsed(*child, child_prefix, top);
}

}  // namespace

void YamlMap::CheckAllUsed() const { CheckUsed(*impl_, prefix_, *this); }

}  // namespace lucent
