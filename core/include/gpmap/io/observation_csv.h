// Reading observations from CSV text, the format of the gpmap-gp command-line tool:
//
//   point,x[,y[,z]][,target]
//   segment,x0[,y0[,z0]],x1[,y1[,z1]][,target]
//
// with the target present in training files and absent in query files. The dimension is taken
// from the first row unless given; every later row must agree. Blank lines and lines starting
// with '#' are skipped. Errors are kInvalidArgument (kNotFound for a missing file) with
// "FILE:LINE: what is wrong" messages. Stateless; thread-safe.
#ifndef GPMAP_IO_OBSERVATION_CSV_H_
#define GPMAP_IO_OBSERVATION_CSV_H_

#include <istream>
#include <string>

#include "absl/status/statusor.h"
#include "gpmap/gp/observation.h"

namespace gpmap {

// `dimension` 0 infers it from the first row.
absl::StatusOr<Observations> ReadObservationsCsv(std::istream& input, const std::string& name,
                                                 bool with_targets, int dimension = 0);
absl::StatusOr<Observations> ReadObservationsCsvFile(const std::string& path, bool with_targets,
                                                     int dimension = 0);

}  // namespace gpmap

#endif  // GPMAP_IO_OBSERVATION_CSV_H_
