#include "mocap/process.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstring>

#include "mocap/error.hpp"

namespace mocap {

namespace {

int decode_status(int raw) {
  if (WIFEXITED(raw)) return WEXITSTATUS(raw);
  if (WIFSIGNALED(raw)) return 128 + WTERMSIG(raw);
  return -1;
}

/// User plus system time of a getrusage()/wait4() reading, in seconds.
double cpu_seconds_of(const rusage& usage) {
  return double(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
         double(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec) * 1e-6;
}

}  // namespace

double self_cpu_seconds() {
  rusage self{};
  ::getrusage(RUSAGE_SELF, &self);
  return cpu_seconds_of(self);
}

ChildProcess::ChildProcess(const std::vector<std::string>& argv, const std::string& stderr_path) {
  if (argv.empty()) throw Error("no program to start");
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) throw Error("pipe: " + std::string(std::strerror(errno)));
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  int err_fd = -1;
  if (!stderr_path.empty()) {
    err_fd = ::open(stderr_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (err_fd < 0) {
      ::close(fds[0]);
      ::close(fds[1]);
      throw Error(stderr_path + ": " + std::strerror(errno));
    }
  }
  const pid_t parent = ::getpid();
  pid_ = ::fork();
  if (pid_ < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    if (err_fd >= 0) ::close(err_fd);
    throw Error("fork: " + std::string(std::strerror(errno)));
  }
  if (pid_ == 0) {
    // Child: die with the parent; stdout to the pipe.
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (::getppid() != parent) ::_exit(127);
    ::dup2(fds[1], STDOUT_FILENO);
    if (err_fd >= 0) ::dup2(err_fd, STDERR_FILENO);
    ::execv(args[0], args.data());
    const char msg[] = "exec failed\n";
    [[maybe_unused]] auto n = ::write(STDERR_FILENO, msg, sizeof msg - 1);
    ::_exit(127);
  }
  ::close(fds[1]);
  if (err_fd >= 0) ::close(err_fd);
  out_fd_ = fds[0];
}

ChildProcess::~ChildProcess() {
  if (running()) stop(std::chrono::milliseconds(1000));
  if (out_fd_ >= 0) ::close(out_fd_);
}

bool ChildProcess::pump(std::chrono::milliseconds timeout) {
  if (out_fd_ < 0) return false;
  pollfd p{out_fd_, POLLIN, 0};
  const int rc = ::poll(&p, 1, static_cast<int>(timeout.count()));
  if (rc <= 0) return true;
  char buf[65536];
  const ssize_t n = ::read(out_fd_, buf, sizeof buf);
  if (n <= 0) {
    if (n < 0 && errno == EINTR) return true;
    ::close(out_fd_);
    out_fd_ = -1;
    if (!buffer_.empty()) lines_.push_back(std::move(buffer_));
    buffer_.clear();
    return false;
  }
  buffer_.append(buf, static_cast<std::size_t>(n));
  std::size_t start = 0;
  for (std::size_t nl; (nl = buffer_.find('\n', start)) != std::string::npos; start = nl + 1) {
    lines_.push_back(buffer_.substr(start, nl - start));
  }
  buffer_.erase(0, start);
  return true;
}

std::optional<std::string> ChildProcess::read_line(std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (next_line_ >= lines_.size()) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        end - std::chrono::steady_clock::now());
    if (left.count() <= 0 || out_fd_ < 0) break;
    if (!pump(left)) break;
  }
  if (next_line_ < lines_.size()) return lines_[next_line_++];
  return std::nullopt;
}

void ChildProcess::signal(int sig) {
  if (running()) ::kill(pid_, sig);
}

std::optional<int> ChildProcess::wait(std::chrono::milliseconds timeout) {
  if (status_) return status_;
  const auto end = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    int raw = 0;
    rusage usage{};
    const pid_t r = ::wait4(pid_, &raw, WNOHANG, &usage);
    if (r == pid_) {
      status_ = decode_status(raw);
      cpu_seconds_ = cpu_seconds_of(usage);
      while (pump(std::chrono::milliseconds(0)) && out_fd_ >= 0) {
        pollfd p{out_fd_, POLLIN, 0};
        if (::poll(&p, 1, 0) <= 0) break;
      }
      return status_;
    }
    if (r < 0 && errno != EINTR) {
      status_ = -1;
      return status_;
    }
    if (std::chrono::steady_clock::now() >= end) return std::nullopt;
    // Read stdout while waiting, so a child blocked on a full pipe can finish.
    if (out_fd_ >= 0) {
      pump(std::chrono::milliseconds(10));
    } else {
      ::usleep(10000);
    }
  }
}

int ChildProcess::stop(std::chrono::milliseconds grace) {
  if (!running()) return *status_;
  signal(SIGTERM);
  if (auto s = wait(grace)) return *s;
  signal(SIGKILL);
  return wait(std::chrono::milliseconds(5000)).value_or(-1);
}

double ChildProcess::cpu_seconds_now() const {
  if (!running()) return cpu_seconds_;
  std::FILE* f = std::fopen(("/proc/" + std::to_string(pid_) + "/stat").c_str(), "r");
  if (!f) return 0;
  char buf[4096];
  const std::size_t n = std::fread(buf, 1, sizeof buf - 1, f);
  std::fclose(f);
  buf[n] = 0;
  // Fields after the command name (which may hold spaces) start after the last ')'.
  const char* p = std::strrchr(buf, ')');
  if (!p) return 0;
  unsigned long utime = 0, stime = 0;
  // state ppid pgrp session tty tpgid flags minflt cminflt majflt cmajflt utime stime
  if (std::sscanf(p + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %lu %lu", &utime, &stime) !=
      2) {
    return 0;
  }
  return double(utime + stime) / double(::sysconf(_SC_CLK_TCK));
}

long ChildProcess::rss_kb() const {
  if (!running()) return 0;
  std::FILE* f = std::fopen(("/proc/" + std::to_string(pid_) + "/statm").c_str(), "r");
  if (!f) return 0;
  long size = 0, resident = 0;
  const int n = std::fscanf(f, "%ld %ld", &size, &resident);
  std::fclose(f);
  return n == 2 ? resident * (::sysconf(_SC_PAGESIZE) / 1024) : 0;
}

std::string executable_dir() {
  char buf[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return ".";
  std::string path(buf, static_cast<std::size_t>(n));
  const auto slash = path.rfind('/');
  return slash == std::string::npos ? "." : path.substr(0, slash);
}

}  // namespace mocap
