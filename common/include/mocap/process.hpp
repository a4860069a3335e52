#pragma once

#include <sys/types.h>
#include <chrono>
#include <optional>
#include <string>
#include <vector>

namespace mocap {

/// A child process whose stdout is a pipe read line by line (the services print a JSON line when
/// ready and one with their counters when they stop). The child gets SIGTERM if this process
/// dies, so nothing is left behind. Not copyable; the destructor kills a child still running.
class ChildProcess {
 public:
  /// Starts argv[0] (a path) with the arguments; stderr is inherited, or appended to the file
  /// `stderr_path` when given. Throws Error.
  explicit ChildProcess(const std::vector<std::string>& argv, const std::string& stderr_path = "");
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  /// The next line of stdout, or nullopt at the timeout or when stdout closed.
  std::optional<std::string> read_line(std::chrono::milliseconds timeout);
  /// Lines read so far are kept here too, in order.
  const std::vector<std::string>& lines() const { return lines_; }

  void signal(int sig);
  /// Waits for the exit; returns the exit status (128 + signal when killed), or nullopt at the
  /// timeout. Reads and keeps the remaining stdout meanwhile.
  std::optional<int> wait(std::chrono::milliseconds timeout);
  /// SIGTERM, then SIGKILL after `grace`; returns the exit status.
  int stop(std::chrono::milliseconds grace = std::chrono::milliseconds(3000));
  bool running() const { return !status_; }
  /// CPU time (user + system) the child used, known once it has exited; 0 before.
  double cpu_seconds() const { return cpu_seconds_; }
  /// CPU time used so far by the running child (from /proc; 0 when it cannot be read).
  double cpu_seconds_now() const;
  /// Resident memory of the running child, kB (from /proc; 0 when it cannot be read).
  long rss_kb() const;
  pid_t pid() const { return pid_; }
  int stdout_fd() const { return out_fd_; }

 private:
  bool pump(std::chrono::milliseconds timeout);  ///< reads what stdout has; false at EOF
  pid_t pid_ = -1;
  int out_fd_ = -1;
  std::string buffer_;
  std::vector<std::string> lines_;
  std::size_t next_line_ = 0;
  std::optional<int> status_;
  double cpu_seconds_ = 0;
};

/// CPU time (user + system) this process has used so far, as ChildProcess counts a child's.
double self_cpu_seconds();

/// The directory of the running executable (to find the sibling service binaries).
std::string executable_dir();

}  // namespace mocap
