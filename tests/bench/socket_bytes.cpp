// TCP_INFO's byte counters, from the kernel's struct (linux/tcp.h): glibc's
// netinet/tcp.h, which Asio includes, stops before them, and the two headers
// cannot meet in one file.
#include <linux/tcp.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <cstdint>

namespace sonomap::bench {

// Bytes the peer has acknowledged on socket `fd` (what it received), or -1.
int64_t SocketBytesAcked(int fd) {
  tcp_info info{};
  socklen_t size = sizeof info;
  if (getsockopt(fd, IPPROTO_TCP, TCP_INFO, &info, &size) != 0) return -1;
  return static_cast<int64_t>(info.tcpi_bytes_acked);
}

}  // namespace sonomap::bench
