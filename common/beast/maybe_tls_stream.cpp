// The one instantiation of TLS and plain TCP reads and writes (see the header).
#include "common/beast/maybe_tls_stream.h"

#include <boost/asio/bind_executor.hpp>
#include <utility>

namespace sonomap::net {

// Bound to the stream's executor: Boost 1.81's any_completion_handler reports
// an any_completion_executor, which the operations below cannot require
// blocking.never of.
void MaybeTlsStream::ReadSome(boost::asio::mutable_buffer buffer, Handler handler) {
  auto bound = boost::asio::bind_executor(get_executor(), std::move(handler));
  if (tls_)
    tls_->async_read_some(buffer, std::move(bound));
  else
    plain_->async_read_some(buffer, std::move(bound));
}

void MaybeTlsStream::WriteSome(const ConstBuffers& buffers, Handler handler) {
  auto bound = boost::asio::bind_executor(get_executor(), std::move(handler));
  if (tls_)
    tls_->async_write_some(buffers, std::move(bound));
  else
    plain_->async_write_some(buffers, std::move(bound));
}

}  // namespace sonomap::net
