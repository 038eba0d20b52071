#include "gpmap/map/map_config.h"

#include <yaml-cpp/yaml.h>

#include <fstream>
#include <sstream>
#include <string_view>

#include "gpmap/io/yaml_section.h"
#include "map_option_table.h"

namespace gpmap {
namespace {

using map_internal::MapOptionField;
using map_internal::MapOptionFields;
using map_internal::MapOptionSection;
using map_internal::MapOptionSections;

// An enum read by name; the error names the key and lists the choices.
template <class Enum>
absl::Status ReadEnum(YamlSection& section, const std::string& path, const char* key,
                      std::span<const EnumName<Enum>> names, Enum* value) {
  std::string name = EnumNameOf(names, *value);
  GPMAP_RETURN_IF_ERROR(section.Read(key, &name));
  absl::StatusOr<Enum> parsed = ParseEnumName(names, "value", name);
  if (!parsed.ok()) {
    return absl::InvalidArgumentError(path + key + ": " + std::string(parsed.status().message()));
  }
  *value = *parsed;
  return absl::OkStatus();
}

absl::Status ReadField(YamlSection& section, const std::string& path, const MapOptionField& field,
                       OccupancyMapOptions& options) {
  const MapOptionField::Value value = field.member(options);
  if (auto* p = std::get_if<FreeSpaceModel*>(&value)) {
    return ReadEnum<FreeSpaceModel>(section, path, field.key, kFreeSpaceModelNames, *p);
  }
  if (auto* p = std::get_if<FusionKind*>(&value)) {
    return ReadEnum<FusionKind>(section, path, field.key, kFusionKindNames, *p);
  }
  return std::visit(
      [&](auto* member) -> absl::Status {
        using T = std::remove_pointer_t<decltype(member)>;
        if constexpr (std::is_enum_v<T>) {
          return absl::InternalError("unhandled enum option");
        } else {
          return section.Read(field.key, member);
        }
      },
      value);
}

// One section of map: (`name` "" is map: itself).
absl::Status ReadSection(YamlSection& section, const std::string& path, std::string_view name,
                         OccupancyMapOptions& options) {
  for (const MapOptionField& field : MapOptionFields()) {
    if (name == field.section) GPMAP_RETURN_IF_ERROR(ReadField(section, path, field, options));
  }
  return absl::OkStatus();
}

std::string ValueText(OccupancyMapOptions& options, const MapOptionField& field) {
  const MapOptionField::Value value = field.member(options);
  if (auto* p = std::get_if<double*>(&value)) return ReferenceNumber(**p);
  if (auto* p = std::get_if<int*>(&value)) return std::to_string(**p);
  if (auto* p = std::get_if<std::int64_t*>(&value)) return std::to_string(**p);
  if (auto* p = std::get_if<bool*>(&value)) return **p ? "true" : "false";
  if (auto* p = std::get_if<std::string*>(&value)) return "\"" + **p + "\"";
  if (auto* p = std::get_if<FreeSpaceModel*>(&value)) return FreeSpaceModelName(**p);
  return FusionKindName(*std::get<FusionKind*>(value));
}

std::string Choices(const MapOptionField::Value& value) {
  if (std::holds_alternative<FreeSpaceModel*>(value))
    return EnumChoices<FreeSpaceModel>(kFreeSpaceModelNames);
  if (std::holds_alternative<FusionKind*>(value)) return EnumChoices<FusionKind>(kFusionKindNames);
  return "";
}

}  // namespace

absl::StatusOr<OccupancyMapOptions> ParseMapConfig(std::string_view yaml,
                                                   const OccupancyMapOptions& base) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(yaml));
  } catch (const YAML::Exception& error) {
    return absl::InvalidArgumentError(std::string("malformed YAML: ") + error.what());
  }
  OccupancyMapOptions options = base;
  if (!root || root.IsNull()) return options;
  if (!root.IsMap()) return absl::InvalidArgumentError("config must be a YAML mapping");
  const YAML::Node node = root["map"];
  if (!node) return options;
  if (!node.IsMap()) return absl::InvalidArgumentError("map: must be a mapping");
  YamlSection map(node, "map.");
  for (const MapOptionSection& section : MapOptionSections()) {
    const std::string_view name = section.name;
    if (name.empty()) {
      GPMAP_RETURN_IF_ERROR(ReadSection(map, "map.", name, options));
      continue;
    }
    const YAML::Node child = map.Child(section.name);
    if (!child) continue;
    const std::string path = "map." + std::string(name) + ".";
    if (!child.IsMap()) {
      return absl::InvalidArgumentError(path.substr(0, path.size() - 1) + ": must be a mapping");
    }
    YamlSection reader(child, path);
    GPMAP_RETURN_IF_ERROR(ReadSection(reader, path, name, options));
    GPMAP_RETURN_IF_ERROR(reader.CheckUnknown());
  }
  GPMAP_RETURN_IF_ERROR(map.CheckUnknown());
  if (absl::Status status = options.Validate(); !status.ok()) {
    return absl::InvalidArgumentError("map: " + std::string(status.message()));
  }
  return options;
}

absl::StatusOr<OccupancyMapOptions> LoadMapConfig(const std::string& path,
                                                  const OccupancyMapOptions& base) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError("cannot open config " + path);
  std::ostringstream text;
  text << in.rdbuf();
  absl::StatusOr<OccupancyMapOptions> options = ParseMapConfig(text.str(), base);
  if (!options.ok()) {
    return absl::Status(options.status().code(),
                        path + ": " + std::string(options.status().message()));
  }
  return options;
}

std::string MapConfigReference(const std::string& indent, const OccupancyMapOptions& values) {
  OccupancyMapOptions options = values;
  std::string out;
  for (const MapOptionSection& section : MapOptionSections()) {
    const std::string_view name = section.name;
    std::string prefix = indent;
    if (!name.empty()) {
      AppendReferenceLine(&out, indent + section.name + ":", section.comment);
      prefix += "  ";
    }
    for (const MapOptionField& field : MapOptionFields()) {
      if (name != field.section) continue;
      std::string comment = field.comment;
      if (const std::string choices = Choices(field.member(options)); !choices.empty()) {
        comment += (comment.empty() ? "" : "; ") + ("one of " + choices);
      }
      AppendReferenceLine(&out, prefix + field.key + ": " + ValueText(options, field), comment);
    }
  }
  return out;
}

}  // namespace gpmap
