// Runs a command-line tool for the end-to-end tests of tests/tools/: its exit code and its
// stdout and stderr together. Not thread-safe (popen).
#ifndef GPMAP_TESTS_TOOLS_RUN_TOOL_H_
#define GPMAP_TESTS_TOOLS_RUN_TOOL_H_

#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace gpmap::testing {

struct ToolRun {
  int exit_code;       // -1 if the tool did not exit normally
  std::string output;  // stdout and stderr
};

inline ToolRun RunTool(const std::string& binary, const std::string& arguments) {
  const std::string command = binary + " " + arguments + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  std::string output;
  char buffer[4096];
  while (size_t n = fread(buffer, 1, sizeof buffer, pipe)) output.append(buffer, n);
  const int status = pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, output};
}

}  // namespace gpmap::testing

#endif  // GPMAP_TESTS_TOOLS_RUN_TOOL_H_
