#pragma once
// The live sessions of one kind (agents now, viewers next), as Beast's
// chat-multi shared_state keeps them: sessions join when they start and
// leave in their destructor; sending to many copies the list of weak
// pointers under the lock and sends outside it, to the sessions still alive.
// A message to many is one shared_ptr<const std::string>, never copied.

#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

namespace sonomap::net {

template <typename Session>
class SessionRegistry {
 public:
  void Join(const std::shared_ptr<Session>& session) {
    std::lock_guard<std::mutex> lock(mutex_);
    sessions_[session.get()] = session;
  }
  void Leave(Session* session) {
    std::lock_guard<std::mutex> lock(mutex_);
    sessions_.erase(session);
  }
  // The sessions alive now.
  std::vector<std::shared_ptr<Session>> Live() const {
    std::vector<std::weak_ptr<Session>> weak;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      weak.reserve(sessions_.size());
      for (const auto& [raw, w] : sessions_) weak.push_back(w);
    }
    std::vector<std::shared_ptr<Session>> out;
    for (const auto& w : weak)
      if (auto s = w.lock()) out.push_back(std::move(s));
    return out;
  }
  // Session::Send(shared_ptr<const std::string>) must be safe from any thread.
  void SendToAll(const std::shared_ptr<const std::string>& message) const {
    for (const auto& s : Live()) s->Send(message);
  }
  size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return sessions_.size();
  }

 private:
  mutable std::mutex mutex_;
  std::unordered_map<Session*, std::weak_ptr<Session>> sessions_;
};

}  // namespace sonomap::net
