// Internal: asking Linux to back large matrices with transparent huge pages.
//
// First-touch page faults dominate the cost of filling a freshly allocated matrix of tens of
// megabytes (measured on the project's VMs: ~10 us per 4 KiB page, 120 ms to copy a
// 2100 x 2100 matrix). With madvise(MADV_HUGEPAGE) on the buffer before it is touched, the
// kernel faults in 2 MiB pages instead. A hint only: no-op for small buffers, where the kernel
// ignores it, or off Linux. Thread-safe.
#ifndef GPMAP_HUGE_PAGES_H_
#define GPMAP_HUGE_PAGES_H_

#include <cstddef>

#include <Eigen/Core>

namespace gpmap::internal {

void AdviseHugePages(void* data, std::size_t bytes);

// An uninitialised rows x cols matrix advised for huge pages.
inline Eigen::MatrixXd UninitialisedMatrix(Eigen::Index rows, Eigen::Index cols) {
  Eigen::MatrixXd matrix(rows, cols);
  AdviseHugePages(matrix.data(), static_cast<std::size_t>(matrix.size()) * sizeof(double));
  return matrix;
}

}  // namespace gpmap::internal

#endif  // GPMAP_HUGE_PAGES_H_
