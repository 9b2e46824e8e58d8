#pragma once
// A child process for the integration tests: started with execv, its stdout
// and stderr collected, every wait bounded; killed with SIGKILL if a test
// leaves it running.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/select.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <string>
#include <vector>

namespace sonomap::testing {

struct Process {
  pid_t pid = -1;
  int out = -1;      // the read end of the child's stdout+stderr
  std::string text;  // what it printed so far

  static Process Start(const std::vector<std::string>& args) {
    int fds[2];
    EXPECT_EQ(pipe(fds), 0);
    Process p;
    p.pid = fork();
    if (p.pid == 0) {
      dup2(fds[1], 1);
      dup2(fds[1], 2);
      close(fds[0]);
      std::vector<char*> argv;
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(fds[1]);
    p.out = fds[0];
    return p;
  }
  Process() = default;
  Process(Process&& o) noexcept : pid(o.pid), out(o.out), text(std::move(o.text)) { o.pid = o.out = -1; }
  Process& operator=(Process&&) = delete;
  ~Process() {
    if (pid > 0) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
    if (out >= 0) close(out);
  }

  // Reads what the child prints for up to `seconds`.
  void Pump(double seconds) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < deadline) {
      fd_set set;
      FD_ZERO(&set);
      FD_SET(out, &set);
      timeval tv{0, 50000};
      if (select(out + 1, &set, nullptr, nullptr, &tv) > 0) {
        char buf[4096];
        const ssize_t n = read(out, buf, sizeof buf);
        if (n <= 0) return;
        text.append(buf, static_cast<size_t>(n));
      }
    }
  }
  // Reads until `needle` shows up or `seconds` pass.
  bool WaitFor(const std::string& needle, double seconds = 20) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (text.find(needle) == std::string::npos && std::chrono::steady_clock::now() < deadline) Pump(0.05);
    return text.find(needle) != std::string::npos;
  }
  // The exit code (128 + signal when killed), or -1 if it has not exited in time.
  int Wait(double seconds = 60) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (waitpid(pid, &status, WNOHANG) == pid) {
        Pump(0.2);
        pid = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      Pump(0.02);
    }
    return -1;
  }
  void Kill() {
    kill(pid, SIGKILL);
    Wait(10);
  }
};

}  // namespace sonomap::testing
