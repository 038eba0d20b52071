// YamlSection: reads the keys of one YAML mapping into typed values, remembering which keys
// were read, so that CheckUnknown() can refuse typos with their line number. Used by the
// config parsers (map_config.h, gpmapd's daemon config). Not thread-safe; cheap to create.
#ifndef GPMAP_IO_YAML_SECTION_H_
#define GPMAP_IO_YAML_SECTION_H_

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>
#include <type_traits>

#include "absl/status/status.h"

namespace gpmap {

class YamlSection {
 public:
  YamlSection(const YAML::Node& node, std::string path) : node_(node), path_(std::move(path)) {}

  template <class T>
  absl::Status Read(const char* key, T* value) {
    used_.insert(key);
    const YAML::Node child = node_[key];
    if (!child) return absl::OkStatus();
    try {
      *value = child.as<T>();
    } catch (const YAML::Exception&) {
      return absl::InvalidArgumentError(path_ + key + ": expected " + TypeName<T>() + " at line " +
                                        std::to_string(child.Mark().line + 1));
    }
    return absl::OkStatus();
  }

  YAML::Node Child(const char* key) {
    used_.insert(key);
    return node_[key];
  }

  absl::Status CheckUnknown() const {
    for (const auto& entry : node_) {
      if (!entry.first.IsScalar()) {
        return absl::InvalidArgumentError(
            "a key of " + (path_.empty() ? std::string("the config") : path_) +
            " is not a plain name at line " + std::to_string(entry.first.Mark().line + 1));
      }
      const std::string key = entry.first.Scalar();
      if (!used_.count(key)) {
        return absl::InvalidArgumentError("unknown key " + path_ + key + " at line " +
                                          std::to_string(entry.first.Mark().line + 1));
      }
    }
    return absl::OkStatus();
  }

 private:
  template <class T>
  static const char* TypeName() {
    if constexpr (std::is_same_v<T, std::string>)
      return "a string";
    else if constexpr (std::is_integral_v<T>)
      return "an integer";
    else
      return "a number";
  }

  YAML::Node node_;
  std::string path_;
  std::set<std::string> used_;
};

// For annotated reference configs: appends "text" and, if any, "# comment" aligned at one
// column, then a newline.
void AppendReferenceLine(std::string* out, const std::string& text,
                         const std::string& comment = "");
// A number as a config shows it: the shortest text that reads back to it (up to 12 digits).
std::string ReferenceNumber(double value);

// Returns the status of `expr` from the enclosing function if it is not OK.
#define GPMAP_RETURN_IF_ERROR(expr)                                   \
  do {                                                                \
    if (absl::Status status_ = (expr); !status_.ok()) return status_; \
  } while (false)

}  // namespace gpmap

#endif  // GPMAP_IO_YAML_SECTION_H_
