// DaemonProcess: a real gpmapd child process for the end-to-end tests — started on
// 127.0.0.1 with port 0 (or a given port, to restart on the same address), its ports read from
// --port-file/--metrics-port-file, its output in a log file; signalled, waited for, and killed
// with SIGKILL when the object goes. Not thread-safe.
#ifndef GPMAP_TESTS_SERVER_DAEMON_PROCESS_H_
#define GPMAP_TESTS_SERVER_DAEMON_PROCESS_H_

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace gpmap::testing {

class DaemonProcess {
 public:
  // `directory` holds the data directory (data/, unless `data_directory` names another), the
  // port files and the log.
  explicit DaemonProcess(std::filesystem::path directory,
                         std::vector<std::string> extra_arguments = {},
                         std::filesystem::path data_directory = {})
      : directory_(std::move(directory)),
        extra_arguments_(std::move(extra_arguments)),
        data_directory_(data_directory.empty() ? directory_ / "data" : std::move(data_directory)) {}
  ~DaemonProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }

  // Starts gpmapd and waits for its port file; false (with the log in *error) on failure.
  // `port` 0 picks a free port; a previous port restarts on the same address.
  bool Start(int port, std::string* error) {
    const std::string port_file = (directory_ / "port").string();
    const std::string metrics_port_file = (directory_ / "metrics_port").string();
    std::filesystem::remove(port_file);
    std::filesystem::remove(metrics_port_file);
    std::vector<std::string> arguments = {GPMAPD_BINARY,
                                          "--listen",
                                          "127.0.0.1:" + std::to_string(port),
                                          "--data-dir",
                                          data_directory_.string(),
                                          "--metrics-listen",
                                          "127.0.0.1:0",
                                          "--port-file",
                                          port_file,
                                          "--metrics-port-file",
                                          metrics_port_file};
    arguments.insert(arguments.end(), extra_arguments_.begin(), extra_arguments_.end());
    pid_ = ::fork();
    if (pid_ == 0) {
      const int log = ::open(log_path().c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      ::dup2(log, STDOUT_FILENO);
      ::dup2(log, STDERR_FILENO);
      std::vector<char*> argv;
      for (std::string& argument : arguments) argv.push_back(argument.data());
      argv.push_back(nullptr);
      ::execv(argv[0], argv.data());
      ::_exit(127);
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        *error = "gpmapd exited at start: " + Log();
        return false;
      }
      std::ifstream in(port_file);
      if (in >> port_ && port_ > 0) {
        std::ifstream metrics(metrics_port_file);
        metrics >> metrics_port_;
        return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    *error = "gpmapd wrote no port file within 60 s: " + Log();
    return false;
  }

  void Signal(int signal) const { ::kill(pid_, signal); }
  // The exit code after waiting up to `seconds`; 128 + signal if killed; -1 on timeout.
  int Wait(double seconds) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1;
  }
  void KillNow() {
    Signal(SIGKILL);
    Wait(30);
  }

  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  // The exit code of a Start() that failed because gpmapd exited (-1 otherwise).
  int exit_code() const { return exit_code_; }
  int metrics_port() const { return metrics_port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  std::string log_path() const { return (directory_ / "gpmapd.log").string(); }
  std::string Log() const {
    std::ifstream in(log_path());
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }

 private:
  std::filesystem::path directory_;
  std::vector<std::string> extra_arguments_;
  std::filesystem::path data_directory_;
  pid_t pid_ = -1;
  int exit_code_ = -1;
  int port_ = 0;
  int metrics_port_ = 0;
};

// The body of GET http://127.0.0.1:port/path (HTTP/1.0), or "" on failure.
inline std::string HttpGet(int port, const std::string& path) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
    ::close(fd);
    return "";
  }
  const std::string request = "GET " + path + " HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
  ::send(fd, request.data(), request.size(), 0);
  std::string response;
  char buffer[4096];
  ssize_t n;
  while ((n = ::recv(fd, buffer, sizeof buffer, 0)) > 0)
    response.append(buffer, static_cast<size_t>(n));
  ::close(fd);
  const size_t body = response.find("\r\n\r\n");
  return body == std::string::npos ? "" : response.substr(body + 4);
}

}  // namespace gpmap::testing

#endif  // GPMAP_TESTS_SERVER_DAEMON_PROCESS_H_
