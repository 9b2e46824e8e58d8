#include "server/storage/database_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

namespace sonomap::storage {

DatabaseLock::~DatabaseLock() {
  if (fd_ < 0) return;
  if (held_) ::unlink(path_.c_str());  // while still locked: nobody else holds this inode
  ::close(fd_);
}

Status DatabaseLock::Take(const std::string& db_path) {
  path_ = db_path + ".lock";
  for (int attempt = 0; attempt < 10; ++attempt) {
    fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) return Status::Error("--db: cannot create the lock file " + path_ + ": " + std::strerror(errno));
    if (flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      ::close(fd_);
      fd_ = -1;
      return Status::Error("--db: " + db_path + " is in use by another sonomap-server (it holds " + path_ + ")");
    }
    struct stat locked {}, named {};
    if (fstat(fd_, &locked) == 0 && ::stat(path_.c_str(), &named) == 0 && locked.st_ino == named.st_ino &&
        locked.st_dev == named.st_dev) {
      held_ = true;
      const std::string pid = std::to_string(getpid()) + "\n";
      if (ftruncate(fd_, 0) != 0 || write(fd_, pid.data(), pid.size()) < 0) {
        // the pid is for people only; the lock is what counts
      }
      return OkStatus();
    }
    ::close(fd_);  // removed by its last holder meanwhile: take the new one
    fd_ = -1;
  }
  return Status::Error("--db: cannot take the lock file " + path_ + " (it keeps being replaced)");
}

NewDatabaseCleanup::NewDatabaseCleanup(std::string db_path) : path_(std::move(db_path)) {
  std::error_code ec;
  created_ = !std::filesystem::exists(path_, ec);
}

NewDatabaseCleanup::~NewDatabaseCleanup() {
  if (!created_ || dismissed_) return;
  std::error_code ec;
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path_ + suffix, ec);
}

}  // namespace sonomap::storage
