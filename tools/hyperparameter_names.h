// ReadableHyperparameterName: the name a person reads for one of the map's GP
// hyperparameters. The wire and the optimiser carry them in log space, some named so
// ("log_noise_variance"); the tools show exp() of the value under the name without "log_".
// Stateless; thread-safe.
#ifndef GPMAP_TOOLS_HYPERPARAMETER_NAMES_H_
#define GPMAP_TOOLS_HYPERPARAMETER_NAMES_H_

#include <string>

namespace gpmap::tools {

inline std::string ReadableHyperparameterName(const std::string& wire_name) {
  return wire_name.rfind("log_", 0) == 0 ? wire_name.substr(4) : wire_name;
}

}  // namespace gpmap::tools

#endif  // GPMAP_TOOLS_HYPERPARAMETER_NAMES_H_
