// sonomap-server as a process: real socket, real HTTP, real SQLite file.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/json.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "server/storage/repository.h"

namespace {

namespace fs = std::filesystem;
namespace beast = boost::beast;
namespace http = beast::http;
namespace json = boost::json;
using tcp = boost::asio::ip::tcp;

// A child process with its stdout and stderr read into strings.
struct Process {
  pid_t pid = -1;
  int out = -1;  // stdout+stderr pipe
  std::string text;

  static Process Start(const std::vector<std::string>& args) {
    int fds[2];
    EXPECT_EQ(pipe(fds), 0);
    Process p;
    p.pid = fork();
    if (p.pid == 0) {
      dup2(fds[1], 1);
      dup2(fds[1], 2);
      close(fds[0]);
      std::vector<char*> argv;
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(fds[1]);
    p.out = fds[0];
    return p;
  }
  // Reads until `needle` shows up or the deadline passes (bounded wait).
  bool WaitFor(const std::string& needle, double seconds = 10) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (text.find(needle) == std::string::npos && std::chrono::steady_clock::now() < deadline) {
      fd_set set;
      FD_ZERO(&set);
      FD_SET(out, &set);
      timeval tv{0, 100000};
      if (select(out + 1, &set, nullptr, nullptr, &tv) > 0) {
        char buf[4096];
        const ssize_t n = read(out, buf, sizeof buf);
        if (n <= 0) break;
        text.append(buf, static_cast<size_t>(n));
      }
    }
    return text.find(needle) != std::string::npos;
  }
  // Waits (bounded) for the exit code; -1 if it did not exit.
  int Wait(double seconds = 10) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (waitpid(pid, &status, WNOHANG) == pid) {
        WaitFor("\x01", 0.2);  // drain what is left
        pid = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1;
  }
  ~Process() {
    if (pid > 0) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
    if (out >= 0) close(out);
  }
};

struct Reply {
  int status = 0;
  std::string body;
};

Reply Get(uint16_t port, const std::string& target, const std::string& token = "", http::verb verb = http::verb::get) {
  boost::asio::io_context io;
  beast::tcp_stream stream(io);
  stream.expires_after(std::chrono::seconds(10));
  stream.connect(tcp::endpoint(boost::asio::ip::make_address("127.0.0.1"), port));
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, "127.0.0.1");
  if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
  http::write(stream, req);
  beast::flat_buffer buffer;
  http::response<http::string_body> res;
  http::read(stream, buffer, res);
  beast::error_code ec;
  stream.socket().shutdown(tcp::socket::shutdown_both, ec);
  return {static_cast<int>(res.result_int()), res.body()};
}

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("sonomap_server_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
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

TEST_F(ServerTest, TokensAreRequiredWithAuth) {
  std::ofstream(Path("auth")) << "# tokens\nviewer-token-0123456789 viewer\nagent-token-0123456789 agent r1\n";
  Process server = Process::Start({SONOMAP_SERVER, "--db", Path("a.db"), "--listen", "127.0.0.1:0", "--auth", Path("auth")});
  ASSERT_TRUE(server.WaitFor("listening on")) << server.text;
  ASSERT_TRUE(server.WaitFor("\n"));
  const uint16_t port = Port(server);
  EXPECT_EQ(Get(port, "/api/v1/health").status, 401);
  EXPECT_EQ(Get(port, "/api/v1/health", "wrong-token-0123456789").status, 401);
  EXPECT_EQ(Get(port, "/api/v1/health", "agent-token-0123456789").status, 401);
  EXPECT_EQ(Get(port, "/api/v1/health", "viewer-token-0123456789").status, 200);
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
}

}  // namespace
