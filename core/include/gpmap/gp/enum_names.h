// The one way an enum's values get names: a table of {value, name} pairs per enum, from which
// its Name() and its Parse() (a StatusOr whose error lists the choices) are made. Every enum a
// config file, a flag or the wire names uses this, so the names are written once.
//
// Thread-safety: pure functions of constant tables.
#ifndef GPMAP_GP_ENUM_NAMES_H_
#define GPMAP_GP_ENUM_NAMES_H_

#include <span>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace gpmap {

template <class Enum>
struct EnumName {
  Enum value;
  const char* name;
};

// "a, b, c": the names in table order.
template <class Enum>
std::string EnumChoices(std::span<const EnumName<Enum>> names) {
  std::string choices;
  for (const EnumName<Enum>& entry : names) {
    if (!choices.empty()) choices += ", ";
    choices += entry.name;
  }
  return choices;
}

// The name of `value`, or "?" for a value outside the table.
template <class Enum>
const char* EnumNameOf(std::span<const EnumName<Enum>> names, Enum value) {
  for (const EnumName<Enum>& entry : names) {
    if (entry.value == value) return entry.name;
  }
  return "?";
}

// Errors: kInvalidArgument "unknown <what> '<text>' (choices: a, b, c)".
template <class Enum>
absl::StatusOr<Enum> ParseEnumName(std::span<const EnumName<Enum>> names, std::string_view what,
                                   std::string_view text) {
  for (const EnumName<Enum>& entry : names) {
    if (text == entry.name) return entry.value;
  }
  return absl::InvalidArgumentError("unknown " + std::string(what) + " '" + std::string(text) +
                                    "' (choices: " + EnumChoices(names) + ")");
}

}  // namespace gpmap

#endif  // GPMAP_GP_ENUM_NAMES_H_
