// sonomap-server as a process: real socket, real HTTP, real SQLite file.

#include <gtest/gtest.h>
#include <sqlite3.h>

#include "tests/builders.h"

#include "tests/test_dir.h"
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/json.hpp>
#include <chrono>
#include <cmath>
#include <limits>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <atomic>
#include <thread>

#include "common/beast/web_socket.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "proto/sonomap/v1/viewer.pb.h"
#include "server/storage/repository.h"
#include "server/storage/session_archive.h"
#include "wire/frame_file.h"
#include "tests/integration/process.h"

namespace {

namespace fs = std::filesystem;
namespace beast = boost::beast;
namespace http = beast::http;
namespace json = boost::json;
using tcp = boost::asio::ip::tcp;

using sonomap::testing::Process;

struct Reply {
  int status = 0;
  std::string body;
};

// One request with the given extra headers (a Host here replaces 127.0.0.1).
Reply Request(uint16_t port, http::verb verb, const std::string& target,
              const std::vector<std::pair<http::field, std::string>>& headers) {
  boost::asio::io_context io;
  beast::tcp_stream stream(io);
  stream.expires_after(std::chrono::seconds(10));
  beast::error_code ec;
  stream.socket().connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), port), ec);
  if (ec) return {0, "no connection for " + target + ": " + ec.message()};
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, "127.0.0.1");
  for (const auto& [field, value] : headers) req.set(field, value);
  // Asynchronous, so that the 10 s expiry bounds the exchange too.
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(1ull << 30);  // a session's frames
  http::async_write(stream, req, [&](beast::error_code e, size_t) {
    if ((ec = e)) return;
    http::async_read(stream, buffer, parser, [&](beast::error_code e2, size_t) { ec = e2; });
  });
  io.run();
  if (ec) return {0, "no answer to " + target + ": " + ec.message()};
  const http::response<http::string_body>& res = parser.get();
  stream.socket().shutdown(tcp::socket::shutdown_both, ec);
  return {static_cast<int>(res.result_int()), res.body()};
}

Reply Get(uint16_t port, const std::string& target, const std::string& token = "", http::verb verb = http::verb::get) {
  std::vector<std::pair<http::field, std::string>> headers;
  if (!token.empty()) headers.emplace_back(http::field::authorization, "Bearer " + token);
  return Request(port, verb, target, headers);
}

// /metrics once it holds `line` (a counter the server may bump a moment
// after the client saw its effect), or as it stands after 5 s.
std::string MetricsWhen(uint16_t port, const std::string& line, const std::string& token) {
  std::string metrics;
  for (int attempt = 0; attempt < 250; ++attempt) {
    metrics = Get(port, "/metrics", token).body;
    if (metrics.find(line) != std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return metrics;
}

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::sonomap::testing::FreshTestDir("server");
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& n) const { return (dir_ / n).string(); }
  uint16_t Port(const Process& p) const {
    const auto at = p.text.find("listening on http://127.0.0.1:");
    return static_cast<uint16_t>(std::stoi(p.text.substr(at + 30)));
  }
  fs::path dir_;
};

TEST_F(ServerTest, ServesTheStoredSessionsOverRestAndStopsOnSigterm) {
  {
    auto db = sonomap::storage::Database::Open(Path("s.db"));
    ASSERT_TRUE(db.ok()) << db.message();
    sonomap::storage::Repository repo(**db);
    const auto site = repo.FindOrCreateSite({"lab", "map", 0.05, -1, -2, 10, 20}, 1'700'000'000'000'000'000);
    const auto robot = repo.FindOrCreateRobot("r7", 1);
    const auto session = repo.CreateSession(site->id, *robot, 1'700'000'000'500'000'000, "hello");
    std::vector<sonomap::storage::FrameRow> frames;
    for (int64_t seq = 1; seq <= 12; ++seq) frames.push_back({*session, seq, seq, 0, "f"});
    ASSERT_TRUE(repo.InsertFrames(frames).ok());
  }
  Process server = Process::Start({SONOMAP_SERVER, "--db", Path("s.db"), "--listen", "127.0.0.1:0"});
  ASSERT_TRUE(server.WaitFor("listening on http://127.0.0.1:")) << server.text;
  ASSERT_TRUE(server.WaitFor("\n"));
  const uint16_t port = Port(server);

  Reply r = Get(port, "/api/v1/health");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(json::parse(r.body).at("status"), "ok");
  r = Get(port, "/api/v1/sites");
  ASSERT_EQ(r.status, 200);
  const json::array sites = json::parse(r.body).as_array();
  ASSERT_EQ(sites.size(), 1u);
  EXPECT_EQ(sites[0].at("name"), "lab");
  EXPECT_EQ(sites[0].at("width"), 10);
  r = Get(port, "/api/v1/sites/lab/sessions");
  ASSERT_EQ(r.status, 200) << r.body;
  const json::array sessions = json::parse(r.body).as_array();
  ASSERT_EQ(sessions.size(), 1u);
  EXPECT_EQ(sessions[0].at("robot"), "r7");
  EXPECT_EQ(sessions[0].at("frame_count"), 12);
  EXPECT_EQ(sessions[0].at("status"), "open");
  EXPECT_EQ(sessions[0].at("started_at"), "2023-11-14T22:13:20.500Z");
  EXPECT_TRUE(sessions[0].at("ended_at").is_null());
  const int64_t id = sessions[0].at("id").as_int64();
  r = Get(port, "/api/v1/sessions/" + std::to_string(id));
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(json::parse(r.body).at("last_seq"), 12);
  EXPECT_EQ(Get(port, "/api/v1/sites/nowhere").status, 404);
  EXPECT_EQ(Get(port, "/api/v1/sessions/x1").status, 400);
  EXPECT_EQ(Get(port, "/api/v1/sessions/999").status, 404);
  EXPECT_EQ(Get(port, "/api/v1/../etc/passwd").status, 400);
  EXPECT_EQ(Get(port, "/api/v1/sites", "", http::verb::delete_).status, 405);
  r = Get(port, "/metrics");
  EXPECT_EQ(r.status, 200);
  const auto at = r.body.find("\nsonomap_http_requests_total ");
  ASSERT_NE(at, std::string::npos) << r.body;
  EXPECT_GE(std::stoi(r.body.substr(at + 29)), 10) << r.body;  // the requests above

  kill(server.pid, SIGTERM);
  EXPECT_EQ(server.Wait(), 0) << server.text;
  EXPECT_NE(server.text.find("sonomap-server: stopped"), std::string::npos);
}

TEST_F(ServerTest, ServesStaticFilesAndReadsAConfigFile) {
  fs::create_directories(dir_ / "web" / "js");
  std::ofstream(Path("web/index.html")) << "<h1>viewer</h1>";
  std::ofstream(Path("web/js/app.js")) << "console.log(1)";
  std::ofstream(Path("secret")) << "not for the web";
  std::ofstream(Path("server.conf")) << "# settings\ndb: " << Path("c.db") << "\nlisten: 127.0.0.1:1\nweb: " << Path("web") << "\n";
  // The flag wins over the file's `listen`.
  Process server = Process::Start({SONOMAP_SERVER, "--config", Path("server.conf"), "--listen", "127.0.0.1:0"});
  ASSERT_TRUE(server.WaitFor("listening on http://127.0.0.1:")) << server.text;
  ASSERT_TRUE(server.WaitFor("\n"));
  const uint16_t port = Port(server);
  Reply r = Get(port, "/");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.body, "<h1>viewer</h1>");
  EXPECT_EQ(Get(port, "/js/app.js").body, "console.log(1)");
  EXPECT_EQ(Get(port, "/missing.html").status, 404);
  EXPECT_EQ(Get(port, "/../secret").status, 400);
  EXPECT_EQ(Get(port, "/%2e%2e/secret").status, 400);
  EXPECT_EQ(Get(port, "/api/v1/health").status, 200);  // the API is still the API
  EXPECT_TRUE(fs::exists(Path("c.db")));               // the file's `db`

  std::ofstream(Path("bad.conf")) << "db " << Path("x.db") << "\n";
  Process bad = Process::Start({SONOMAP_SERVER, "--config", Path("bad.conf")});
  EXPECT_EQ(bad.Wait(), 2);
  EXPECT_NE(bad.text.find("bad.conf: line 1: expected `name: value`"), std::string::npos) << bad.text;
  std::ofstream(Path("unknown.conf")) << "colour: red\n";
  Process unknown = Process::Start({SONOMAP_SERVER, "--config", Path("unknown.conf")});
  EXPECT_EQ(unknown.Wait(), 2);
  EXPECT_NE(unknown.text.find("unknown.conf: line 1: unknown setting \"colour\""), std::string::npos) << unknown.text;
}

TEST_F(ServerTest, TokensAreRequiredWithAuth) {
  std::ofstream(Path("auth")) << "# tokens\nviewer-token-0123456789 viewer\nagent-token-0123456789 agent r1\n";
  Process server = Process::Start({SONOMAP_SERVER, "--db", Path("a.db"), "--listen", "127.0.0.1:0", "--auth", Path("auth")});
  ASSERT_TRUE(server.WaitFor("listening on")) << server.text;
  ASSERT_TRUE(server.WaitFor("\n"));
  const uint16_t port = Port(server);
  EXPECT_EQ(Get(port, "/api/v1/sites").status, 401);
  EXPECT_EQ(Get(port, "/api/v1/sites", "wrong-token-0123456789").status, 401);
  EXPECT_EQ(Get(port, "/api/v1/sites", "agent-token-0123456789").status, 401);
  EXPECT_EQ(Get(port, "/api/v1/sites", "viewer-token-0123456789").status, 200);
  // Health answers without a token (orchestrators' probes), and tells nothing but health.
  EXPECT_EQ(Get(port, "/api/v1/health").status, 200);
  // A viewer may read but not rebuild.
  EXPECT_EQ(Request(port, http::verb::post, "/api/v1/sites/lab/rebuild",
                    {{http::field::authorization, "Bearer viewer-token-0123456789"}})
                .status,
            403);
}

// The viewer's sign-in: a token for an HttpOnly, SameSite=Strict cookie that
// REST and /ws/viewer accept (the latter only with this server's Origin),
// until logout. (tests/browser/auth_test.mjs does the same in a browser.)
TEST_F(ServerTest, SignInGivesACookieUntilSignOut) {
  std::ofstream(Path("auth")) << "viewer-token-0123456789 viewer\nagent-token-0123456789 agent r1\n";
  Process server = Process::Start({SONOMAP_SERVER, "--db", Path("a.db"), "--listen", "127.0.0.1:0", "--auth", Path("auth")});
  ASSERT_TRUE(server.WaitFor("listening on")) << server.text;
  ASSERT_TRUE(server.WaitFor("\n"));
  const uint16_t port = Port(server);
  const auto exchange = [&](http::verb verb, const std::string& target, const std::string& body,
                            const std::vector<std::pair<http::field, std::string>>& headers) {
    boost::asio::io_context io;
    beast::tcp_stream stream(io);
    stream.expires_after(std::chrono::seconds(10));
    stream.connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), port));
    http::request<http::string_body> req{verb, target, 11};
    req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
    for (const auto& [field, value] : headers) req.set(field, value);
    req.body() = body;
    req.prepare_payload();
    http::write(stream, req);
    beast::flat_buffer buffer;
    http::response<http::string_body> res;
    http::read(stream, buffer, res);
    return res;
  };
  const std::string origin = "http://127.0.0.1:" + std::to_string(port);
  const auto anonymous = exchange(http::verb::get, "/api/v1/whoami", "", {});
  EXPECT_EQ(anonymous.result_int(), 200u);
  EXPECT_EQ(json::parse(anonymous.body()).at("signed_in"), false);
  EXPECT_EQ(exchange(http::verb::post, "/api/v1/login", "{\"token\":\"wrong-token-0123456789\"}", {}).result_int(), 401u);
  EXPECT_EQ(exchange(http::verb::post, "/api/v1/login", "{\"token\":\"agent-token-0123456789\"}", {}).result_int(), 403u);
  const auto bad = exchange(http::verb::post, "/api/v1/login", "token=x", {});
  EXPECT_EQ(bad.result_int(), 400u);
  EXPECT_NE(bad.body().find("expected {\\\"token\\\""), std::string::npos) << bad.body();
  const auto login = exchange(http::verb::post, "/api/v1/login", "{\"token\":\"viewer-token-0123456789\"}", {});
  ASSERT_EQ(login.result_int(), 200u) << login.body();
  const std::string set_cookie(login[http::field::set_cookie]);
  EXPECT_NE(set_cookie.find("HttpOnly"), std::string::npos) << set_cookie;
  EXPECT_NE(set_cookie.find("SameSite=Strict"), std::string::npos) << set_cookie;
  EXPECT_NE(set_cookie.find("Max-Age=43200"), std::string::npos) << set_cookie;
  const std::string cookie = set_cookie.substr(0, set_cookie.find(';'));
  EXPECT_EQ(cookie.size(), std::string("sonomap_session=").size() + 64);
  const auto me = exchange(http::verb::get, "/api/v1/whoami", "", {{http::field::cookie, cookie}});
  EXPECT_EQ(me.result_int(), 200u);
  EXPECT_EQ(json::parse(me.body()).at("role"), "viewer");
  EXPECT_EQ(exchange(http::verb::get, "/api/v1/sites", "", {{http::field::cookie, cookie}}).result_int(), 200u);
  // A WebSocket upgrade with the cookie needs this server's Origin.
  const auto upgrade = [&](const std::vector<std::pair<http::field, std::string>>& extra) {
    std::vector<std::pair<http::field, std::string>> headers = {
        {http::field::connection, "Upgrade"}, {http::field::upgrade, "websocket"},
        {http::field::sec_websocket_version, "13"}, {http::field::sec_websocket_key, "dGhlIHNhbXBsZSBub25jZQ=="}};
    headers.insert(headers.end(), extra.begin(), extra.end());
    boost::asio::io_context io;
    beast::tcp_stream stream(io);
    stream.expires_after(std::chrono::seconds(10));
    stream.connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), port));
    http::request<http::empty_body> req{http::verb::get, "/ws/viewer", 11};
    req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
    for (const auto& [field, value] : headers) req.set(field, value);
    http::write(stream, req);
    beast::flat_buffer buffer;
    http::response_parser<http::empty_body> res;
    res.skip(true);  // a 101 has no body; a refusal's is not needed
    http::read_header(stream, buffer, res);
    return res.get().result_int();
  };
  EXPECT_EQ(upgrade({{http::field::cookie, cookie}}), 403u);
  EXPECT_EQ(upgrade({{http::field::cookie, cookie}, {http::field::origin, "http://evil.example"}}), 403u);
  EXPECT_EQ(upgrade({{http::field::cookie, cookie}, {http::field::origin, origin}}), 101u);
  EXPECT_EQ(upgrade({}), 401u);
  // A write with the cookie needs the Origin too.
  EXPECT_EQ(exchange(http::verb::post, "/api/v1/sites/lab/rebuild", "", {{http::field::cookie, cookie}}).result_int(), 403u);
  const auto out = exchange(http::verb::post, "/api/v1/logout", "", {{http::field::cookie, cookie}, {http::field::origin, origin}});
  EXPECT_EQ(out.result_int(), 200u);
  EXPECT_NE(std::string(out[http::field::set_cookie]).find("Max-Age=0"), std::string::npos);
  EXPECT_EQ(json::parse(exchange(http::verb::get, "/api/v1/whoami", "", {{http::field::cookie, cookie}}).body()).at("signed_in"),
            false);
  EXPECT_EQ(upgrade({{http::field::cookie, cookie}, {http::field::origin, origin}}), 401u);
  // Wrong sign-ins are throttled per address: ten, then 429 with Retry-After,
  // even for a right token, until the minute is over.
  for (int i = 0; i < 10; ++i)
    EXPECT_EQ(exchange(http::verb::post, "/api/v1/login", "{\"token\":\"wrong-token-0123456789\"}", {}).result_int(), 401u);
  const auto throttled = exchange(http::verb::post, "/api/v1/login", "{\"token\":\"viewer-token-0123456789\"}", {});
  EXPECT_EQ(throttled.result_int(), 429u) << throttled.body();
  EXPECT_FALSE(std::string(throttled[http::field::retry_after]).empty());
  EXPECT_NE(throttled.body().find("too many wrong sign-ins from this address"), std::string::npos) << throttled.body();
}

// server/README.md's table of settings is the one the server prints from
// its settings table (--settings-table): flags, variables, file keys and
// defaults cannot drift from the code.
TEST_F(ServerTest, TheReadmesSettingsTableIsTheServersOwn) {
  Process table = Process::Start({SONOMAP_SERVER, "--settings-table"});
  ASSERT_EQ(table.Wait(), 0) << table.text;
  ASSERT_NE(table.text.find("| `--threads N` | `SONOMAP_THREADS` | `threads:` | 2 |"), std::string::npos) << table.text;
  std::ifstream in("server/README.md");  // tests run from the repository's root
  ASSERT_TRUE(in) << "server/README.md";
  const std::string readme((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(readme.find(table.text), std::string::npos)
      << "server/README.md's settings table differs from `sonomap-server --settings-table`:\n" << table.text;
}

// Settings come from the --config file, then SONOMAP_* variables, then
// flags, the later winning; a bad value names where it came from. Logs are
// one line per event, JSON with --log-format json.
TEST_F(ServerTest, SettingsFromFileEnvironmentAndFlagsInThatOrder) {
  // Quoted as in YAML: the quotes are not part of the path.
  std::ofstream(Path("server.conf")) << "db: \"" << Path("c.db") << "\"\nlisten: '127.0.0.1:0'\nlog-format: text\n";
  const auto start = [&](std::vector<std::string> env, std::vector<std::string> flags) {
    std::vector<std::string> args = {"/usr/bin/env"};
    args.insert(args.end(), env.begin(), env.end());
    args.push_back(SONOMAP_SERVER);
    args.insert(args.end(), flags.begin(), flags.end());
    return Process::Start(args);
  };
  {  // The environment beats the file: JSON events.
    Process server = start({"SONOMAP_LOG_FORMAT=json"}, {"--config", Path("server.conf")});
    ASSERT_TRUE(server.WaitFor("\"event\":\"listening\"")) << server.text;
    const auto at = server.text.find("{\"ts\":");
    ASSERT_NE(at, std::string::npos) << server.text;
    const json::object line = json::parse(server.text.substr(at, server.text.find('\n', at) - at)).as_object();
    EXPECT_EQ(line.at("level"), "info");
    EXPECT_EQ(line.at("program"), "sonomap-server");
    EXPECT_NE(std::string(line.at("msg").as_string()).find("listening on 127.0.0.1:"), std::string::npos);
    EXPECT_NE(server.text.find("listening on http://127.0.0.1:"), std::string::npos);  // the readiness line stays
    EXPECT_TRUE(std::filesystem::exists(Path("c.db")));
  }
  {  // A flag beats both; and $SONOMAP_CONFIG names the file.
    Process server = start({"SONOMAP_LOG_FORMAT=json", "SONOMAP_CONFIG=" + Path("server.conf")}, {"--log-format", "text"});
    ASSERT_TRUE(server.WaitFor("listening on http://127.0.0.1:")) << server.text;
    server.Pump(0.3);
    EXPECT_EQ(server.text.find("{\"ts\":"), std::string::npos) << server.text;
    EXPECT_TRUE(fs::exists(Path("c.db")));
  }
  Process bad = start({"SONOMAP_THREADS=lots"}, {"--db", Path("d.db"), "--listen", "127.0.0.1:0"});
  EXPECT_EQ(bad.Wait(), 2);
  EXPECT_NE(bad.text.find("SONOMAP_THREADS: --threads"), std::string::npos) << bad.text;
  EXPECT_NE(bad.text.find("\"lots\""), std::string::npos) << bad.text;
  Process level = start({}, {"--db", Path("d.db"), "--listen", "127.0.0.1:0", "--log-level", "loud"});
  EXPECT_EQ(level.Wait(), 2);
  EXPECT_EQ(level.text, "sonomap-server: --log-level: expected error, warn, info or debug, got \"loud\"\n");
}

TEST_F(ServerTest, BadConfigurationStopsStartUpWithOneLine) {
  Process open = Process::Start({SONOMAP_SERVER, "--db", Path("b.db"), "--listen", "0.0.0.0:0"});
  EXPECT_EQ(open.Wait(), 2);
  EXPECT_EQ(open.text, "sonomap-server: refusing to listen on 0.0.0.0 without --auth FILE: unauthenticated clients are accepted on loopback only\n");

  std::ofstream(Path("bad-auth")) << "short viewer\n";
  Process bad = Process::Start({SONOMAP_SERVER, "--db", Path("b.db"), "--auth", Path("bad-auth"), "--listen", "127.0.0.1:0"});
  EXPECT_EQ(bad.Wait(), 2);
  EXPECT_NE(bad.text.find("line 1: a token needs at least 16 characters"), std::string::npos) << bad.text;

  {
    auto db = sonomap::storage::Database::Open(Path("new.db"));
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE((*db)->Exec("INSERT INTO schema_migrations VALUES (99, '0099_future.sql', 0)").ok());
  }
  Process newer = Process::Start({SONOMAP_SERVER, "--db", Path("new.db"), "--listen", "127.0.0.1:0"});
  EXPECT_EQ(newer.Wait(), 1);
  EXPECT_NE(newer.text.find("schema version 99, newer than this server's"), std::string::npos) << newer.text;

  Process busy = Process::Start({SONOMAP_SERVER, "--db", Path("b.db"), "--listen", "127.0.0.1:99999"});
  EXPECT_EQ(busy.Wait(), 2);
  // Config files: what is wrong names the file and the line.
  std::ofstream(Path("bogus.conf")) << "# settings\nthreads: 2\nbogus: 1\n";
  Process bogus = Process::Start({SONOMAP_SERVER, "--config", Path("bogus.conf")});
  EXPECT_EQ(bogus.Wait(), 2);
  EXPECT_EQ(bogus.text, "sonomap-server: --config: " + Path("bogus.conf") +
                            ": line 3: unknown setting \"bogus\" (the names are those of --help)\n");
  std::ofstream(Path("threads.conf")) << "db: " << Path("c.db") << "\nthreads: abc\n";
  Process threads = Process::Start({SONOMAP_SERVER, "--config", Path("threads.conf"), "--listen", "127.0.0.1:0"});
  EXPECT_EQ(threads.Wait(), 2);
  EXPECT_EQ(threads.text, "sonomap-server: --config " + Path("threads.conf") +
                              ": line 2: --threads: expected an integer, got \"abc\"\n");
  Process folder = Process::Start({SONOMAP_SERVER, "--config", dir_.string()});
  EXPECT_EQ(folder.Wait(), 2);
  EXPECT_EQ(folder.text, "sonomap-server: --config: " + dir_.string() + ": not a file\n");
  std::ofstream(Path("junk.conf")) << std::string("\x7f" "ELF\0\0:\x01\x02\n", 11);
  Process junk = Process::Start({SONOMAP_SERVER, "--config", Path("junk.conf")});
  EXPECT_EQ(junk.Wait(), 2);
  EXPECT_NE(junk.text.find(": line 1: not a text file"), std::string::npos) << junk.text;
  Process nodb = Process::Start({SONOMAP_SERVER, "--db", "", "--listen", "127.0.0.1:0"});
  EXPECT_EQ(nodb.Wait(), 2);
  EXPECT_EQ(nodb.text, "sonomap-server: --db: expected the path of a database file, got \"\"\n");

  Process trailing = Process::Start({SONOMAP_SERVER, "--db", Path("b.db"), "--listen", "127.0.0.1:18081abc"});
  EXPECT_EQ(trailing.Wait(), 2);
  EXPECT_EQ(trailing.text, "sonomap-server: --listen: expected HOST:PORT with a port in [0, 65535], got \"127.0.0.1:18081abc\"\n");

  // A refused start leaves nothing behind: a taken port makes no database, and no lock file stays.
  Process holder = Process::Start({SONOMAP_SERVER, "--db", Path("h.db"), "--listen", "127.0.0.1:0"});
  ASSERT_TRUE(holder.WaitFor("listening on http://127.0.0.1:")) << holder.text;
  ASSERT_TRUE(holder.WaitFor("\n"));
  Process taken = Process::Start({SONOMAP_SERVER, "--db", Path("t.db"), "--listen", "127.0.0.1:" + std::to_string(Port(holder))});
  EXPECT_EQ(taken.Wait(), 1) << taken.text;
  EXPECT_FALSE(fs::exists(Path("t.db")));
  EXPECT_FALSE(fs::exists(Path("t.db.lock")));
  // Another program's SQLite file is refused unchanged (not switched to WAL).
  {
    sqlite3* other = nullptr;
    ASSERT_EQ(sqlite3_open(Path("other.db").c_str(), &other), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(other, "CREATE TABLE notes (text TEXT)", nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(other);
  }
  const std::string before = [&] { std::ifstream in(Path("other.db"), std::ios::binary); return std::string(std::istreambuf_iterator<char>(in), {}); }();
  Process foreign = Process::Start({SONOMAP_SERVER, "--db", Path("other.db"), "--listen", "127.0.0.1:0"});
  EXPECT_EQ(foreign.Wait(), 1);
  EXPECT_NE(foreign.text.find("not a Sonomap database"), std::string::npos) << foreign.text;
  const std::string after = [&] { std::ifstream in(Path("other.db"), std::ios::binary); return std::string(std::istreambuf_iterator<char>(in), {}); }();
  EXPECT_TRUE(before == after) << "the file was changed";
  EXPECT_FALSE(fs::exists(Path("other.db.lock")));
  // --web without a viewer in it, --auth on a folder: one line each.
  fs::create_directories(dir_ / "empty-web");
  Process web = Process::Start({SONOMAP_SERVER, "--db", Path("w.db"), "--listen", "127.0.0.1:0", "--web", Path("empty-web")});
  EXPECT_EQ(web.Wait(), 2);
  EXPECT_NE(web.text.find("has no index.html"), std::string::npos) << web.text;
  Process auth_folder = Process::Start({SONOMAP_SERVER, "--db", Path("w.db"), "--listen", "127.0.0.1:0", "--auth", dir_.string()});
  EXPECT_EQ(auth_folder.Wait(), 2);
  EXPECT_NE(auth_folder.text.find("is a folder; expected the auth file"), std::string::npos) << auth_folder.text;
}

namespace v1 = sonomap::v1;
namespace websocket = beast::websocket;

// One message into `buffer` within `timeout`, or the error (a timeout closes
// the socket). A tcp_stream's expiry bounds only asynchronous operations, so
// a blocking read would wait forever on a server that sends nothing.
beast::error_code ReadWithin(websocket::stream<beast::tcp_stream>& ws, boost::asio::io_context& io,
                             beast::flat_buffer& buffer, std::chrono::seconds timeout) {
  beast::error_code result = boost::asio::error::would_block;
  beast::get_lowest_layer(ws).expires_after(timeout);
  ws.async_read(buffer, [&result](beast::error_code ec, size_t) { result = ec; });
  io.restart();
  io.run();
  beast::get_lowest_layer(ws).expires_never();
  return result;
}

// A minimal agent for the protocol tests: one WebSocket, blocking calls.
class TestAgent {
 public:
  // `authorization`: an Authorization header for the upgrade, if any;
  // `compressed`: offer permessage-deflate as agents do (common/beast/web_socket.h).
  // `target`: the upgrade's path and query.
  explicit TestAgent(uint16_t port, const std::string& authorization = "", bool compressed = false,
                     const std::string& target = "/ws/agent")
      : ws_(io_) {
    beast::get_lowest_layer(ws_).expires_after(std::chrono::seconds(10));
    beast::get_lowest_layer(ws_).connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), port));
    beast::get_lowest_layer(ws_).expires_never();
    if (!authorization.empty())
      ws_.set_option(websocket::stream_base::decorator(
          [authorization](websocket::request_type& req) { req.set(http::field::authorization, authorization); }));
    if (compressed) ws_.set_option(sonomap::net::AgentLinkCompression());
    ws_.handshake(upgrade_, "127.0.0.1", target);
    ws_.binary(true);
  }
  // The server's answer to the upgrade.
  const websocket::response_type& upgrade() const { return upgrade_; }
  void Send(const v1::AgentMessage& m) { ws_.write(boost::asio::buffer(m.SerializeAsString())); }
  void SendRaw(const std::string& bytes) { ws_.write(boost::asio::buffer(bytes)); }
  // For messages the server may refuse while they are still being sent.
  void SendRawIgnoringErrors(const std::string& bytes) {
    beast::error_code ec;
    ws_.write(boost::asio::buffer(bytes), ec);
  }
  // The next message, or nothing when the server closed the connection.
  std::optional<v1::ServerMessage> Receive() {
    beast::flat_buffer buffer;
    if (ReadWithin(ws_, io_, buffer, std::chrono::seconds(10))) return std::nullopt;
    v1::ServerMessage m;
    EXPECT_TRUE(m.ParseFromArray(buffer.data().data(), static_cast<int>(buffer.size())));
    return m;
  }
  // Reads until an Ack covers `seq` (acks may be coalesced).
  bool AwaitAck(uint64_t seq) {
    while (auto m = Receive()) {
      if (m->has_ack() && m->ack().up_to_seq() >= seq) return true;
      if (m->has_error()) return false;
    }
    return false;
  }
  // Reads until SessionClosed; nothing if the connection ends first.
  std::optional<v1::ServerMessage> AwaitSessionClosed() {
    while (auto m = Receive())
      if (m->has_session_closed()) return m;
    return std::nullopt;
  }
  // Part of a message (its end still to come); false once the connection is gone.
  bool SendPart(const std::string& bytes) {
    beast::error_code ec;
    ws_.write_some(false, boost::asio::buffer(bytes), ec);
    return !ec;
  }
  websocket::close_reason CloseReason() const { return ws_.reason(); }
  void Drop() {
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().close(ec);
  }

 private:
  boost::asio::io_context io_;
  websocket::stream<beast::tcp_stream> ws_;
  websocket::response_type upgrade_;
};

v1::AgentMessage HelloMessage(const std::string& robot, uint64_t resume = 0, int map_variant = 0, const std::string& token = "") {
  v1::AgentMessage m;
  auto& h = *m.mutable_hello();
  h.set_robot_id(robot);
  h.set_site("lab");
  h.set_token(token);
  h.set_resume_session_id(resume);
  const v1::Hello base = sonomap::testing::TestHello();
  *h.mutable_array() = base.array();
  *h.mutable_processing() = base.processing();
  *h.mutable_lasers() = base.lasers();
  auto& map = *h.mutable_prior_map();
  map.set_resolution(0.05);
  map.set_width(4);
  map.set_height(4);
  map.set_cells(std::string(16, map_variant == 0 ? '\0' : 'd'));
  h.set_started_at_unix_ns(1'700'000'000'000'000'000);
  return m;
}

v1::AgentMessage FrameMessage(uint64_t seq) {
  v1::AgentMessage m;
  *m.mutable_frame() = sonomap::testing::TestFrame(seq);
  return m;
}

v1::AgentMessage EndMessage(uint64_t last) {
  v1::AgentMessage m;
  m.mutable_end_session()->set_last_seq(last);
  return m;
}

int64_t StoredFrames(const std::string& db_path) {
  auto db = sonomap::storage::Database::Open(db_path);
  auto st = (*db)->Prepare("SELECT COUNT(*), COUNT(DISTINCT session_id || '/' || seq) FROM frames");
  EXPECT_TRUE(*st->Step());
  EXPECT_EQ(st->Int(0), st->Int(1));  // never a (session, seq) twice
  return st->Int(0);
}

class AgentProtocolTest : public ServerTest {
 protected:
  Process StartServer(std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {SONOMAP_SERVER, "--db", Path("p.db"), "--listen", "127.0.0.1:0"};
    args.insert(args.end(), extra.begin(), extra.end());
    Process p = Process::Start(args);
    EXPECT_TRUE(p.WaitFor("listening on http://127.0.0.1:")) << p.text;
    EXPECT_TRUE(p.WaitFor("\n"));
    return p;
  }
};

TEST_F(AgentProtocolTest, OneSessionEndToEnd) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  TestAgent agent(port);
  agent.Send(HelloMessage("r1"));
  const auto welcome = agent.Receive();
  ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "closed");
  EXPECT_EQ(welcome->welcome().last_durable_seq(), 0u);
  const uint64_t session = welcome->welcome().session_id();
  for (uint64_t seq = 1; seq <= 50; ++seq) agent.Send(FrameMessage(seq));  // windowed: no waiting
  ASSERT_TRUE(agent.AwaitAck(50));
  for (uint64_t seq = 10; seq <= 20; ++seq) agent.Send(FrameMessage(seq));  // a replay: acked, not stored
  ASSERT_TRUE(agent.AwaitAck(50));
  agent.Send(EndMessage(50));
  const auto closed = agent.AwaitSessionClosed();
  ASSERT_TRUE(closed);
  EXPECT_EQ(closed->session_closed().session_id(), session);
  EXPECT_EQ(closed->session_closed().frame_count(), 50u);
  EXPECT_FALSE(agent.Receive());  // then the server closes
  EXPECT_EQ(agent.CloseReason().code, websocket::close_code::normal);

  const auto r = Get(port, "/api/v1/sessions/" + std::to_string(session));
  const auto body = json::parse(r.body);
  EXPECT_EQ(body.at("status"), "closed");
  EXPECT_EQ(body.at("frame_count"), 50);
  const std::string metrics = Get(port, "/metrics").body;
  EXPECT_NE(metrics.find("sonomap_frames_stored_total 50\n"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("sonomap_frames_duplicated_total 11\n"), std::string::npos) << metrics;
  EXPECT_EQ(StoredFrames(Path("p.db")), 50);
}

// The agent link compresses (permessage-deflate, negotiated on the upgrade):
// frames deflated by the agent are inflated, stored and acknowledged as any;
// the size limits hold for the inflated message, so a small compressed
// message that inflates past them (a "zip bomb") is refused with 1009; an
// agent that does not offer compression is served as before.
TEST_F(AgentProtocolTest, TheAgentLinkIsCompressedAndItsLimitsHoldInflated) {
  std::ofstream(Path("auth")) << "agent-token-0123456789 agent r1\nsecond-token-0123456789 agent r2\n"
                                  "admin-token-0123456789 admin\n";
  Process server = StartServer({"--auth", Path("auth")});
  const uint16_t port = Port(server);
  {
    TestAgent agent(port, "", /*compressed=*/true);
    EXPECT_NE(std::string(agent.upgrade()[http::field::sec_websocket_extensions]).find("permessage-deflate"),
              std::string::npos);
    agent.Send(HelloMessage("r1", 0, 0, "agent-token-0123456789"));
    const auto welcome = agent.Receive();
    ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "closed");
    for (uint64_t seq = 1; seq <= 20; ++seq) agent.Send(FrameMessage(seq));
    ASSERT_TRUE(agent.AwaitAck(20));
  }
  {
    // Before a Hello an unauthenticated upgrade may send 256 KiB: 1 MiB of
    // zeros deflates to about 1 KiB, and is refused once inflated.
    TestAgent bomb(port, "", /*compressed=*/true);
    bomb.SendRawIgnoringErrors(std::string(1024 * 1024, '\0'));
    EXPECT_FALSE(bomb.Receive());
    // 1009, unless the server's close crossed the rest of the client's
    // write and the connection went down first (seen under ASan): either
    // way the server counted a message too big.
    const auto code = bomb.CloseReason().code;
    EXPECT_TRUE(code == websocket::close_code::too_big || code == 0) << code;
    const std::string metrics = MetricsWhen(port, "sonomap_bad_messages_total 1\n", "admin-token-0123456789");
    EXPECT_NE(metrics.find("sonomap_bad_messages_total 1\n"), std::string::npos) << metrics;
  }
  {
    TestAgent plain(port);
    EXPECT_EQ(std::string(plain.upgrade()[http::field::sec_websocket_extensions]), "");
    plain.Send(HelloMessage("r2", 0, 0, "second-token-0123456789"));
    const auto welcome = plain.Receive();
    ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "closed");
    for (uint64_t seq = 1; seq <= 5; ++seq) plain.Send(FrameMessage(seq));
    ASSERT_TRUE(plain.AwaitAck(5));
  }
  EXPECT_EQ(StoredFrames(Path("p.db")), 25);
}

TEST_F(AgentProtocolTest, ResumesAfterADroppedConnection) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  uint64_t session = 0;
  {
    TestAgent agent(port);
    agent.Send(HelloMessage("r2"));
    session = agent.Receive()->welcome().session_id();
    for (uint64_t seq = 1; seq <= 30; ++seq) agent.Send(FrameMessage(seq));
    ASSERT_TRUE(agent.AwaitAck(30));
    agent.Drop();
  }
  TestAgent again(port);
  again.Send(HelloMessage("r2", session));
  const auto welcome = again.Receive();
  ASSERT_TRUE(welcome && welcome->has_welcome());
  EXPECT_EQ(welcome->welcome().session_id(), session);
  EXPECT_EQ(welcome->welcome().last_durable_seq(), 30u);
  for (uint64_t seq = 25; seq <= 40; ++seq) again.Send(FrameMessage(seq));  // overlaps what is stored
  again.Send(EndMessage(40));
  const auto closed = again.AwaitSessionClosed();
  ASSERT_TRUE(closed);
  EXPECT_EQ(closed->session_closed().frame_count(), 40u);
  // The agent lost that SessionClosed and resumes: it is told again, not refused.
  TestAgent late(port);
  late.Send(HelloMessage("r2", session));
  const auto again_closed = late.Receive();
  ASSERT_TRUE(again_closed && again_closed->has_session_closed()) << (again_closed ? again_closed->DebugString() : "closed");
  EXPECT_EQ(again_closed->session_closed().session_id(), session);
  EXPECT_EQ(again_closed->session_closed().frame_count(), 40u);
  EXPECT_FALSE(late.Receive());
  EXPECT_EQ(late.CloseReason().code, websocket::close_code::normal);
  const std::string metrics = Get(port, "/metrics").body;
  EXPECT_NE(metrics.find("sonomap_sessions_closed_total 1\n"), std::string::npos) << metrics;
}

TEST_F(AgentProtocolTest, ServerKilledMidSessionLosesNothingAndStoresNothingTwice) {
  uint64_t session = 0, acked = 0;
  {
    Process server = StartServer();
    TestAgent agent(Port(server));
    agent.Send(HelloMessage("r3"));
    session = agent.Receive()->welcome().session_id();
    for (uint64_t seq = 1; seq <= 200; ++seq) agent.Send(FrameMessage(seq));
    // Read a few acks, then kill the server with frames still in flight.
    while (auto m = agent.Receive()) {
      if (m->has_ack()) acked = m->ack().up_to_seq();
      if (acked >= 50) break;
    }
    kill(server.pid, SIGKILL);
    EXPECT_EQ(server.Wait(), 128 + SIGKILL);
  }
  ASSERT_GE(acked, 50u);
  Process server = StartServer();
  TestAgent agent(Port(server));
  agent.Send(HelloMessage("r3", session));
  const auto welcome = agent.Receive();
  ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "closed");
  // Everything acknowledged survived the kill.
  EXPECT_GE(welcome->welcome().last_durable_seq(), acked);
  for (uint64_t seq = welcome->welcome().last_durable_seq() + 1; seq <= 200; ++seq) agent.Send(FrameMessage(seq));
  agent.Send(EndMessage(200));
  const auto closed = agent.AwaitSessionClosed();
  ASSERT_TRUE(closed);
  EXPECT_EQ(closed->session_closed().frame_count(), 200u);
  EXPECT_EQ(StoredFrames(Path("p.db")), 200);
}

TEST_F(AgentProtocolTest, AFloodDoesNotCrashOrLoseAcknowledgedFrames) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  uint64_t acked = 0;
  {
    TestAgent agent(port);
    agent.Send(HelloMessage("flood"));
    ASSERT_TRUE(agent.Receive()->has_welcome());
    // 30,000 frames as fast as the socket takes them, acks unread meanwhile.
    for (uint64_t seq = 1; seq <= 30000; ++seq) agent.Send(FrameMessage(seq));
    // The server keeps up (acks up to the end) or says it is overloaded.
    while (auto m = agent.Receive()) {
      if (m->has_ack()) acked = m->ack().up_to_seq();
      if (m->has_error()) {
        EXPECT_EQ(m->error().code(), v1::Error::CODE_OVERLOADED) << m->error().message();
        break;
      }
      if (acked == 30000) break;
    }
  }
  EXPECT_GT(acked, 0u);
  EXPECT_EQ(Get(port, "/api/v1/health").status, 200);  // still serving
  // Every acknowledged frame is stored, and none twice.
  EXPECT_GE(StoredFrames(Path("p.db")), static_cast<int64_t>(acked));
}

// A new session of robot r1 with frames 1..n acknowledged, then the
// connection dropped (with `end`: the session ended and closed); its id (0
// if anything went wrong).
uint64_t SessionWithFrames(uint16_t port, uint64_t n, bool end = false) {
  TestAgent agent(port);
  agent.Send(HelloMessage("r1"));
  const auto welcome = agent.Receive();
  if (!welcome || !welcome->has_welcome()) return 0;
  for (uint64_t seq = 1; seq <= n; ++seq) agent.Send(FrameMessage(seq));
  if (!agent.AwaitAck(n)) return 0;
  if (end) {
    agent.Send(EndMessage(n));
    if (!agent.AwaitSessionClosed()) return 0;
  } else {
    agent.Drop();
  }
  return welcome->welcome().session_id();
}

// Sends `first` (and `second`) and returns the Error the server answers with.
v1::Error ErrorFor(uint16_t port, const std::string& first, const std::string& second = "") {
  TestAgent agent(port);
  agent.SendRaw(first);
  if (!second.empty()) {
    const auto welcome = agent.Receive();
    EXPECT_TRUE(welcome && welcome->has_welcome());
    agent.SendRaw(second);
  }
  while (auto m = agent.Receive())
    if (m->has_error()) {
      EXPECT_FALSE(agent.Receive());  // and the connection is closed
      EXPECT_EQ(std::string(agent.CloseReason().reason.c_str()), m->error().message().substr(0, 120));
      return m->error();
    }
  return {};
}

TEST_F(AgentProtocolTest, BadInputGetsAClearErrorAndIsCounted) {
  std::ofstream(Path("auth")) << "agent-token-0123456789 agent r1\nadmin-token-0123456789 admin\n"
                                  "hall-token-0123456789 agent r1 sites=hall\n";
  Process server = StartServer({"--auth", Path("auth")});
  const uint16_t port = Port(server);
  const std::string hello = HelloMessage("r1", 0, 0, "agent-token-0123456789").SerializeAsString();

  auto e = ErrorFor(port, "\xff\xff garbage");
  EXPECT_EQ(e.code(), v1::Error::CODE_BAD_MESSAGE);
  EXPECT_EQ(e.message(), "expected a binary sonomap.v1.AgentMessage");
  e = ErrorFor(port, FrameMessage(1).SerializeAsString());
  EXPECT_EQ(e.message(), "a Frame before Hello");
  e = ErrorFor(port, v1::AgentMessage().SerializeAsString());
  EXPECT_EQ(e.message(), "an empty or unknown message type");
  e = ErrorFor(port, HelloMessage("r1", 0, 0, "wrong-token-0123456789").SerializeAsString());
  EXPECT_EQ(e.code(), v1::Error::CODE_UNAUTHENTICATED);
  e = ErrorFor(port, HelloMessage("r9", 0, 0, "agent-token-0123456789").SerializeAsString());
  EXPECT_EQ(e.message(), "this token may not speak for robot \"r9\"");
  e = ErrorFor(port, HelloMessage("r1", 0, 0, "hall-token-0123456789").SerializeAsString());  // site "lab"
  EXPECT_EQ(e.code(), v1::Error::CODE_UNAUTHENTICATED);
  EXPECT_EQ(e.message(), "this token may not write site \"lab\"");
  v1::AgentMessage bad_frame = FrameMessage(1);
  bad_frame.mutable_frame()->mutable_audio_scans(0)->mutable_powers()->RemoveLast();
  e = ErrorFor(port, hello, bad_frame.SerializeAsString());
  EXPECT_EQ(e.code(), v1::Error::CODE_INVALID_FRAME);
  EXPECT_EQ(e.message(), "frame 1: audio_scans[0].powers: expected 72 values (the session's azimuths), got 71");
  e = ErrorFor(port, HelloMessage("r1", 0, 1, "agent-token-0123456789").SerializeAsString());  // another map for "lab"
  EXPECT_EQ(e.code(), v1::Error::CODE_MAP_MISMATCH);
  EXPECT_NE(e.message().find("the prior map differs"), std::string::npos) << e.message();
  e = ErrorFor(port, HelloMessage("r1", 999, 0, "agent-token-0123456789").SerializeAsString());
  EXPECT_EQ(e.message(), "resume_session_id: no session 999");
  v1::AgentMessage bad_hello = HelloMessage("r1", 0, 0, "agent-token-0123456789");
  bad_hello.mutable_hello()->mutable_processing()->set_azimuths(1);
  e = ErrorFor(port, bad_hello.SerializeAsString());
  EXPECT_EQ(e.message(), "hello.processing.azimuths: expected an integer in [4, 36000], got 1");

  // Before a Hello, a connection that did not authenticate on the upgrade
  // may send 256 KiB at most: closed with the WebSocket code for it.
  {
    TestAgent big(port);
    big.SendRawIgnoringErrors(std::string(300 * 1024, 'x'));
    EXPECT_FALSE(big.Receive());
    EXPECT_EQ(big.CloseReason().code, websocket::close_code::too_big);
  }

  // Beast sends the 1009 close before the server's read handler runs and
  // counts it, so the count may lag the client's view by a moment.
  const std::string metrics = MetricsWhen(port, "sonomap_bad_messages_total 4\n", "admin-token-0123456789");
  EXPECT_NE(metrics.find("sonomap_bad_messages_total 4\n"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("sonomap_auth_failures_total 3\n"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("sonomap_frames_rejected_total 1\n"), std::string::npos) << metrics;
  // Every refused Hello is counted by its reason.
  EXPECT_NE(metrics.find("sonomap_sessions_refused_total{reason=\"map_mismatch\"} 1\n"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("sonomap_sessions_refused_total{reason=\"unknown_session\"} 1\n"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("sonomap_sessions_refused_total{reason=\"bad_message\"} 1\n"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("sonomap_map_lag_items 0\n"), std::string::npos) << metrics;
  // The server is still up and serving.
  EXPECT_EQ(Get(port, "/api/v1/health", "admin-token-0123456789").status, 200);
}


// Issue 24's two high findings, against a real server: a hostile agent's
// frames with a NaN band, or with a band changed a little in each frame (each
// made the engines recompute the array's response), are refused with the
// field named; another robot's site is mapped and served as before, its
// sources finite, and /metrics shows every site's mapping caught up.
TEST_F(AgentProtocolTest, AHostileAgentCannotBreakOrStallAnotherSite) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  v1::AgentMessage hello = HelloMessage("bad");
  hello.mutable_hello()->set_site("hostile");
  for (const double band : {std::nan(""), 1000.5, 999.9}) {
    v1::AgentMessage frame = FrameMessage(1);
    frame.mutable_frame()->mutable_audio_scans(0)->set_band_min_hz(band);
    const auto e = ErrorFor(port, hello.SerializeAsString(), frame.SerializeAsString());
    EXPECT_EQ(e.code(), v1::Error::CODE_INVALID_FRAME);
    EXPECT_NE(e.message().find("frame 1: audio_scans[0].band_hz: expected [1000, 5000]"), std::string::npos) << e.message();
  }
  Process agent = Process::Start({SONOMAP_AGENT, "simulate", "--quiet", "--scenario", "robot_agent/scenarios/room-1src.json",
                                  "--duration", "4", "--server", "ws://127.0.0.1:" + std::to_string(port), "--site", "room",
                                  "--robot", "r1", "--spool", Path("spool.db")});
  ASSERT_EQ(agent.Wait(), 0) << agent.text;
  for (const char* method : {"intensity", "raytrace", "raytrace_plain", "triangulation"}) {
    const Reply reply = Get(port, std::string("/api/v1/sites/room/sources?method=") + method);
    ASSERT_EQ(reply.status, 200) << method << ": " << reply.body;
    EXPECT_EQ(reply.body.find("nan"), std::string::npos) << reply.body;
    EXPECT_EQ(reply.body.find("NaN"), std::string::npos) << reply.body;
  }
  const std::string metrics = Get(port, "/metrics").body;
  EXPECT_NE(metrics.find("sonomap_map_site_behind{site=\"room\"} 0\n"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("sonomap_frames_rejected_total 3\n"), std::string::npos) << metrics;
}

// A frame trickled in after the Welcome, a few bytes every 200 ms, never
// finished: the connection is cut at --message-timeout from its first
// byte (each byte restarts Beast's idle timer, so that alone never would),
// and the session stays open: the agent resumes and ends it.
TEST_F(AgentProtocolTest, AMessageTrickledAfterTheWelcomeIsCut) {
  Process server = StartServer({"--message-timeout", "2"});
  const uint16_t port = Port(server);
  uint64_t session = 0;
  {
    TestAgent agent(port);
    agent.Send(HelloMessage("r1"));
    const auto welcome = agent.Receive();
    ASSERT_TRUE(welcome && welcome->has_welcome());
    session = welcome->welcome().session_id();
    agent.Send(FrameMessage(1));
    ASSERT_TRUE(agent.AwaitAck(1));
    const std::string frame = FrameMessage(2).SerializeAsString();
    const auto start = std::chrono::steady_clock::now();
    double cut_after_s = -1;
    for (size_t at = 0;; at = (at + 4) % frame.size()) {  // bounded by the clock below
      const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (!agent.SendPart(frame.substr(at, 4))) {
        cut_after_s = elapsed;
        break;
      }
      if (elapsed > 30) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    // Cut after the timeout (the server's side may take one more write to be seen here).
    EXPECT_GE(cut_after_s, 1.9);
    EXPECT_LT(cut_after_s, 15.0) << "the trickled message was never cut";
  }
  TestAgent again(port);
  again.Send(HelloMessage("r1", session));
  const auto welcome = again.Receive();
  ASSERT_TRUE(welcome && welcome->has_welcome());
  EXPECT_EQ(welcome->welcome().session_id(), session);
  EXPECT_EQ(welcome->welcome().last_durable_seq(), 1u);  // frame 1 kept, nothing of the trickle
  const std::string metrics = Get(port, "/metrics").body;
  EXPECT_NE(metrics.find("sonomap_message_timeouts_total 1\n"), std::string::npos) << metrics;
}

// What an attacker tried against the running server: oversized messages
// before authentication, sockets that never say Hello, many connections from
// one address, cross-site requests, and sequence games.
TEST_F(AgentProtocolTest, UnauthenticatedClientsCannotHoldTheServer) {
  std::ofstream(Path("auth")) << "agent-token-0123456789 agent r1\nadmin-token-0123456789 admin\n";
  Process server = StartServer({"--auth", Path("auth"), "--hello-timeout", "1", "--max-connections-per-address", "6"});
  const uint16_t port = Port(server);
  // With the token on the upgrade (scheme in any case, RFC 7235), a large
  // first message is read (and refused for what it is, not for its size).
  {
    TestAgent trusted(port, "bearer agent-token-0123456789");
    trusted.SendRaw(std::string(300 * 1024, 'x'));
    const auto m = trusted.Receive();
    ASSERT_TRUE(m && m->has_error());
    EXPECT_EQ(m->error().code(), v1::Error::CODE_BAD_MESSAGE) << m->error().message();
  }
  // A wrong token on the upgrade: 401 before any WebSocket.
  EXPECT_THROW(TestAgent(port, "Bearer wrong-token-0123456789"), boost::system::system_error);
  // No Hello within --hello-timeout, even with pings: closed.
  {
    TestAgent silent(port);
    const auto start = std::chrono::steady_clock::now();
    EXPECT_FALSE(silent.Receive());
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 5.0);
  }
  // Six connections from one address at most: the seventh is closed at accept.
  // First the connections above must be gone on the server's side too (a
  // closing handshake can take a moment): only this GET's own is left.
  for (int i = 0; i < 100; ++i) {
    if (Get(port, "/metrics", "admin-token-0123456789").body.find("\nsonomap_connections 1\n") != std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  {
    // The last GET's connection may still hold its slot until the server
    // reads its end (on a loaded machine, a while): try again until six fit.
    std::vector<std::unique_ptr<TestAgent>> held;
    for (int attempt = 0; attempt < 50 && held.size() < 6; ++attempt) {
      try {
        while (held.size() < 6) held.push_back(std::make_unique<TestAgent>(port));
      } catch (const boost::system::system_error&) {
        held.clear();
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    }
    ASSERT_EQ(held.size(), 6u);
    EXPECT_THROW(TestAgent extra(port), boost::system::system_error);
  }
  // The server frees the slots above when it reads their ends, a moment
  // later (on a loaded machine, a while): until then a new connection is
  // over the cap, closed at accept, and reset here (Request answers status
  // 0 for that). Ask again until admitted.
  const auto admitted = [](const auto& request) {
    for (int attempt = 0;; ++attempt) {
      Reply reply = request();
      if (reply.status != 0 || attempt == 100) return reply;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  };
  // Cross-site: a browser's upgrade or write from another origin is refused.
  EXPECT_EQ(admitted([&] {
              return Request(port, http::verb::get, "/ws/agent",
                             {{http::field::upgrade, "websocket"}, {http::field::connection, "upgrade"},
                              {http::field::sec_websocket_key, "dGhlIHNhbXBsZSBub25jZQ=="},
                              {http::field::sec_websocket_version, "13"}, {http::field::origin, "http://evil.example"}});
            }).status,
            403);
  EXPECT_EQ(admitted([&] {
              return Request(port, http::verb::post, "/api/v1/sites",
                             {{http::field::origin, "http://evil.example"}, {http::field::authorization, "Bearer admin-token-0123456789"}});
            }).status,
            403);
  EXPECT_EQ(admitted([&] {
              return Request(port, http::verb::get, "/api/v1/health", {{http::field::authorization, "BEARER admin-token-0123456789"}});
            }).status,
            200);
  const std::string metrics = admitted([&] { return Get(port, "/metrics", "admin-token-0123456789"); }).body;
  EXPECT_NE(metrics.find("sonomap_hello_timeouts_total "), std::string::npos) << metrics;
  EXPECT_EQ(metrics.find("sonomap_hello_timeouts_total 0\n"), std::string::npos) << metrics;
  EXPECT_EQ(metrics.find("sonomap_connections_refused_total 0\n"), std::string::npos) << metrics;
}

TEST_F(AgentProtocolTest, WithoutAuthOnlyLoopbackNamesAreAnswered) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  EXPECT_EQ(Request(port, http::verb::get, "/api/v1/health", {{http::field::host, "localhost:" + std::to_string(port)}}).status, 200);
  const Reply rebound = Request(port, http::verb::get, "/api/v1/health", {{http::field::host, "attacker.example:8080"}});
  EXPECT_EQ(rebound.status, 403);
  EXPECT_NE(rebound.body.find("loopback names only"), std::string::npos) << rebound.body;
}

TEST_F(AgentProtocolTest, SequenceNumbersFollowTheRules) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  // A new session starts at 1.
  v1::Error e = ErrorFor(port, HelloMessage("r1").SerializeAsString(), FrameMessage(5).SerializeAsString());
  EXPECT_EQ(e.message(), "frame 5: expected seq 1");
  v1::AgentMessage huge = FrameMessage(1);
  huge.mutable_frame()->set_seq(uint64_t{1} << 63);
  e = ErrorFor(port, HelloMessage("r1").SerializeAsString(), huge.SerializeAsString());
  EXPECT_EQ(e.message(), "frame.seq: expected at most 2^63-1, got 9223372036854775808");

  // Frames 1 and 2 stored; a resume that resends 2 with other contents is refused.
  const uint64_t session = SessionWithFrames(port, 2);
  ASSERT_NE(session, 0u);
  {
    TestAgent again(port);
    again.Send(HelloMessage("r1", session));
    ASSERT_TRUE(again.Receive()->has_welcome());
    again.Send(FrameMessage(2));  // the same frame: acked again
    EXPECT_TRUE(again.AwaitAck(2));
    v1::AgentMessage other = FrameMessage(2);
    other.mutable_frame()->mutable_pose()->mutable_pose()->set_x(42);
    again.Send(other);
    std::optional<v1::ServerMessage> m;
    while ((m = again.Receive()) && !m->has_error()) {
    }
    ASSERT_TRUE(m);
    EXPECT_EQ(m->error().code(), v1::Error::CODE_INVALID_FRAME);
    EXPECT_EQ(m->error().message(), "frame 2: differs from the frame 2 already stored for this session");
  }
  // A second connection resuming the session closes the first.
  TestAgent first(port);
  first.Send(HelloMessage("r1", session));
  ASSERT_TRUE(first.Receive()->has_welcome());
  TestAgent second(port);
  second.Send(HelloMessage("r1", session));
  ASSERT_TRUE(second.Receive()->has_welcome());
  std::optional<v1::ServerMessage> m;
  while ((m = first.Receive()) && !m->has_error()) {
  }
  ASSERT_TRUE(m);
  EXPECT_EQ(m->error().code(), v1::Error::CODE_SUPERSEDED);
  second.Send(FrameMessage(3));
  EXPECT_TRUE(second.AwaitAck(3));

  // A resume continues its session: another shape is refused, naming what differs.
  v1::AgentMessage other_shape = HelloMessage("r1", session);
  other_shape.mutable_hello()->mutable_processing()->set_azimuths(36);
  e = ErrorFor(port, other_shape.SerializeAsString());
  EXPECT_EQ(e.message(), "hello.processing: differs from session " + std::to_string(session) +
                             "'s first Hello (a resume continues that session; start a new one)");
  other_shape = HelloMessage("r1", session);
  other_shape.mutable_hello()->mutable_lasers(0)->set_height(0.5);
  e = ErrorFor(port, other_shape.SerializeAsString());
  EXPECT_EQ(e.message(), "hello.lasers: differs from session " + std::to_string(session) +
                             "'s first Hello (a resume continues that session; start a new one)");
  // EndSession names the session's last frame: another count is refused.
  e = ErrorFor(port, HelloMessage("r1", session).SerializeAsString(), EndMessage(100).SerializeAsString());
  EXPECT_EQ(e.message(), "end_session.last_seq: expected 3 (the session's last frame received), got 100");
}

TEST_F(AgentProtocolTest, PriorMapsAreValidatedAndStorageErrorsStayInTheLog) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  v1::AgentMessage hello = HelloMessage("r1");
  hello.mutable_hello()->mutable_prior_map()->set_resolution(std::numeric_limits<double>::infinity());
  EXPECT_EQ(ErrorFor(port, hello.SerializeAsString()).message(),
            "hello: prior_map.resolution: expected a cell size in [0.001, 100] m, got inf");
  hello = HelloMessage("r1");
  hello.mutable_hello()->mutable_prior_map()->set_resolution(std::nan(""));
  EXPECT_EQ(ErrorFor(port, hello.SerializeAsString()).message(),
            "hello: prior_map.resolution: expected a cell size in [0.001, 100] m, got nan");
  hello = HelloMessage("r1");
  hello.mutable_hello()->mutable_prior_map()->set_width(4000000000u);
  EXPECT_NE(ErrorFor(port, hello.SerializeAsString()).message().find("hello: prior_map: 4000000000 x 4 cells"), std::string::npos);
  hello = HelloMessage("r1");
  hello.mutable_hello()->mutable_prior_map()->set_cells("");
  hello.mutable_hello()->mutable_prior_map()->set_width(0);
  EXPECT_EQ(ErrorFor(port, hello.SerializeAsString()).message(), "hello: prior_map: expected at least one cell, got 0 x 4");
  // Nothing of it was stored: the sites list is valid JSON, and empty.
  EXPECT_EQ(Get(port, "/api/v1/sites").body, "[]\n");
}

TEST_F(AgentProtocolTest, ASecondServerOnTheSameDatabaseIsRefused) {
  Process server = StartServer();
  Process second = Process::Start({SONOMAP_SERVER, "--db", Path("p.db"), "--listen", "127.0.0.1:0"});
  EXPECT_EQ(second.Wait(), 1);
  EXPECT_EQ(second.text, "sonomap-server: --db: " + Path("p.db") + " is in use by another sonomap-server (it holds " +
                             Path("p.db") + ".lock)\n");
}

TEST_F(AgentProtocolTest, IdleSessionsAreAbandonedAndReopenedOnResume) {
  Process server = StartServer({"--session-idle-timeout", "1"});
  const uint16_t port = Port(server);
  const uint64_t session = SessionWithFrames(port, 1);
  ASSERT_NE(session, 0u);
  const std::string url = "/api/v1/sessions/" + std::to_string(session);
  std::string status;
  for (int i = 0; i < 100 && status != "abandoned"; ++i) {  // within 10 s
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    status = boost::json::parse(Get(port, url).body).as_object()["status"].as_string().c_str();
  }
  EXPECT_EQ(status, "abandoned");
  // The robot comes back: nothing it still has is lost.
  TestAgent again(port);
  again.Send(HelloMessage("r1", session));
  const auto welcome = again.Receive();
  ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "closed");
  EXPECT_EQ(welcome->welcome().last_durable_seq(), 1u);
  again.Send(FrameMessage(2));
  EXPECT_TRUE(again.AwaitAck(2));
  EXPECT_EQ(boost::json::parse(Get(port, url).body).as_object()["status"].as_string(), "open");
  EXPECT_NE(Get(port, "/metrics").body.find("sonomap_sessions_abandoned_total 1\n"), std::string::npos);
}

// The retention on a real server: a closed session past it goes to its
// archive (a frames file any reader takes), leaves the frames table, keeps
// its record and its timeline (read from the archive); a resume of it is
// refused; and `sonomap-agent send` streams the archive to another server.
TEST_F(AgentProtocolTest, ASessionPastTheRetentionIsArchivedAndKeepsItsRecord) {
  Process server = StartServer({"--frames-retention", "3s", "--retention-check", "1"});
  const uint16_t port = Port(server);
  const uint64_t session = SessionWithFrames(port, 20, /*end=*/true);
  ASSERT_NE(session, 0u);
  const std::string url = "/api/v1/sessions/" + std::to_string(session);
  const auto timeline_stored = Get(port, url + "/timeline");  // within the 3 s, from the table
  ASSERT_EQ(timeline_stored.status, 200) << timeline_stored.body;
  bool archived = false;
  for (int i = 0; i < 300 && !archived; ++i) {  // within 30 s (a pass a second, after 1 s)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    archived = json::parse(Get(port, url).body).at("archived").as_bool();
  }
  ASSERT_TRUE(archived);
  const auto body = json::parse(Get(port, url).body);
  EXPECT_EQ(body.at("frame_count"), 20);
  EXPECT_EQ(body.at("status"), "closed");
  EXPECT_EQ(StoredFrames(Path("p.db")), 0);
  const std::string file = Path("p.db.archive") + "/" + sonomap::storage::ArchivePath("lab", static_cast<int64_t>(session));
  auto read = sonomap::wire::FrameFileSession::Open(file);
  ASSERT_TRUE(read.ok()) << read.message();
  v1::Frame frame;
  uint64_t frames = 0;
  for (auto more = (*read)->Next(frame); more.ok() && *more; more = (*read)->Next(frame)) EXPECT_EQ(frame.seq(), ++frames);
  EXPECT_EQ(frames, 20u);
  // Its timeline, now from the archive: the same answer.
  const auto timeline = Get(port, url + "/timeline");
  EXPECT_EQ(timeline.status, 200) << timeline.body;
  EXPECT_EQ(timeline.body, timeline_stored.body);
  TestAgent again(port);
  again.Send(HelloMessage("r1", session));
  const auto refused = again.Receive();
  ASSERT_TRUE(refused && refused->has_error()) << (refused ? refused->DebugString() : "closed");
  EXPECT_NE(refused->error().message().find("was archived"), std::string::npos) << refused->error().message();
  const std::string metrics = Get(port, "/metrics").body;
  EXPECT_NE(metrics.find("sonomap_retention_sessions_archived_total 1\n"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("sonomap_retention_frames_deleted_total 20\n"), std::string::npos) << metrics;
  // The archive re-imported into another server (a site moved): a new
  // session of the same 20 frames, under the archive's site and robot.
  std::vector<std::string> other_args = {SONOMAP_SERVER, "--db", Path("q.db"), "--listen", "127.0.0.1:0"};
  Process other = Process::Start(other_args);
  ASSERT_TRUE(other.WaitFor("listening on http://127.0.0.1:")) << other.text;
  ASSERT_TRUE(other.WaitFor("\n"));
  const uint16_t other_port = Port(other);
  Process send = Process::Start({SONOMAP_AGENT, "send", file, "--server", "ws://127.0.0.1:" + std::to_string(other_port),
                                 "--spool", Path("send-spool.db")});
  EXPECT_EQ(send.Wait(), 0) << send.text;
  EXPECT_NE(send.text.find("20 frames sent"), std::string::npos) << send.text;
  const auto moved = json::parse(Get(other_port, "/api/v1/sites/lab/sessions").body).as_array();
  ASSERT_EQ(moved.size(), 1u);
  EXPECT_EQ(moved[0].at("frame_count"), 20);
  EXPECT_EQ(moved[0].at("robot"), "r1");
}

// Two shards (deploy/shards/): each lists the other's sites and health;
// a session answers only under its own ?site=; an agent whose Hello names
// another site than its URL's is refused (a proxy routed it by the URL);
// a session's frames download as a frames file that another shard takes
// as the same frames (a site's move); and a shard that stops keeps its
// sites listed, marked unreachable.
TEST_F(AgentProtocolTest, ShardsListEachOthersSitesHoldToTheUrlsSiteAndMoveASessionsFrames) {
  std::vector<std::string> b_args = {SONOMAP_SERVER, "--db", Path("b.db"), "--listen", "127.0.0.1:0", "--shard-name", "b"};
  Process b = Process::Start(b_args);
  ASSERT_TRUE(b.WaitFor("listening on http://127.0.0.1:")) << b.text;
  ASSERT_TRUE(b.WaitFor("\n"));
  const uint16_t b_port = Port(b);
  Process a = StartServer({"--shard-name", "a", "--shard-peers", "b=http://127.0.0.1:" + std::to_string(b_port)});
  const uint16_t a_port = Port(a);
  const uint64_t session = SessionWithFrames(b_port, 20, /*end=*/true);
  ASSERT_NE(session, 0u);
  // a's list holds b's site once a has asked b (every 2 s).
  json::value listed;
  for (int i = 0; i < 200; ++i) {  // within 20 s
    listed = json::parse(Get(a_port, "/api/v1/sites").body);
    if (listed.as_array().size() == 1) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_EQ(listed.as_array().size(), 1u) << json::serialize(listed);
  EXPECT_EQ(listed.at(0).at("name"), "lab");
  EXPECT_EQ(listed.at(0).at("shard"), "b");
  EXPECT_EQ(json::parse(Get(a_port, "/api/v1/sites?scope=local").body).as_array().size(), 0u);
  EXPECT_EQ(Get(a_port, "/api/v1/sites?scope=everything").status, 400);
  const auto shards = json::parse(Get(a_port, "/api/v1/shards").body).as_array();
  ASSERT_EQ(shards.size(), 2u);
  EXPECT_EQ(shards[0].at("name"), "a");
  EXPECT_EQ(shards[1].at("name"), "b");
  EXPECT_TRUE(shards[1].at("reachable").as_bool());
  EXPECT_EQ(shards[1].at("sites"), 1);
  // ?site= holds a session to its site.
  const std::string url = "/api/v1/sessions/" + std::to_string(session);
  EXPECT_EQ(Get(b_port, url + "?site=lab").status, 200);
  const auto elsewhere = Get(b_port, url + "/timeline?site=hall");
  EXPECT_EQ(elsewhere.status, 404);
  EXPECT_NE(elsewhere.body.find("no session " + std::to_string(session) + " on site \\\"hall\\\""), std::string::npos)
      << elsewhere.body;
  {
    TestAgent routed(b_port, "", false, "/ws/agent?site=hall");
    routed.Send(HelloMessage("r2"));
    const auto refused = routed.Receive();
    ASSERT_TRUE(refused && refused->has_error()) << (refused ? refused->DebugString() : "closed");
    EXPECT_NE(refused->error().message().find("is not the URL's site=\"hall\""), std::string::npos) << refused->error().message();
  }
  {
    TestAgent routed(b_port, "", false, "/ws/agent?site=lab");
    routed.Send(HelloMessage("r2"));
    const auto welcome = routed.Receive();
    ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "closed");
  }
  // The session's frames, as a frames file, sent to a: the same 20 frames.
  const auto frames = Get(b_port, url + "/frames?site=lab");
  ASSERT_EQ(frames.status, 200) << frames.body;
  {
    std::ofstream out(Path("moved.frames.zst"), std::ios::binary);
    out << frames.body;
  }
  auto read = sonomap::wire::FrameFileSession::Open(Path("moved.frames.zst"));
  ASSERT_TRUE(read.ok()) << read.message();
  Process send = Process::Start({SONOMAP_AGENT, "send", Path("moved.frames.zst"), "--server",
                                 "ws://127.0.0.1:" + std::to_string(a_port), "--spool", Path("send-spool.db")});
  EXPECT_EQ(send.Wait(), 0) << send.text;
  EXPECT_NE(send.text.find("20 frames sent"), std::string::npos) << send.text;
  const auto moved = json::parse(Get(a_port, "/api/v1/sites/lab/sessions").body).as_array();
  ASSERT_EQ(moved.size(), 1u);
  EXPECT_EQ(moved[0].at("frame_count"), 20);
  // An open session's frames are not answered yet.
  const uint64_t open = SessionWithFrames(b_port, 3);
  const auto unfinished = Get(b_port, "/api/v1/sessions/" + std::to_string(open) + "/frames");
  EXPECT_EQ(unfinished.status, 409) << unfinished.body;
  // b stops: a keeps its site listed, marked, and says b is unreachable.
  b.Kill();
  bool marked = false;
  for (int i = 0; i < 200 && !marked; ++i) {  // within 20 s
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    const auto sites = json::parse(Get(a_port, "/api/v1/sites").body).as_array();
    for (const auto& site : sites) marked |= site.at("shard") == "b" && site.as_object().contains("shard_unreachable");
  }
  EXPECT_TRUE(marked);
  const auto after = json::parse(Get(a_port, "/api/v1/shards").body).as_array();
  EXPECT_FALSE(after[1].at("reachable").as_bool());
  EXPECT_FALSE(after[1].at("error").as_string().empty());
}

// A session's frames take a while to export (written, read back, checked):
// on one I/O thread, other REST requests are answered meanwhile, since REST
// runs on workers of its own and the export reads through a connection of
// its own; before, the export held the socket thread and the REST's lock.
TEST_F(AgentProtocolTest, AnExportHoldsNeitherTheSocketsNorOtherRequests) {
  Process server = StartServer({"--threads", "1"});
  const uint16_t port = Port(server);
  TestAgent agent(port);
  // Scans of 1,440 azimuths whose levels do not repeat: about 6 KB a frame
  // that no compressor shrinks much, 18 MB to read, write and check.
  sonomap::testing::RobotShape shape;
  shape.azimuths = 1440;
  v1::AgentMessage hello = HelloMessage("r1");
  *hello.mutable_hello()->mutable_processing() = sonomap::testing::TestHello(shape).processing();
  agent.Send(hello);
  const auto welcome = agent.Receive();
  ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "closed");
  constexpr uint64_t kFrames = 3000;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> level(1e-6f, 1e-3f);
  for (uint64_t seq = 1; seq <= kFrames; ++seq) {
    v1::AgentMessage frame;
    *frame.mutable_frame() = sonomap::testing::TestFrame(seq, shape);
    for (auto& scan : *frame.mutable_frame()->mutable_audio_scans())
      for (float& p : *scan.mutable_powers()) p = level(rng);
    agent.Send(frame);
    if (seq % 200 == 0) {
      ASSERT_TRUE(agent.AwaitAck(seq)) << seq;  // within the Welcome's window
    }
  }
  agent.Send(EndMessage(kFrames));
  ASSERT_TRUE(agent.AwaitSessionClosed());
  const std::string url = "/api/v1/sessions/" + std::to_string(welcome->welcome().session_id()) + "/frames";
  // The export's request is sent, then its answer's header awaited: until
  // the header, the server is writing and checking the file; after it, it
  // is only sending it (which never held a thread).
  std::atomic<bool> sent{false}, headed{false};
  beast::error_code export_ec;
  int export_status = 0;
  size_t export_bytes = 0;
  std::thread exporter([&] {
    boost::asio::io_context io;
    beast::tcp_stream stream(io);
    stream.expires_after(std::chrono::seconds(120));
    stream.connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), port));
    http::request<http::string_body> req{http::verb::get, url, 11};
    req.set(http::field::host, "127.0.0.1");
    beast::flat_buffer buffer;
    http::response_parser<http::string_body> parser;
    parser.body_limit(1ull << 30);
    http::async_write(stream, req, [&](beast::error_code e, size_t) {
      sent = true;
      if ((export_ec = e)) return;
      http::async_read_header(stream, buffer, parser, [&](beast::error_code e2, size_t) {
        headed = true;
        if ((export_ec = e2)) return;
        http::async_read(stream, buffer, parser, [&](beast::error_code e3, size_t) { export_ec = e3; });
      });
    });
    io.run();
    sent = headed = true;
    export_status = static_cast<int>(parser.get().result_int());
    export_bytes = parser.get().body().size();
  });
  while (!sent) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  // Requests that read the database, one after another while the file is made.
  int answered_meanwhile = 0;
  for (int i = 0; i < 100000 && !headed; ++i) {
    const Reply sites = Get(port, "/api/v1/sites");
    EXPECT_EQ(sites.status, 200) << sites.body;
    if (!headed) ++answered_meanwhile;
  }
  exporter.join();
  ASSERT_FALSE(export_ec) << export_ec.message();
  ASSERT_EQ(export_status, 200);
  EXPECT_GT(export_bytes, kFrames * 2000);
  // Before, a request that came in once the export had begun waited for it:
  // one answer at most slipped in, one that arrived just before it.
  EXPECT_GE(answered_meanwhile, 5) << "requests were not answered while the export's file was made";
}

// CPU seconds a process has used (utime + stime from /proc).
double CpuSeconds(pid_t pid) {
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
  std::istringstream fields(text.substr(text.rfind(')') + 2));
  std::string f;
  long utime = 0, stime = 0;
  for (int i = 3; i <= 15 && fields >> f; ++i) {
    if (i == 14) utime = std::stol(f);
    if (i == 15) stime = std::stol(f);
  }
  return static_cast<double>(utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// At its descriptor limit the server pauses accepting instead of spinning,
// and serves again as soon as descriptors are free.
TEST_F(AgentProtocolTest, OutOfDescriptorsTheServerPausesInsteadOfSpinning) {
#if defined(__SANITIZE_ADDRESS__)
  // UBSan's vptr check probes memory through a pipe(): with no descriptor
  // left it reports every virtual call (even ec.message()) as invalid and
  // aborts. The release build runs this test.
  GTEST_SKIP() << "the sanitizer runtimes need free file descriptors of their own";
#endif
  Process server = Process::Start({"/usr/bin/prlimit", "--nofile=64:64", SONOMAP_SERVER, "--db", Path("p.db"), "--listen",
                                   "127.0.0.1:0", "--max-connections-per-address", "1000"});
  ASSERT_TRUE(server.WaitFor("listening on http://127.0.0.1:")) << server.text;
  ASSERT_TRUE(server.WaitFor("\n"));
  const uint16_t port = Port(server);
  boost::asio::io_context io;
  std::vector<std::unique_ptr<tcp::socket>> idle;
  for (int i = 0; i < 100; ++i) {
    auto s = std::make_unique<tcp::socket>(io);
    boost::system::error_code ec;
    s->connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), port), ec);
    if (!ec) idle.push_back(std::move(s));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const double before = CpuSeconds(server.pid);
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const double used = CpuSeconds(server.pid) - before;
  EXPECT_LT(used, 0.3) << "CPU seconds in 2 s at the descriptor limit";
  EXPECT_TRUE(server.WaitFor("pausing accepts", 5)) << server.text;
  idle.resize(10);  // frees 90 descriptors in the server once it sees the closes
  Reply health;
  for (int i = 0; i < 50 && health.status != 200; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    try {
      health = Get(port, "/api/v1/health");
    } catch (const std::exception&) {
    }
  }
  EXPECT_EQ(health.status, 200);
}

// The intensity engine runs live on the frames of a real agent; its sources
// come back over REST. (Their accuracy is measured by the report; here the
// wiring and the answer's form.)
// A session frame by frame for the viewer's timeline: every frame (or
// every n-th), its time, the robot's pose and its DoA peaks as world rays.
// And the site's fused sources as they stood along it.
// room-1src's one source is heard: the strongest peak of a frame points at
// it from the robot within 10 degrees in more than half the frames (a
// direction drawn at random would, one time in 18; the rest are the room's
// reflections).
TEST_F(AgentProtocolTest, ASessionsTimelineFrameByFrame) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  Process agent = Process::Start({SONOMAP_AGENT, "simulate", "--quiet", "--scenario", "robot_agent/scenarios/room-1src.json",
                                  "--duration", "8", "--methods", "srp,music", "--server", "ws://127.0.0.1:" + std::to_string(port),
                                  "--site", "room", "--robot", "r1", "--spool", Path("spool.db")});
  ASSERT_EQ(agent.Wait(), 0) << agent.text;
  const Reply reply = Get(port, "/api/v1/sessions/1/timeline?method=music");
  ASSERT_EQ(reply.status, 200) << reply.body;
  const json::object timeline = json::parse(reply.body).as_object();
  const json::array& frames = timeline.at("frames").as_array();
  const auto session = json::parse(Get(port, "/api/v1/sessions/1").body);
  EXPECT_EQ(timeline.at("method"), "music");
  EXPECT_EQ(timeline.at("frame_count"), session.at("frame_count"));
  ASSERT_EQ(static_cast<int64_t>(frames.size()), session.at("frame_count").to_number<int64_t>());
  EXPECT_EQ(frames.front().at("t_s").to_number<double>(), 0.0);
  EXPECT_NEAR(frames.back().at("t_s").to_number<double>(), timeline.at("duration_s").to_number<double>(), 1e-9);
  EXPECT_GT(timeline.at("duration_s").to_number<double>(), 7.0);
  std::ifstream file("robot_agent/scenarios/room-1src.json");
  const json::value scenario = json::parse(std::string(std::istreambuf_iterator<char>(file), {}));
  const double sx = scenario.at("sources").at(0).at("position").at(0).to_number<double>();
  const double sy = scenario.at("sources").at(0).at("position").at(1).to_number<double>();
  int aimed = 0, with_peaks = 0;
  for (const auto& f : frames) {
    const auto& peaks = f.at("peaks").as_array();
    if (peaks.empty()) continue;
    ++with_peaks;
    const double azimuth = peaks.at(0).at("azimuth_deg").to_number<double>();
    ASSERT_TRUE(azimuth >= 0 && azimuth < 360) << azimuth;
    const double towards = 180 / M_PI * std::atan2(sy - f.at("y").to_number<double>(), sx - f.at("x").to_number<double>());
    if (std::abs(std::remainder(azimuth - towards, 360.0)) < 10) ++aimed;
  }
  EXPECT_GT(with_peaks, static_cast<int>(frames.size()) / 2);
  EXPECT_GT(aimed, with_peaks / 2) << aimed << " of " << with_peaks << " frames' strongest peaks point at the source";
  // The site's fused sources along the session: the map at its first frame
  // (nothing heard yet) and at its end, which is the site's answer now.
  const json::array& history = timeline.at("sources_history").as_array();
  ASSERT_GE(history.size(), 2u) << reply.body.substr(0, 2000);
  EXPECT_EQ(history.front().at("from_seq"), frames.front().at("seq"));
  EXPECT_EQ(history.front().at("t_s").to_number<double>(), 0.0);
  EXPECT_EQ(history.back().at("from_seq"), frames.back().at("seq"));
  const json::array now = json::parse(Get(port, "/api/v1/sites/room/sources").body).as_array();
  const json::array& then = history.back().at("sources").as_array();
  ASSERT_FALSE(now.empty());
  ASSERT_EQ(then.size(), now.size());
  for (size_t i = 0; i < now.size(); ++i)
    for (const char* field : {"id", "x", "y", "confidence", "level_db", "placement"}) EXPECT_EQ(then[i].at(field), now[i].at(field)) << field;
  EXPECT_LT(history.front().at("sources").as_array().size(), now.size());
  // Every n-th frame when asked for fewer.
  const auto few = json::parse(Get(port, "/api/v1/sessions/1/timeline?max_frames=10").body);
  EXPECT_LE(few.at("frames").as_array().size(), 10u);
  EXPECT_EQ(few.at("every_nth_frame").to_number<int64_t>(), (static_cast<int64_t>(frames.size()) + 9) / 10);
  EXPECT_EQ(few.at("method"), "srp");  // the session's first method
  EXPECT_EQ(json::parse(Get(port, "/api/v1/sessions/1/timeline?max_frames=1").body).at("error"),
            "max_frames: expected an integer in 2..20000, got \"1\"");
  EXPECT_EQ(std::string(json::parse(Get(port, "/api/v1/sessions/1/timeline?method=loud").body).at("error").as_string()).substr(0, 8), "method: ");
  EXPECT_EQ(Get(port, "/api/v1/sessions/9/timeline").status, 404);
  EXPECT_EQ(json::parse(Get(port, "/api/v1/sessions/1/timeline?min_confidence=2").body).at("error"),
            "min_confidence: expected a number in [0, 1], got \"2\"");
  // Every fused source, the doubtful too, when asked.
  const auto all = json::parse(Get(port, "/api/v1/sessions/1/timeline?min_confidence=0").body);
  EXPECT_GE(all.at("sources_history").as_array().back().at("sources").as_array().size(), now.size());
}

TEST_F(AgentProtocolTest, IntensitySourcesOverRest) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  Process agent = Process::Start({SONOMAP_AGENT, "simulate", "--quiet", "--scenario", "robot_agent/scenarios/room-1src.json",
                                  "--duration", "12", "--server", "ws://127.0.0.1:" + std::to_string(port), "--site", "room",
                                  "--robot", "r1", "--spool", Path("spool.db")});
  ASSERT_EQ(agent.Wait(), 0) << agent.text;
  const Reply reply = Get(port, "/api/v1/sites/room/sources?method=intensity");
  ASSERT_EQ(reply.status, 200) << reply.body;
  const json::array sources = json::parse(reply.body).as_array();
  ASSERT_FALSE(sources.empty());
  double previous = std::numeric_limits<double>::infinity();
  for (const auto& v : sources) {
    const auto& s = v.as_object();
    EXPECT_EQ(s.at("method"), "intensity");
    EXPECT_EQ(s.at("sectors").as_array().size(), 6u);
    const double level = s.at("level_db").to_number<double>();
    EXPECT_LE(level, previous);  // strongest first
    // dB SPL re 1 m in the band the scans integrated (the agent's default 1-5 kHz, to its bins).
    EXPECT_EQ(std::string(s.at("level_unit").as_string()).substr(0, 15), "dB SPL re 1 m, ");
    EXPECT_NEAR(s.at("level_band").at("min_hz").to_number<double>(), 1000, 50);
    EXPECT_NEAR(s.at("level_band").at("max_hz").to_number<double>(), 5000, 50);
    const double direction = s.at("direction_deg").to_number<double>();
    EXPECT_TRUE(direction >= 0 && direction < 360) << direction;  // one angle convention
    previous = level;
  }
  const Reply far = Get(port, "/api/v1/sites/room/sources?bbox=100,100,101,101");
  EXPECT_EQ(far.body, "[]\n");
  EXPECT_EQ(Get(port, "/api/v1/sites/room/sources?method=music").status, 400);
  EXPECT_EQ(Get(port, "/api/v1/sites/room/sources?bbox=1,2").status, 400);
  EXPECT_EQ(Get(port, "/api/v1/sites/room/sources?colour=red").status, 400);
}

// A site whose frames carry only the SRP scan: the ray engines have no
// input (each says so), and the intensity engine's sources are the fused
// answer's, with the confidence of what intensity finds, not of what every
// ray engine missed (before: the on-wall source B, 0.14, was left out).
TEST_F(AgentProtocolTest, AFusedAnswerFromTheOneEngineWithInput) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  // Twice round: once round, B's support is within 1 % of K_min (about 100
  // updates), where the last millimetre of a range decides whether it is
  // listed; twice round it has about 200.
  std::ifstream in("robot_agent/scenarios/room7x4-onwall-2src.json");
  json::value scenario = json::parse(std::string(std::istreambuf_iterator<char>(in), {}));
  scenario.at("robot").as_object()["loops"] = 2;
  std::ofstream(Path("onwall-twice.json")) << json::serialize(scenario);
  Process agent = Process::Start({SONOMAP_AGENT, "simulate", "--quiet", "--scenario", Path("onwall-twice.json"), "--methods", "srp",
                                  "--server", "ws://127.0.0.1:" + std::to_string(port), "--site", "onwall", "--robot", "r1",
                                  "--spool", Path("spool.db")});
  ASSERT_EQ(agent.Wait(), 0) << agent.text;
  EXPECT_EQ(Get(port, "/api/v1/sites/onwall/sources?method=raytrace").status, 404);  // "no raytrace map: ..."
  // Its picture answers as its sources do: no map to draw, and why.
  const Reply png = Get(port, "/api/v1/sites/onwall/layers/raytrace.png");
  EXPECT_EQ(png.status, 404);
  EXPECT_EQ(json::parse(png.body).at("error"), json::parse(Get(port, "/api/v1/sites/onwall/sources?method=raytrace").body).at("error"));
  EXPECT_EQ(Get(port, "/api/v1/sites/onwall/layers/intensity.png").status, 200);
  for (const std::string query : {"", "?session=1"}) {
    const Reply reply = Get(port, "/api/v1/sites/onwall/sources" + query);
    ASSERT_EQ(reply.status, 200) << reply.body;
    const json::array sources = json::parse(reply.body).as_array();
    // The scenario's two machines: A free-standing at (6.85, 2.0), B on the wall at (2.0, 3.85).
    for (const auto& [x, y] : {std::pair{6.85, 2.0}, std::pair{2.0, 3.85}}) {
      const auto near = std::find_if(sources.begin(), sources.end(), [&](const json::value& v) {
        return std::hypot(v.at("x").to_number<double>() - x, v.at("y").to_number<double>() - y) <= 0.5;
      });
      ASSERT_NE(near, sources.end()) << "no fused source near (" << x << ", " << y << ")" << query << ": " << reply.body;
      EXPECT_EQ(near->at("engines"), json::array{"intensity"});
    }
  }
}


// Issue 21, part 1: `sonomap-agent sources` runs the server's engines on the
// frames files of two sessions and writes what REST answers for them, byte
// for byte: every engine's source list (with the sessions that heard each),
// each session's, the changes from one to the other and the map picture. The frames go to the server and to the files at once.
TEST_F(AgentProtocolTest, OfflineSourcesEqualRestByteForByte) {
  Process server = StartServer();
  const uint16_t port = Port(server);
  std::vector<std::string> files;
  for (const char* seed : {"1", "2"}) {
    files.push_back(Path(std::string("session") + seed + ".frames"));
    Process agent = Process::Start({SONOMAP_AGENT, "simulate", "--quiet", "--scenario", "robot_agent/scenarios/room-1src.json",
                                    "--duration", "12", "--seed", seed, "--out", files.back(), "--server",
                                    "ws://127.0.0.1:" + std::to_string(port), "--site", "room", "--robot", "r1", "--spool",
                                    Path("spool.db")});
    ASSERT_EQ(agent.Wait(), 0) << agent.text;
  }
  // The feed maps after the agents end: wait (bounded) until it has caught
  // up with both sessions' ends.
  bool caught_up = false;
  for (int i = 0; i < 600 && !caught_up; ++i) {
    const std::string sessions = Get(port, "/api/v1/sites/room/sessions").body;
    const std::string metrics = Get(port, "/metrics").body;
    caught_up = metrics.find("sonomap_map_site_behind{site=\"room\"} 0\n") != std::string::npos &&
                sessions.find("\"open\"") == std::string::npos && sessions.find("\"id\":2") != std::string::npos;
    if (!caught_up) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(caught_up) << Get(port, "/api/v1/sites/room/sessions").body;

  std::vector<std::string> words = {SONOMAP_AGENT, "sources"};
  words.insert(words.end(), files.begin(), files.end());
  for (const char* w : {"--out", "", "--site", "room", "--robot", "r1", "--quiet"}) words.push_back(w);
  words[words.size() - 6] = Path("offline");
  Process offline = Process::Start(words);
  ASSERT_EQ(offline.Wait(), 0) << offline.text;
  const auto read = [&](const std::string& name) {
    std::ifstream in(Path("offline/" + name), std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  size_t sources = 0;
  for (const char* method : {"intensity", "raytrace", "raytrace_plain", "triangulation", "fused"}) {
    const Reply rest = Get(port, std::string("/api/v1/sites/room/sources?method=") + method);
    ASSERT_EQ(rest.status, 200) << method << ": " << rest.body;
    EXPECT_EQ(read(std::string(method) + ".sources.json"), rest.body) << method;
    sources += json::parse(rest.body).as_array().size();
    for (const char* session : {"1", "2"}) {
      const Reply heard = Get(port, std::string("/api/v1/sites/room/sources?method=") + method + "&session=" + session);
      ASSERT_EQ(heard.status, 200) << method << ": " << heard.body;
      EXPECT_EQ(read(std::string(method) + ".session-" + session + ".sources.json"), heard.body) << method << " " << session;
    }
    const Reply changes = Get(port, std::string("/api/v1/sites/room/changes?method=") + method + "&from_session=1&to_session=2");
    ASSERT_EQ(changes.status, 200) << method << ": " << changes.body;
    EXPECT_EQ(read(std::string(method) + ".changes-1-2.json"), changes.body) << method;
    if (std::string(method) == "fused") continue;  // no layer of its own
    const Reply png = Get(port, std::string("/api/v1/sites/room/layers/") + method + ".png");
    ASSERT_EQ(png.status, 200) << method;
    EXPECT_TRUE(read(std::string(method) + ".png") == png.body) << method << ": the pictures differ";
  }
  EXPECT_GT(sources, 0u);  // the comparison is of lists that hold something
  EXPECT_NE(read("intensity.sources.json").find("\"first_session\":1"), std::string::npos) << read("intensity.sources.json");
  // No method: the fused answer.
  EXPECT_EQ(Get(port, "/api/v1/sites/room/sources").body, read("fused.sources.json"));
  EXPECT_EQ(Get(port, "/api/v1/sites/room/sources?min_confidence=0").body, read("fused.candidates.json"));
  EXPECT_NE(read("fused.candidates.json").find("\"placement\":"), std::string::npos) << read("fused.candidates.json");
}


// A viewer on /ws/viewer, blocking calls; `receive_buffer` shrinks its
// socket's buffer (a slow reader's backlog then stays on the server).
class TestViewer {
 public:
  explicit TestViewer(uint16_t port, int receive_buffer = 0) : ws_(io_) {
    auto& socket = beast::get_lowest_layer(ws_).socket();
    socket.open(tcp::v4());
    if (receive_buffer) socket.set_option(boost::asio::socket_base::receive_buffer_size(receive_buffer));
    beast::get_lowest_layer(ws_).expires_after(std::chrono::seconds(10));
    beast::get_lowest_layer(ws_).connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), port));
    ws_.handshake("127.0.0.1", "/ws/viewer");
    beast::get_lowest_layer(ws_).expires_never();
    ws_.binary(true);
  }
  void Subscribe(const std::string& site, const std::string& engine = "", const std::string& layer = "") {
    v1::ViewerRequest r;
    r.mutable_subscribe()->set_site(site);
    r.mutable_subscribe()->set_engine(engine);
    r.mutable_subscribe()->set_layer(layer);
    ws_.write(boost::asio::buffer(r.SerializeAsString()));
  }
  // A Subscribe that may find the connection gone; false then.
  bool TrySubscribe(const std::string& site) {
    v1::ViewerRequest r;
    r.mutable_subscribe()->set_site(site);
    beast::error_code ec;
    ws_.write(boost::asio::buffer(r.SerializeAsString()), ec);
    return !ec;
  }
  void SendRaw(const std::string& bytes) { ws_.write(boost::asio::buffer(bytes)); }
  // The next message; nothing when the channel ended or `timeout_s` passed
  // (last_error() tells which; the connection is closed after either).
  std::optional<v1::ViewerMessage> Receive(int timeout_s = 10) {
    beast::flat_buffer buffer;
    last_error_ = ReadWithin(ws_, io_, buffer, std::chrono::seconds(timeout_s));
    if (last_error_) return std::nullopt;
    v1::ViewerMessage m;
    EXPECT_TRUE(m.ParseFromArray(buffer.data().data(), static_cast<int>(buffer.size())));
    return m;
  }
  websocket::close_reason CloseReason() const { return ws_.reason(); }
  beast::error_code last_error() const { return last_error_; }

 private:
  boost::asio::io_context io_;
  websocket::stream<beast::tcp_stream> ws_;
  beast::error_code last_error_;
};

// A Hello whose site map is 20 m x 20 m at 5 cm: snapshots of 160 kB and more.
v1::AgentMessage HelloWithLargeMap(const std::string& robot) {
  v1::AgentMessage hello = HelloMessage(robot);
  auto& map = *hello.mutable_hello()->mutable_prior_map();
  map.set_width(400);
  map.set_height(400);
  map.set_cells(std::string(400 * 400, '\0'));
  return hello;
}

// A site's snapshot larger than --viewer-queue-bytes (the map alone is
// 160 kB here): the viewer gets it, since a snapshot is bounded by
// --max-map-cells and not by the queue, which is for what falls behind.
TEST_F(AgentProtocolTest, ASnapshotLargerThanTheViewerQueueIsSent) {
  Process server = StartServer({"--viewer-queue-bytes", "65536"});
  const uint16_t port = Port(server);
  TestAgent agent(port);
  agent.Send(HelloWithLargeMap("r1"));
  const auto welcome = agent.Receive();
  ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "closed");
  TestViewer viewer(port);
  viewer.Subscribe("lab");
  const auto snapshot = viewer.Receive();
  ASSERT_TRUE(snapshot && snapshot->has_snapshot()) << (snapshot ? snapshot->DebugString() : "closed");
  EXPECT_EQ(snapshot->snapshot().prior_map().width(), 400u);
  EXPECT_NE(Get(port, "/metrics").body.find("sonomap_slow_viewers_closed_total 0\n"), std::string::npos);
}

// The live channel over a real socket: a snapshot of the site, the robot's
// poses as its frames are committed, a bad request answered and closed; and
// a viewer that does not read is told and closed, while the agent's frames
// are acknowledged and the other viewer served as before.
TEST_F(AgentProtocolTest, ViewerChannelAndASlowViewer) {
  Process server = StartServer({"--viewer-slow-timeout", "1", "--viewer-queue-bytes", "1000000"});
  const uint16_t port = Port(server);
  TestAgent agent(port);
  agent.Send(HelloWithLargeMap("r1"));
  const auto welcome = agent.Receive();
  ASSERT_TRUE(welcome && welcome->has_welcome()) << (welcome ? welcome->DebugString() : "closed");

  TestViewer viewer(port);
  viewer.Subscribe("lab");
  auto snapshot = viewer.Receive();
  ASSERT_TRUE(snapshot && snapshot->has_snapshot()) << (snapshot ? snapshot->DebugString() : "closed");
  EXPECT_EQ(snapshot->snapshot().prior_map().width(), 400u);
  EXPECT_EQ(snapshot->snapshot().layer().engine(), "intensity");
  EXPECT_EQ(snapshot->snapshot().engines_size(), 4);

  // A viewer that asks for snapshots of 160 kB and never reads them.
  TestViewer slow(port, 4096);
  for (int i = 0; i < 40; ++i) slow.Subscribe("lab");

  for (uint64_t seq = 1; seq <= 100; ++seq) agent.Send(FrameMessage(seq));
  ASSERT_TRUE(agent.AwaitAck(100));  // ingest goes on
  // The other viewer sees the robot up to its last frame.
  bool robot_seen = false;
  while (auto m = viewer.Receive(5)) {
    if (m->has_robots() && m->robots().robots_size() == 1 && m->robots().robots(0).seq() == 100) {
      EXPECT_EQ(m->robots().robots(0).robot(), "r1");
      EXPECT_TRUE(m->robots().robots(0).live());
      robot_seen = true;
      break;
    }
  }
  EXPECT_TRUE(robot_seen);
  // The kernel takes a few MB before a write blocks (the send buffer grows up
  // to net.ipv4.tcp_wmem's maximum), and snapshots that wait are replaced by
  // the newest: how many of the 40 were written depends on the machine's
  // pace. So the slow one goes on asking, as a stuck browser tab's retries
  // would, until a write has stood for the 1 s of --viewer-slow-timeout.
  std::string metrics;
  for (int i = 0; i < 600; ++i) {  // 60 s at most
    if (i % 5 == 0) {
      metrics = Get(port, "/metrics").body;
      if (metrics.find("sonomap_slow_viewers_closed_total 0\n") == std::string::npos) break;
    }
    if (!slow.TrySubscribe("lab")) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  metrics = MetricsWhen(port, "sonomap_slow_viewers_closed_total 1\n", "");
  EXPECT_NE(metrics.find("sonomap_slow_viewers_closed_total 1\n"), std::string::npos) << metrics;
  // The slow one, reading at last, gets what the sockets held and then finds
  // its channel ended: closed or cut by the server, not left open.
  int read = 0;
  while (slow.Receive(10) && read < 1000) ++read;
  EXPECT_NE(slow.last_error(), beast::error::timeout) << "after " << read << " messages";

  // A request that is not a ViewerRequest: a status saying so, then the close.
  TestViewer bad(port);
  bad.SendRaw("not a protobuf");
  const auto status = bad.Receive();
  ASSERT_TRUE(status && status->has_status());
  EXPECT_EQ(status->status().level(), v1::ServerStatus::CLOSING);
  EXPECT_FALSE(bad.Receive());
  EXPECT_EQ(bad.CloseReason().code, websocket::close_code::policy_error);
  // An unknown site: told, and the channel stays open for another try.
  viewer.Subscribe("nowhere");
  std::optional<v1::ViewerMessage> refusal;
  while ((refusal = viewer.Receive(5)) && !refusal->has_status()) {
  }
  ASSERT_TRUE(refusal);
  EXPECT_EQ(refusal->status().message(), "site \"nowhere\": no such site");
}
}  // namespace
