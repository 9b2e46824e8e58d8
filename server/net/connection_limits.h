#pragma once
// Caps on open connections, in total and per client address, so that no
// client (authenticated or not) can hold the server's memory or descriptors
// with idle sockets. A slot is taken at accept and given back when the
// connection's session (HTTP, then possibly agent) ends.

#include <atomic>
#include <cstddef>
#include <map>
#include <memory>
#include <mutex>
#include <string>

namespace sonomap::net {

// The bytes of incoming WebSocket messages being assembled, server-wide: a
// connection charges each chunk before it reads it, and a message that
// would pass the budget is refused (overloaded: the agent retries later),
// so that many clients each sending a message near its size limit (a Hello
// with its map may be 64 MiB) cannot together exhaust memory.
class ByteBudget {
 public:
  explicit ByteBudget(size_t bytes) : free_(bytes), total_(bytes) {}
  bool Take(size_t n) {
    size_t free = free_.load();
    do {
      if (free < n) return false;
    } while (!free_.compare_exchange_weak(free, free - n));
    return true;
  }
  void Give(size_t n) { free_ += n; }
  size_t in_use() const { return total_ - free_.load(); }
  size_t total() const { return total_; }

 private:
  std::atomic<size_t> free_;
  const size_t total_;
};

class ConnectionLimits {
 public:
  ConnectionLimits(size_t max_total, size_t max_per_address) : max_total_(max_total), max_per_address_(max_per_address) {}

  // Held by a session; its destruction frees the slot.
  class Slot {
   public:
    ~Slot() { limits_.Release(address_); }
    const std::string& address() const { return address_; }
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;

   private:
    friend class ConnectionLimits;
    Slot(ConnectionLimits& limits, std::string address) : limits_(limits), address_(std::move(address)) {}
    ConnectionLimits& limits_;
    std::string address_;
  };

  // A slot for a new connection from `address`, or null when a cap is reached.
  std::unique_ptr<Slot> Admit(const std::string& address) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (total_ >= max_total_) return nullptr;
    size_t& mine = per_address_[address];
    if (mine >= max_per_address_) return nullptr;
    ++mine;
    ++total_;
    return std::unique_ptr<Slot>(new Slot(*this, address));
  }

  size_t total() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return total_;
  }

 private:
  void Release(const std::string& address) {
    std::lock_guard<std::mutex> lock(mutex_);
    --total_;
    if (--per_address_[address] == 0) per_address_.erase(address);
  }
  const size_t max_total_, max_per_address_;
  mutable std::mutex mutex_;
  size_t total_ = 0;
  std::map<std::string, size_t> per_address_;
};

}  // namespace sonomap::net
