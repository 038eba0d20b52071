// TemporaryDirectory: a fresh directory for one test under the system's temporary folder,
// named after the process and the running test so parallel ctest runs never share one, and
// removed with everything in it when the object goes. Not thread-safe; one per test.
#ifndef GPMAP_TESTS_TEMPORARY_DIRECTORY_H_
#define GPMAP_TESTS_TEMPORARY_DIRECTORY_H_

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace gpmap::testing {

class TemporaryDirectory {
 public:
  explicit TemporaryDirectory(const std::string& prefix)
      : path_(std::filesystem::temp_directory_path() /
              (prefix + "_" + std::to_string(::getpid()) + "_" +
               ::testing::UnitTest::GetInstance()->current_test_info()->name())) {
    std::filesystem::create_directories(path_);
  }
  ~TemporaryDirectory() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  TemporaryDirectory(const TemporaryDirectory&) = delete;
  TemporaryDirectory& operator=(const TemporaryDirectory&) = delete;

  const std::filesystem::path& path() const { return path_; }
  // The path of `name` inside the directory.
  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace gpmap::testing

#endif  // GPMAP_TESTS_TEMPORARY_DIRECTORY_H_
