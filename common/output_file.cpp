#include "common/output_file.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

namespace sonomap {
namespace fs = std::filesystem;
namespace {

// Absolute and normalised, with symlinks resolved as far as the path
// exists, and a link to a file not yet there followed to where it points
// (weakly_canonical stops at a dangling link: a link to the spool, given as
// --out, would not be seen as the spool).
fs::path Resolved(const std::string& p) {
  std::error_code ec;
  fs::path path = fs::absolute(p, ec);
  for (int hops = 0; hops < 40 && fs::is_symlink(fs::symlink_status(path, ec)); ++hops) {
    const fs::path target = fs::read_symlink(path, ec);
    if (ec) break;
    path = target.is_absolute() ? target : path.parent_path() / target;
  }
  fs::path r = fs::weakly_canonical(path, ec);
  return ec ? path.lexically_normal() : r;
}

// One file under two names (a hard link, or links resolved to one).
bool SameInode(const std::string& a, const std::string& b) {
  std::error_code ec;
  return fs::exists(a, ec) && fs::exists(b, ec) && fs::equivalent(a, b, ec);
}

bool Within(const fs::path& inner, const fs::path& outer) {
  auto i = inner.begin();
  for (auto o = outer.begin(); o != outer.end(); ++o, ++i) {
    if (o->empty()) continue;  // a trailing separator
    if (i == inner.end() || *i != *o) return false;
  }
  return true;
}

std::string PartialName(const std::string& target, const char* tag) {
  const fs::path t(target);
  return (t.parent_path() / ("." + std::string(tag) + "-" + std::to_string(getpid()) + "-" +
                             t.filename().string())).string();
}

}  // namespace

Status CheckOutputPath(const std::string& what, const std::string& target, const std::vector<std::string>& inputs,
                       bool replace_recording) {
  if (target.empty()) return Status::Error(what + ": expected a path, got \"\"");
  const fs::path out = Resolved(target);
  {
    // An output is renamed into place: onto a device or a FIFO that would
    // replace the node itself (as root, /dev/full became a file).
    std::error_code ec;
    const fs::file_status st = fs::status(target, ec);  // through links
    if (!ec && fs::exists(st) && !fs::is_regular_file(st) && !fs::is_directory(st)) {
      const char* kind = fs::is_character_file(st) ? "character device"
                         : fs::is_block_file(st)   ? "block device"
                         : fs::is_fifo(st)         ? "FIFO"
                         : fs::is_socket(st)       ? "socket"
                                                   : "special file";
      return Status::Error(what + ": " + target + " is a " + kind + "; outputs are written only as regular files");
    }
  }
  for (const std::string& input : inputs) {
    if (input.empty()) continue;
    const fs::path in = Resolved(input);
    std::error_code ec;
    const bool in_is_dir = fs::is_directory(in, ec);
    // A new file inside an input folder is fine; replacing what it holds is not.
    if (out == in || SameInode(target, input) || Within(in, out) || (in_is_dir && Within(out, in) && fs::exists(out, ec)))
      return Status::Error(what + ": " + target + " would overwrite the input " + input);
  }
  std::error_code ec;
  // Every output is first written beside its target: say so now, naming the
  // folder, rather than after the work with the temporary name.
  const fs::path folder = fs::path(target).parent_path().empty() ? fs::path(".") : fs::path(target).parent_path();
  if (fs::is_directory(folder, ec) && access(folder.c_str(), W_OK | X_OK) != 0)
    return Status::Error(what + ": " + target + ": cannot write in the folder " + folder.string() + ": " +
                         std::strerror(errno));
  if (fs::is_directory(out, ec)) {
    if (!fs::exists(out / "meta.json", ec)) {
      if (!fs::is_empty(out, ec))
        return Status::Error(what + ": " + target + " is a folder that is not a recording; choose another path");
    } else if (!replace_recording) {
      return Status::Error(what + ": " + target + " is an existing recording; pass --force to replace it");
    }
  }
  return OkStatus();
}

Status CheckOutputFile(const std::string& what, const std::string& target, const std::vector<std::string>& inputs,
                       const std::string& extension) {
  SONOMAP_RETURN_IF_ERROR(CheckOutputPath(what, target, inputs));
  std::error_code ec;
  const fs::path parent = fs::path(target).parent_path();
  if (!parent.empty() && !fs::is_directory(parent, ec))
    return Status::Error(what + ": " + target + ": the folder " + parent.string() + " does not exist");
  if (fs::is_directory(target, ec)) return Status::Error(what + ": " + target + " is a folder; expected a file name");
  if (!extension.empty() && fs::path(target).extension() != extension)
    return Status::Error(what + ": expected a file name ending in " + extension + ", got " + target);
  return OkStatus();
}

Status CheckDistinctOutputs(const std::vector<std::pair<std::string, std::string>>& outputs) {
  for (size_t i = 0; i < outputs.size(); ++i)
    for (size_t j = 0; j < i; ++j) {
      const auto& [flag_a, a] = outputs[j];
      const auto& [flag_b, b] = outputs[i];
      if (a.empty() || b.empty()) continue;
      if (Resolved(a) == Resolved(b) || SameInode(a, b))
        return Status::Error(flag_b + ": " + b + " is the same file as " + flag_a + " " + a +
                             (flag_a == flag_b ? " (two outputs of one name)" : "") + "; give each output its own path");
    }
  return OkStatus();
}

PendingOutput::PendingOutput(std::string target) : target_(std::move(target)), partial_(PartialName(target_, "partial")) {}

PendingOutput::PendingOutput(PendingOutput&& other) noexcept
    : target_(std::move(other.target_)), partial_(std::move(other.partial_)), committed_(other.committed_) {
  other.committed_ = true;
}

PendingOutput::~PendingOutput() {
  if (committed_) return;
  std::error_code ec;
  fs::remove_all(partial_, ec);
}

Status PendingOutput::Commit() {
  std::error_code ec;
  if (fs::is_directory(target_, ec)) {
    // rename() cannot replace a non-empty folder: move the old one aside first.
    const std::string old = PartialName(target_, "replaced");
    fs::rename(target_, old, ec);
    if (ec) return Status::Error(target_ + ": cannot replace: " + ec.message());
    fs::rename(partial_, target_, ec);
    if (ec) {
      std::error_code undo;
      fs::rename(old, target_, undo);
      return Status::Error(target_ + ": cannot move into place: " + ec.message());
    }
    fs::remove_all(old, ec);
  } else {
    fs::rename(partial_, target_, ec);
    if (ec) return Status::Error(target_ + ": cannot move into place: " + ec.message());
  }
  committed_ = true;
  return OkStatus();
}

}  // namespace sonomap
