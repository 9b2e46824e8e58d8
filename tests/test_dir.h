#pragma once
// A fresh, empty folder for the running test, unique per process and test:
// <tmp>/sonomap_<prefix>_<pid>_<test name>. Whatever an earlier run left
// there is removed first.

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace sonomap::testing {

inline std::filesystem::path FreshTestDir(const std::string& prefix) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("sonomap_" + prefix + "_" + std::to_string(::getpid()) + "_" +
                    ::testing::UnitTest::GetInstance()->current_test_info()->name());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace sonomap::testing
