#pragma once
// The messages waiting to be written to one WebSocket, in order, with at
// most one write in flight (a websocket::stream allows no more). The agent
// sessions of the server and the agent's uplink both keep one. Not
// thread-safe: used on its connection's strand or thread.
//
//   queue.Push(m);
//   if (ready && queue.StartWrite()) ws.async_write(buffer(queue.front()), on_write);
//   ... on_write:  queue.Written();  if (queue.StartWrite()) write the next.
//
// The caller decides when a write may start (a connection still being set
// up holds its queue); the queue only keeps the order and the one write.

#include <cstddef>
#include <deque>
#include <utility>

namespace sonomap::net {

template <class Message>
class WriteQueue {
 public:
  void Push(Message message) { queue_.push_back(std::move(message)); }
  // True when a write of front() must start now: something waits and no
  // write is in flight. The caller then writes front() and calls Written()
  // when that write completes.
  bool StartWrite() {
    if (writing_ || queue_.empty()) return false;
    writing_ = true;
    return true;
  }
  // The one in flight is written: it leaves the queue.
  void Written() {
    writing_ = false;
    queue_.pop_front();
  }
  // A write failed: nothing more will be written on this connection, but
  // what it holds stays for whoever asks (the uplink resends from its spool).
  void Abandon() { writing_ = false; }

  Message& front() { return queue_.front(); }
  bool empty() const { return queue_.empty(); }
  size_t size() const { return queue_.size(); }
  bool writing() const { return writing_; }
  // Nothing waits and nothing is in flight.
  bool idle() const { return queue_.empty() && !writing_; }

 private:
  std::deque<Message> queue_;
  bool writing_ = false;
};

}  // namespace sonomap::net
