#pragma once
// Outputs that never destroy an input and never look complete before they
// are: each file or folder is written under a temporary name beside its
// target (same folder, so the final rename is atomic, and the same
// extension, for writers that pick a format by it) and renamed into place
// only when complete. A killed run leaves at most a ".partial-PID-NAME".

#include <string>
#include <utility>
#include <vector>

#include "common/status.h"

namespace sonomap {

// Refuses `target` when it is, or is inside, a path that the command reads
// (`inputs`: files or folders), when it is a device, FIFO or socket (an
// output is renamed into place, which would replace the node), or when it
// is an existing recording folder
// (one with meta.json) and `replace_recording` is false. `what` names the
// flag in the message, e.g. "--out".
Status CheckOutputPath(const std::string& what, const std::string& target, const std::vector<std::string>& inputs,
                       bool replace_recording = false);

// For a file: CheckOutputPath, and its folder exists, it is not a folder
// itself, and (when given) it ends in `extension` (".png").
Status CheckOutputFile(const std::string& what, const std::string& target, const std::vector<std::string>& inputs,
                       const std::string& extension = "");

// Refuses two outputs of one command (or an output and a file it also
// writes, such as the spool) that are one file: the same path once links
// are resolved, or the same device and inode. Pairs of (flag, path); empty
// paths are skipped.
Status CheckDistinctOutputs(const std::vector<std::pair<std::string, std::string>>& outputs);

// One output being written. Owns the partial path until Commit; the
// destructor removes whatever is left there (a file or a folder).
class PendingOutput {
 public:
  explicit PendingOutput(std::string target);
  ~PendingOutput();
  PendingOutput(PendingOutput&& other) noexcept;
  PendingOutput& operator=(PendingOutput&&) = delete;
  PendingOutput(const PendingOutput&) = delete;

  const std::string& path() const { return partial_; }  // write here
  const std::string& target() const { return target_; }
  // Renames path() onto target(); an existing target (file or folder) is
  // replaced, so check it with CheckOutputPath first.
  Status Commit();

 private:
  std::string target_, partial_;
  bool committed_ = false;
};

}  // namespace sonomap
