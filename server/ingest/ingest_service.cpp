#include "server/ingest/ingest_service.h"

#include "common/log.h"

#include <algorithm>
#include <cstdio>
#include <limits>

#include "common/sha256.h"
#include "common/time.h"

namespace sonomap::ingest {

void IngestService::Open(const v1::Hello& hello, OpenDone done) {
  auto shape = sensor::ValidateHello(hello);
  if (shape.ok() && hello.has_prior_map() &&
      uint64_t{hello.prior_map().width()} * hello.prior_map().height() > max_map_cells_)
    shape = Status::Error("hello.prior_map: " + std::to_string(hello.prior_map().width()) + " x " +
                          std::to_string(hello.prior_map().height()) + " cells; this server takes at most " +
                          std::to_string(max_map_cells_) + " (--max-map-cells)");
  if (!shape.ok()) {
    const SessionError e{v1::Error::CODE_BAD_MESSAGE, shape.message()};
    done(nullptr, &e);
    return;
  }
  // The map's canonical bytes: deterministic serialization of what was parsed.
  std::string map;
  if (hello.has_prior_map()) {
    google::protobuf::io::StringOutputStream raw(&map);
    google::protobuf::io::CodedOutputStream coded(&raw);
    coded.SetSerializationDeterministic(true);
    hello.prior_map().SerializeToCodedStream(&coded);
  }
  v1::Hello stored = hello;
  stored.clear_token();  // never store credentials
  stored.clear_prior_map();  // kept once, with the site
  std::string hello_bytes = stored.SerializeAsString();
  const bool posted = writer_.Post([hello, shape = *shape, map = std::move(map), hello_bytes = std::move(hello_bytes),
                                    done](storage::Repository& repo) mutable {
    const auto fail = [&](v1::Error::Code code, const std::string& message) {
      const SessionError e{code, message};
      done(nullptr, &e);
    };
    // Storage failures: the details to the log, never SQL text to a client.
    const auto internal = [&](const std::string& what, const Status& status) {
      LogError("storage_error", what + ": " + status.message());
      fail(v1::Error::CODE_INTERNAL, "the server's storage failed while " + what + "; retry later");
    };
    const int64_t now = ToUnixNanos(UnixClock::now());
    auto site = repo.FindSite(hello.site());
    if (!site.ok()) return internal("finding the site", site.status());
    if (!*site) {
      if (map.empty())
        return fail(v1::Error::CODE_MAP_MISMATCH, "site \"" + hello.site() + "\" is new to this server: send its prior_map");
      const auto& m = hello.prior_map();
      auto created = repo.FindOrCreateSite({hello.site(), map, m.resolution(), m.origin().x(), m.origin().y(),
                                            static_cast<int64_t>(m.width()), static_cast<int64_t>(m.height())}, now);
      if (!created.ok()) return internal("creating the site", created.status());
      site = std::optional<storage::SiteRecord>(*created);
    } else {
      const std::string sha = map.empty() ? hello.prior_map_sha256() : Sha256Hex(map);
      if (!sha.empty() && sha != (*site)->map_sha256)
        return fail(v1::Error::CODE_MAP_MISMATCH, "site \"" + hello.site() + "\": the prior map differs from the site's (sha256 " +
                                                      sha.substr(0, 12) + "... vs " + (*site)->map_sha256.substr(0, 12) + "...)");
    }
    auto robot = repo.FindOrCreateRobot(hello.robot_id(), now);
    if (!robot.ok()) return internal("finding the robot", robot.status());

    OpenedSession opened;
    opened.shape = shape;
    opened.last_time_unix_ns = std::numeric_limits<int64_t>::min();
    if (hello.resume_session_id() != 0) {
      const int64_t id = static_cast<int64_t>(hello.resume_session_id());
      auto existing = repo.GetSession(id);
      if (!existing.ok()) return internal("finding the session", existing.status());
      if (!*existing) return fail(v1::Error::CODE_UNKNOWN_SESSION, "resume_session_id: no session " + std::to_string(id));
      if ((*existing)->robot != hello.robot_id() || (*existing)->site != hello.site())
        return fail(v1::Error::CODE_UNKNOWN_SESSION, "resume_session_id: session " + std::to_string(id) +
                                                         " belongs to another robot or site");
      // A resume continues the session it opened: its frames are stored and
      // mapped under the first Hello, so the array, processing and lasers
      // must be the same.
      auto first = repo.SessionHello(id);
      if (!first.ok()) return internal("reading the session's Hello", first.status());
      v1::Hello was;
      if (!was.ParseFromString(*first)) return internal("reading the session's Hello", Status::Error("it does not parse"));
      for (const auto& [field, same] :
           {std::pair{"array", was.array().SerializeAsString() == hello.array().SerializeAsString()},
            {"processing", was.processing().SerializeAsString() == hello.processing().SerializeAsString()},
            {"lasers", was.lasers().size() == hello.lasers().size() &&
                           std::equal(was.lasers().begin(), was.lasers().end(), hello.lasers().begin(),
                                      [](const auto& a, const auto& b) { return a.SerializeAsString() == b.SerializeAsString(); })}})
        if (!same)
          return fail(v1::Error::CODE_BAD_MESSAGE, std::string("hello.") + field + ": differs from session " + std::to_string(id) +
                                                       "'s first Hello (a resume continues that session; start a new one)");
      opened.session_id = id;
      if ((*existing)->archived)
        return fail(v1::Error::CODE_UNKNOWN_SESSION, "resume_session_id: session " + std::to_string(id) +
                                                         " was archived (older than its site's retention); start a new session");
      if ((*existing)->status == "abandoned") {
        // The server closed it for silence; the robot is back: reopen it, so
        // that its spooled frames are not lost.
        if (Status s = repo.TouchSession(id, now, /*reopen=*/true); !s.ok()) return internal("reopening the session", s);
        existing = repo.GetSession(id);
        if (!existing.ok() || !*existing) return internal("reading the session", existing.status());
        LogInfo("session_reopened", "session " + std::to_string(id) + " of " + hello.robot_id() + " reopened (it had been abandoned)");
      } else if ((*existing)->status == "open") {
        if (Status s = repo.TouchSession(id, now, /*reopen=*/false); !s.ok()) return internal("resuming the session", s);
      }
      if ((*existing)->status != "open") {
        opened.already_closed = true;
        opened.frame_count = (*existing)->frame_count;
        return done(&opened, nullptr);
      }
      opened.resumed = true;
      opened.last_durable_seq = (*existing)->last_seq;
      if (opened.last_durable_seq > 0) {
        auto last = repo.Frames(id, opened.last_durable_seq - 1, 1);
        if (last.ok() && !last->empty()) opened.last_time_unix_ns = last->front().time_unix_ns;
      }
    } else {
      auto id = repo.CreateSession((*site)->id, *robot, hello.started_at_unix_ns(), hello_bytes, now);
      if (!id.ok()) return internal("creating the session", id.status());
      opened.session_id = *id;
    }
    done(&opened, nullptr);
  });
  if (!posted) {
    const SessionError e{v1::Error::CODE_OVERLOADED, "the server is shutting down"};
    done(nullptr, &e);
  }
}

void IngestService::Close(int64_t session_id, int64_t ended_at_ns, CloseDone done) {
  const bool posted = writer_.Post([this, session_id, ended_at_ns, done](storage::Repository& repo) {
    const auto commit = repo.CloseSession(session_id, ended_at_ns);
    auto session = repo.GetSession(session_id);
    const int64_t frames = session.ok() && *session ? (*session)->frame_count : 0;
    if (!commit.ok() || !feed_) return done(commit.status(), frames);
    // Its own site's maps only: another site's backlog is not this robot's wait.
    const int64_t site_id = session.ok() && *session ? (*session)->site_id : 0;
    feed_->WhenApplied(*commit, site_id, [done, frames] { done(OkStatus(), frames); });
  });
  if (!posted) done(Status::Error("the server is shutting down"), 0);
}

void IngestService::Touch(int64_t session_id) {
  const int64_t now = ToUnixNanos(UnixClock::now());
  // Only an open one: a closed or abandoned session stays as it is.
  writer_.Post([session_id, now](storage::Repository& repo) { (void)repo.TouchSession(session_id, now, /*reopen=*/false); });
}

void IngestService::AbandonIdle(double idle_s, std::vector<int64_t> live, std::function<void(size_t)> done) {
  const int64_t cutoff = ToUnixNanos(UnixClock::now()) - static_cast<int64_t>(idle_s * 1e9);
  writer_.Post([cutoff, live = std::move(live), done = std::move(done)](storage::Repository& repo) {
    auto closed = repo.AbandonIdleSessions(cutoff, live);
    if (!closed.ok()) {
      LogError("storage_error", "closing idle sessions: " + closed.message());
      return;
    }
    for (int64_t id : *closed)
      LogInfo("session_abandoned", "session " + std::to_string(id) + " abandoned (no Hello or frame for the idle timeout)");
    if (done) done(closed->size());
  });
}

}  // namespace sonomap::ingest
