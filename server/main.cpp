// sonomap-server: ingests the agents' frame streams on /ws/agent, keeps them
// in SQLite, maps them (paper 1's intensity engine, paper 2's ray tracing and
// its baselines) and serves the REST API, /metrics, the browser viewer and
// its live channel /ws/viewer. This file is the wiring: the settings
// (server_settings.h) to the parts, in the order they start and stop.

#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>

#include "common/beast/tls_context.h"
#include "common/cpu_check.h"
#include "common/host_port.h"
#include "common/log.h"
#include "common/map_io.h"
#include "common/names.h"
#include "common/settings.h"
#include "common/version.h"
#include "mapping/engines.h"
#include "server/api/rest.h"
#include "server/ingest/frame_retention.h"
#include "server/net/peer_directory.h"
#include "server/ingest/frame_writer.h"
#include "server/ingest/map_feed.h"
#include "server/ingest/map_feed_metrics.h"
#include "server/storage/session_archive.h"
#include "server/live/viewer_hub.h"
#include "server/net/server.h"
#include "server/server_settings.h"
#include "server/storage/database_lock.h"

namespace {

int Fail(const std::string& message, int code = 1) {
  std::fprintf(stderr, "sonomap-server: %s\n", message.c_str());
  return code;
}

}  // namespace

int main(int argc, char** argv) {
  if (const std::string cpu = sonomap::CpuMismatch(); !cpu.empty()) return Fail(cpu);
  sonomap::SilenceOpenCvLogging();
  sonomap::server::ServerSettings settings;
  const auto table = sonomap::server::ServerSettingsTable(settings);
  auto loaded = sonomap::LoadSettings(table, argc, argv, sonomap::server::kEnvPrefix);
  if (!loaded.ok()) return Fail(loaded.message(), 2);
  if (loaded->Command("help")) {
    std::printf(
        "usage: sonomap-server [options]\n\n"
        "Ingests the frame streams of a fleet of robots, keeps persistent sound maps in\n"
        "SQLite and serves them over REST and WebSockets.\n\noptions:\n%s",
        sonomap::SettingsHelp(table).c_str());
    return 0;
  }
  if (loaded->Command("settings-table")) {
    std::printf("%s", sonomap::SettingsMarkdown(table, sonomap::server::kEnvPrefix).c_str());
    return 0;
  }
  if (loaded->Command("version")) {
    std::printf("sonomap-server %s\n", sonomap::kVersion);
    return 0;
  }
  if (!loaded->positional.empty()) return Fail("unexpected argument \"" + loaded->positional[0] + "\" (see --help)", 2);
  // Errors found after loading name where the value came from, as loading's do.
  const auto from = [&](const std::string& name) { return loaded->origins.Of(name); };
  auto log_level = sonomap::ParseLogLevel(settings.log_level);
  if (!log_level.ok()) return Fail(from("log-level") + log_level.message(), 2);
  sonomap::ConfigureLog({"sonomap-server", settings.log_format == "json", *log_level});

  sonomap::net::ServerOptions options = settings.options;
  auto listen = sonomap::ParseHostPort(settings.listen, 0);
  if (!listen.ok()) return Fail(from("listen") + "--listen: " + listen.message(), 2);
  options.host = listen->host;
  options.port = listen->port;

  if (const auto& web = settings.web) {
    if (!std::filesystem::is_directory(*web)) return Fail(from("web") + "--web: \"" + *web + "\" is not a directory", 2);
    // Its URL is printed for people to open: without an index.html it would answer 404.
    std::error_code index_ec;
    if (!std::filesystem::is_regular_file(std::filesystem::path(*web) / "index.html", index_ec))
      return Fail(from("web") + "--web: \"" + *web + "\" has no index.html (build the viewer: it lands in build/web)", 2);
    options.web_root = std::filesystem::canonical(*web).string();
  } else {
    // The viewer built with the server (build/web beside build/bin), when there is one.
    std::error_code ec;
    const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    const auto built = exe.parent_path().parent_path() / "web";
    if (!ec && std::filesystem::is_regular_file(built / "index.html", ec)) options.web_root = std::filesystem::canonical(built, ec).string();
  }
  sonomap::net::Auth auth = sonomap::net::Auth::Open();
  if (const auto& path = settings.auth) {
    auto tokens = sonomap::net::Auth::Load(*path);
    if (!tokens.ok()) return Fail(from("auth") + "--auth: " + tokens.message(), 2);
    auth = std::move(tokens).value();
  } else if (!sonomap::net::IsLoopback(options.host)) {
    return Fail("refusing to listen on " + options.host +
                    " without --auth FILE: unauthenticated clients are accepted on loopback only",
                2);
  }

  // Tokens and sign-in cookies cross the network only inside TLS, unless
  // the operator says a proxy in front of the server encrypts them.
  std::unique_ptr<boost::asio::ssl::context> tls;
  const auto& tls_cert = settings.tls_cert;
  const auto& tls_key = settings.tls_key;
  if (tls_cert || tls_key) {
    if (!tls_cert) return Fail(from("tls-key") + "--tls-key needs --tls-cert", 2);
    if (!tls_key) return Fail(from("tls-cert") + "--tls-cert needs --tls-key", 2);
    auto context = sonomap::net::ServerTlsContext(*tls_cert, *tls_key);
    if (!context.ok()) return Fail(from("tls-cert") + context.message(), 2);
    tls = std::move(context).value();
  } else if (auth.enabled() && !sonomap::net::IsLoopback(options.host) && !settings.insecure) {
    return Fail("refusing --auth on " + options.host +
                    " without TLS: tokens and sign-in cookies would cross the network in the clear; give --tls-cert "
                    "and --tls-key, or --insecure when a proxy in front of the server terminates TLS",
                2);
  }

  auto keep_s = sonomap::ingest::ParseRetention(settings.frames_retention);
  if (!keep_s.ok()) return Fail(from("frames-retention") + "--frames-retention: " + keep_s.message(), 2);
  std::map<std::string, double> site_keep_s;
  if (const auto& sites = settings.frames_retention_sites) {
    auto parsed = sonomap::ingest::ParseSiteRetentions(*sites);
    if (!parsed.ok()) return Fail(from("frames-retention-sites") + "--frames-retention-sites: " + parsed.message(), 2);
    site_keep_s = std::move(parsed).value();
  }

  std::vector<sonomap::net::PeerShard> peers;
  if (settings.shard_peers) {
    if (!settings.shard_name) return Fail(from("shard-peers") + "--shard-peers needs --shard-name (this server's own)", 2);
    auto parsed = sonomap::net::ParseShardPeers(*settings.shard_peers);
    if (!parsed.ok()) return Fail(from("shard-peers") + "--shard-peers: " + parsed.message(), 2);
    peers = std::move(parsed).value();
    for (const auto& p : peers)
      if (p.name == *settings.shard_name)
        return Fail(from("shard-peers") + "--shard-peers: \"" + p.name + "\" is this server's --shard-name", 2);
  }
  if (settings.shard_name && !sonomap::IsValidName(*settings.shard_name))
    return Fail(from("shard-name") + "--shard-name: \"" + *settings.shard_name + "\" is not " + sonomap::kNameRule, 2);

  const std::string& db_path = settings.db;
  // SQLite takes "" (and ":memory:") for a database that is gone on exit.
  if (db_path.empty() || db_path == ":memory:" || db_path.rfind("file:", 0) == 0)
    return Fail(from("db") + "--db: expected the path of a database file, got \"" + db_path + "\"", 2);
  // One server per database: a second one would interleave commit ids and
  // race the first one's writer.
  sonomap::storage::DatabaseLock lock;
  if (const sonomap::Status taken = lock.Take(db_path); !taken.ok()) return Fail(taken.message());
  sonomap::storage::NewDatabaseCleanup cleanup(db_path);  // declared before the connections: they close first
  sonomap::storage::DatabaseOptions db_options;
  db_options.synchronous_full = settings.synchronous == "full";
  auto writer_db = sonomap::storage::Database::Open(db_path, db_options);
  if (!writer_db.ok()) return Fail(writer_db.message());
  auto reader_db = sonomap::storage::Database::Open(db_path, db_options);
  if (!reader_db.ok()) return Fail(reader_db.message());
  auto feed_db = sonomap::storage::Database::Open(db_path, db_options);
  if (!feed_db.ok()) return Fail(feed_db.message());
  auto viewer_db = sonomap::storage::Database::Open(db_path, db_options);
  if (!viewer_db.ok()) return Fail(viewer_db.message());
  // The mapping feed: committed frames to each site's engines, in commit
  // order, catching up from the stored frames first. The engines arrive with
  // their issues; until then the feed orders session ends and nothing else.
  const std::string archive_dir = settings.archive_dir.value_or(sonomap::storage::DefaultArchiveDir(db_path));
  if (std::error_code ec; std::filesystem::exists(archive_dir, ec) && !std::filesystem::is_directory(archive_dir, ec))
    return Fail(from("archive-dir") + "--archive-dir: \"" + archive_dir + "\" is not a folder");
  sonomap::ingest::MapFeedOptions feed_options;
  feed_options.database_options = db_options;
  feed_options.archive_dir = archive_dir;
  feed_options.factory = [](const sonomap::mapping::SiteContext& site) {
    std::vector<std::string> problems;
    auto engines = sonomap::mapping::MakeEngines(site, &problems);
    for (const auto& p : problems) sonomap::LogWarn("no_map", "site " + site.site + ": no map: " + p);
    return engines;
  };
  auto feed = sonomap::ingest::MapFeed::Start(std::move(feed_db).value(), std::move(feed_options));
  if (!feed.ok()) return Fail("mapping feed: " + feed.message());
  sonomap::ingest::FrameWriter writer(std::move(writer_db).value());
  writer.SetCommitListener([f = feed->get()](int64_t commit) { f->Notify(commit); });
  // The retention: sessions past it to the archive, once their site's
  // engines have stored them.
  sonomap::ingest::FrameRetentionOptions retention_options;
  retention_options.keep_s = *keep_s;
  retention_options.site_keep_s = site_keep_s;
  retention_options.archive_dir = archive_dir;
  retention_options.check_every_s = settings.retention_check_s;
  retention_options.database_options = db_options;
  retention_options.mapped = [f = feed->get()](int64_t site_id, int64_t commit_id) { return f->Stored(site_id, commit_id); };
  auto retention = sonomap::ingest::FrameRetention::Start(db_path, std::move(retention_options));
  if (!retention.ok()) return Fail("frames retention: " + retention.message());
  sonomap::api::Metrics metrics;
  metrics.extra = [f = feed->get(), r = retention->get()] {
    return sonomap::ingest::MapFeedPrometheus(f->stats(), f->site_stats()) + sonomap::ingest::FrameRetentionPrometheus(r->stats());
  };
  sonomap::api::RestApi rest(std::move(reader_db).value(), metrics);
  rest.SetStorageCheck([&writer] { return writer.last_failure(); });
  rest.SetArchiveDir(archive_dir);
  sonomap::api::MapBackend maps;
  maps.sources = [f = feed->get()](int64_t site_id, const std::string& engine) { return f->Sources(site_id, engine); };
  maps.query = [f = feed->get()](int64_t site_id, const std::string& engine,
                                 std::function<void(const sonomap::mapping::MappingEngine*)> fn) {
    return f->Query(site_id, engine, std::move(fn), std::chrono::seconds(5));
  };
  maps.rebuild = [f = feed->get()](int64_t site_id, std::optional<std::string> parameters,
                                   std::function<void(double)> progress, std::function<void(const sonomap::Status&)> done) {
    f->Rebuild({site_id, std::move(parameters), std::move(progress), std::move(done)});
  };
  rest.SetMapBackend(std::move(maps));
  // The other shards, watched from here (server/net/peer_directory.h).
  std::unique_ptr<sonomap::net::PeerDirectory> peer_directory;
  if (settings.shard_name) {
    const char* peer_token = std::getenv("SONOMAP_PEER_TOKEN");
    if (!peers.empty()) peer_directory = std::make_unique<sonomap::net::PeerDirectory>(peers, peer_token ? peer_token : "");
    sonomap::api::Shards shards{*settings.shard_name, {}};
    if (peer_directory) shards.peers = [d = peer_directory.get()] { return d->Shards(); };
    rest.SetShards(std::move(shards));
  }

  // The viewer channel's publisher: told of every applied item, it reads the
  // engines between the feed's items on its own thread.
  sonomap::live::ViewerHub viewer_hub(std::move(viewer_db).value(), **feed);
  (*feed)->SetItemListener([&viewer_hub](const sonomap::ingest::MapFeed::AppliedItem& item) { viewer_hub.OnItem(item); });

  sonomap::ingest::IngestService ingest(writer, feed->get());
  ingest.set_max_map_cells(static_cast<uint64_t>(settings.max_map_cells));
  sonomap::net::Server server(options, std::move(auth), rest, metrics, ingest, std::move(tls));
  server.shared().viewer_hub = &viewer_hub;
  // One sign-in for every shard: a browser behind their proxy reaches
  // several (net/auth.h, LoginSessions), all with this token file.
  if (settings.shard_name && server.shared().auth.enabled())
    server.shared().logins.ShareAcrossShards(server.shared().auth.file_key(), &server.shared().auth);
  auto bound = server.Bind();
  if (!bound.ok()) return Fail(bound.message());
  cleanup.Dismiss();
  const bool v6 = options.host.find(':') != std::string::npos;
  const char* scheme = server.shared().tls ? "https" : "http";
  std::printf("listening on %s://%s%s%s:%u\n", scheme, v6 ? "[" : "", options.host.c_str(), v6 ? "]" : "", *bound);
  // The readiness line on stdout stays plain whatever the log format (scripts wait for it); collectors get an event.
  if (settings.log_format == "json")
    sonomap::LogInfo("listening", "listening on " + options.host + ":" + std::to_string(*bound) + (server.shared().auth.enabled() ? ", with --auth" : ""));
  if (!options.web_root.empty())
    std::printf("viewer: %s://%s%s%s:%u/ (from %s)\n", scheme, v6 ? "[" : "", options.host.c_str(), v6 ? "]" : "", *bound,
                options.web_root.c_str());
  std::fflush(stdout);
  server.Run();
  (*retention)->Stop();
  writer.Stop();  // everything queued is committed before the database closes
  (*feed)->Stop();  // and applied by the engines
  (*feed)->SetItemListener(nullptr);
  viewer_hub.Stop();
  sonomap::LogInfo("stopped", "stopped");
  return 0;
}
