#include "server/server_settings.h"

namespace sonomap::server {

std::vector<Setting> ServerSettingsTable(ServerSettings& s) {
  auto& o = s.options;
  return {
      TextSetting("db", "PATH", "SQLite database file (created and migrated as needed)", &s.db),
      TextSetting("listen", "HOST:PORT", "address to listen on (port 0 picks a free port)", &s.listen),
      OptionalTextSetting("auth", "FILE", "token file: `TOKEN ROLE [ROBOT] [sites=NAME,...]` lines; required unless listening on loopback",
                          &s.auth, "none (loopback only)"),
      OptionalTextSetting("tls-cert", "FILE", "serve TLS only (https://, wss://) with this PEM certificate chain, the leaf first",
                          &s.tls_cert, "none (plain TCP)"),
      OptionalTextSetting("tls-key", "FILE", "the PEM private key of --tls-cert", &s.tls_key),
      SwitchSetting("insecure", "allow --auth without TLS on a non-loopback address (when a proxy in front terminates TLS)",
                    &s.insecure),
      OptionalTextSetting("web", "DIR", "serve the files of DIR (the browser viewer) at /; default: the built viewer beside the binary (../web)",
                          &s.web, "the built viewer beside the binary"),
      CommandSetting("config", "FILE", "settings as `name: value` lines, the same names as these options (also $SONOMAP_CONFIG); "
                                       "SONOMAP_<NAME> variables override it, flags override both"),
      IntegerSetting("threads", "N", "I/O threads", &o.threads, 1, 256),
      ChoiceSetting("synchronous", "SQLite durability: normal (survives crashes) or full (survives power loss)", &s.synchronous,
                    {"normal", "full"}),
      IntegerSetting("max-connections", "N", "open connections in all; more are closed at accept", &o.max_connections, 1, 1000000),
      IntegerSetting("max-connections-per-address", "N", "open connections from one client address",
                     &o.max_connections_per_address, 1, 1000000),
      IntegerSetting("hello-timeout", "S", "seconds an agent connection may take to send its Hello", &o.hello_timeout_s, 1, 3600),
      IntegerSetting("message-timeout", "S",
                     "seconds an agent may take over one message once its first byte has arrived (a trickled message holds a "
                     "connection and memory)",
                     &o.message_timeout_s, 1, 3600),
      IntegerSetting("http-timeout", "S",
                     "seconds a client may take to send a request's headers and body, or stay idle between requests (also the "
                     "TLS handshake's bound)",
                     &o.timeout_s, 1, 3600),
      IntegerSetting("message-memory", "N",
                     "bytes of agent messages being received at once, all connections together; a message that would pass it "
                     "is refused (retried); at least the largest Hello (map) expected",
                     &o.message_memory, 1 << 20, 1LL << 40),
      IntegerSetting("max-map-cells", "N",
                     "the largest prior map a new site may bring, in cells (layers, renders and the viewer's snapshot grow "
                     "with it); 4194304 is a 100 m square at 5 cm",
                     &s.max_map_cells, 1, 1LL << 28),
      TextSetting("frames-retention", "DURATION",
                  "keep a closed session's frames in the database this long after it was last heard from (30d, 12h, 90m, 45s; "
                  "0 = forever), then archive them to a frames file in --archive-dir and delete them; the maps, sessions and "
                  "sources stay, and a rebuild reads the archives",
                  &s.frames_retention),
      OptionalTextSetting("frames-retention-sites", "SITE=DURATION,...", "per-site retentions, overriding --frames-retention",
                          &s.frames_retention_sites, "none"),
      OptionalTextSetting("archive-dir", "DIR", "where archived sessions go, as SITE/session-ID.frames", &s.archive_dir,
                          "the database's path with .archive appended"),
      NumberSetting("retention-check", "S", "seconds between the retention's passes", &s.retention_check_s, 1, 86400),
      OptionalTextSetting("shard-name", "NAME", "this server's name as one of several shards behind a proxy (deploy/shards/): "
                                                "its sites are listed with it, and a viewer's sign-in is signed with a key "
                                                "from the token file, so that it holds on every shard of the same file",
                          &s.shard_name, "none (not sharded)"),
      OptionalTextSetting("shard-peers", "NAME=http://HOST:PORT,...",
                          "the other shards: GET /api/v1/sites lists their sites too, GET /api/v1/shards their health "
                          "(asked every 2 s with $SONOMAP_PEER_TOKEN, a viewer token they accept); needs --shard-name",
                          &s.shard_peers, "none"),
      NumberSetting("session-idle-timeout", "S",
                    "close a session as abandoned after S seconds without a connection (a resume reopens it); 0 = never",
                    &o.session_idle_timeout_s, 0, 1e8),
      NumberSetting("viewer-slow-timeout", "S", "close a viewer as too slow when one write to it takes over S seconds",
                    &o.viewer_slow_timeout_s, 0.1, 3600),
      IntegerSetting("viewer-queue-bytes", "N", "close a viewer as too slow when this much waits for it (layer deltas merged first)",
                     &o.viewer_queue_bytes, 65536, 1LL << 32),
      ChoiceSetting("log-format", "text (one line per event, for people) or json (one object per line, for collectors)",
                    &s.log_format, {"text", "json"}),
      ChoiceSetting("log-level", "events below it are not logged", &s.log_level, {"error", "warn", "info", "debug"}),
      CommandSetting("help", "", "print this help and exit"),
      CommandSetting("settings-table", "", "print the settings as server/README.md's Markdown table and exit"),
      CommandSetting("version", "", "print the version and exit"),
  };
}

}  // namespace sonomap::server
