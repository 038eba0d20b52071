#include "gpmap/io/yaml_section.h"

#include <sstream>

namespace gpmap {

void AppendReferenceLine(std::string* out, const std::string& text, const std::string& comment) {
  *out += text;
  if (!comment.empty()) {
    *out += std::string(text.size() < 36 ? 36 - text.size() : 1, ' ') + "# " + comment;
  }
  *out += "\n";
}

std::string ReferenceNumber(double value) {
  std::ostringstream text;
  text.precision(12);
  text << value;
  return text.str();
}

}  // namespace gpmap
