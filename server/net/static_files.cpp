#include "server/net/static_files.h"

#include <filesystem>
#include <system_error>

namespace sonomap::net {

namespace fs = std::filesystem;

StaticTarget ResolveStaticTarget(const std::string& web_root, const std::string& target) {
  const auto error = [](int status, std::string message) {
    return StaticTarget{StaticTarget::Kind::kError, "", status, std::move(message)};
  };
  const std::string path = target.substr(0, target.find('?'));
  if (path.empty() || path.front() != '/') return error(400, "bad path: expected an absolute path");
  if (path.find_first_of(std::string("%\\\0", 3)) != std::string::npos) return error(400, "bad path");
  for (size_t i = 0; i < path.size();) {  // no ".." segment
    const size_t j = path.find('/', i + 1);
    const std::string segment = path.substr(i + 1, j == std::string::npos ? std::string::npos : j - i - 1);
    if (segment == "..") return error(400, "bad path");
    if (j == std::string::npos) break;
    i = j;
  }
  std::string relative = path;
  if (relative.back() == '/') relative += "index.html";
  std::error_code ec;
  // Symlinks resolved: whatever the path names must still be inside the root.
  const fs::path real = fs::weakly_canonical(fs::path(web_root + relative), ec);
  const std::string real_string = real.string();
  if (ec || !(real_string == web_root || real_string.rfind(web_root + "/", 0) == 0))
    return error(404, "no such file: " + path);
  if (fs::is_directory(real, ec)) {
    // One leading slash: "//assets/" in a Location is another host to a browser.
    const size_t first = path.find_first_not_of('/');
    return {StaticTarget::Kind::kRedirect, "/" + (first == std::string::npos ? "" : path.substr(first)) + "/", 301, ""};
  }
  if (!fs::is_regular_file(real, ec)) return error(404, "no such file: " + path);
  return {StaticTarget::Kind::kFile, real_string, 200, ""};
}

}  // namespace sonomap::net
