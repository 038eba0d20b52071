// Kernel expressions: text such as "matern3(ell=1.15,sf2=2.31)+matern3(ell=1.72,sf2=1.44)".
//
//   expression := product ('+' product)*
//   product    := factor ('*' factor)*
//   factor     := name '(' [argument (',' argument)*] ')' | '(' expression ')'
//   argument   := key '=' (number | '[' number (',' number)* ']')
//
// Names: linear, matern1, matern3, matern5, nn, poly, rq, se, sparse. Keys: ell (a number gives
// an isotropic length scale, a list of `dimension` numbers an ARD one), L (a full length scale:
// the lower-triangular factor of M = L L^T, row by row), sf2 (signal variance), alpha (rq),
// degree (poly), sb2 (nn bias variance). Defaults: ell = 1, sf2 = 1, alpha = 1, degree = 2,
// sb2 = 1. Kernel::Describe() writes this syntax, so descriptions parse back.
#ifndef GPMAP_GP_KERNEL_SPEC_H_
#define GPMAP_GP_KERNEL_SPEC_H_

#include <memory>
#include <string_view>

#include "absl/status/statusor.h"
#include "gpmap/gp/kernel.h"

namespace gpmap {

// Errors: kInvalidArgument naming the offending position and what was expected.
absl::StatusOr<std::unique_ptr<Kernel>> ParseKernelSpec(std::string_view text, int dimension);

}  // namespace gpmap

#endif  // GPMAP_GP_KERNEL_SPEC_H_
