#pragma once
// Where a request for a static file under --web may go: only to a regular
// file inside the web root, after symlinks are resolved. Transport-free, so
// every attack on the path is tested without a network.

#include <string>

namespace sonomap::net {

struct StaticTarget {
  enum class Kind { kFile, kRedirect, kError } kind = Kind::kError;
  std::string path;     // kFile: the file; kRedirect: the Location
  int status = 404;     // kError
  std::string message;  // kError
};

// `web_root` is canonical (no trailing slash). The request target must start
// with '/', contain no '%', '\', NUL or ".." segment; "/" and "dir/" mean
// index.html; a folder named without its trailing slash is redirected to it.
StaticTarget ResolveStaticTarget(const std::string& web_root, const std::string& target);

}  // namespace sonomap::net
