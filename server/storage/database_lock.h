#pragma once
// The database file's guards for a server's life: one server per database
// (DatabaseLock), and a database a refused start created is removed again
// (NewDatabaseCleanup).

#include <string>

#include "common/status.h"

namespace sonomap::storage {

// One server per database: PATH.lock, held with flock for the process's
// life and removed when it ends, however it ends but a kill (a stale file
// is harmless: the lock dies with its process). The file is re-checked
// after locking, so that a server that locked a file another just removed
// does not believe it holds the lock.
class DatabaseLock {
 public:
  DatabaseLock() = default;
  DatabaseLock(const DatabaseLock&) = delete;
  DatabaseLock& operator=(const DatabaseLock&) = delete;
  ~DatabaseLock();
  // The error names --db and the holder's lock file.
  Status Take(const std::string& db_path);

 private:
  std::string path_;
  int fd_ = -1;
  bool held_ = false;
};

// A database file this start created is removed again when the server does
// not come up (a taken port, a bad certificate): a refused start leaves
// nothing behind. Dismissed once the server listens.
class NewDatabaseCleanup {
 public:
  explicit NewDatabaseCleanup(std::string db_path);
  NewDatabaseCleanup(const NewDatabaseCleanup&) = delete;
  NewDatabaseCleanup& operator=(const NewDatabaseCleanup&) = delete;
  ~NewDatabaseCleanup();
  void Dismiss() { dismissed_ = true; }

 private:
  std::string path_;
  bool created_ = false, dismissed_ = false;
};

}  // namespace sonomap::storage
