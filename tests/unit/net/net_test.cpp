// Auth files and the registry of live sessions, without a network.

#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <thread>

#include "common/beast/write_queue.h"
#include "server/net/auth.h"
#include "server/net/peer_directory.h"
#include "server/net/request_checks.h"
#include "server/net/session_registry.h"
#include "server/net/static_files.h"
#include "tests/test_dir.h"

namespace sonomap::net {
namespace {

class AuthTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = ::sonomap::testing::FreshTestDir("auth"); }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  Result<Auth> Load(const std::string& text) {
    const auto path = (dir_ / "tokens").string();
    std::ofstream(path) << text;
    return Auth::Load(path);
  }
  std::string Error(const std::string& text) {
    auto a = Load(text);
    return a.ok() ? "(no error)" : a.message().substr(a.message().find("tokens: ") + 8);
  }
  std::filesystem::path dir_;
};

TEST_F(AuthTest, RolesRobotsAndComments) {
  auto auth = Load("# robots\n"
                   "3f9a1c0e7b2d4a6f agent robot-7   # may only speak for robot-7\n"
                   "   # an indented comment\n"
                   "\n"
                   "b81c44e0a9f3d2c1 viewer\n"
                   "0d7e2a5b9c1f4e83\tadmin#not-a-comment-start\n");
  ASSERT_FALSE(auth.ok());  // "admin#not..." is one word: not a role
  auth = Load("3f9a1c0e7b2d4a6f agent robot-7 # may only speak for robot-7\n"
              "   # an indented comment\n"
              "b81c44e0a9f3d2c1 viewer\n"
              "0d7e2a5b9c1f4e83 admin\n");
  ASSERT_TRUE(auth.ok()) << auth.message();
  EXPECT_TRUE(auth->enabled());
  const auto agent = auth->Check("3f9a1c0e7b2d4a6f");
  ASSERT_TRUE(agent);
  EXPECT_EQ(agent->role, Role::kAgent);
  EXPECT_EQ(agent->robot_id, "robot-7");  // not "#"
  EXPECT_EQ(auth->Check("b81c44e0a9f3d2c1")->role, Role::kViewer);
  EXPECT_EQ(auth->Check("0d7e2a5b9c1f4e83")->role, Role::kAdmin);
  EXPECT_FALSE(auth->Check("0d7e2a5b9c1f4e8"));   // a prefix
  EXPECT_FALSE(auth->Check("0d7e2a5b9c1f4e833"));  // longer
  EXPECT_FALSE(auth->Check(""));
}

TEST_F(AuthTest, BadLinesNameTheLine) {
  EXPECT_EQ(Error("short agent r1\n"), "line 1: a token needs at least 16 characters");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f agent\n"), "line 1: an agent token needs its robot id");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f king\n"), "line 1: role: expected agent, viewer or admin, got \"king\"");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f agent r1 r2\n"), "line 1: expected sites=NAME,... after the robot id, got \"r2\"");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f agent r1 sites=a r2\n"),
            "line 1: expected TOKEN ROLE [ROBOT_ID] [sites=NAME,...], got more: \"r2\"");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f agent sites=a\n"), "line 1: an agent token needs its robot id");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f agent r1 sites=\n"), "line 1: sites=: expected at least one site name");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f agent r1 sites=a,,b\n").substr(0, 40), "line 1: sites: expected names of 1-64 ch");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f agent r1 sites=a,../b\n").substr(0, 40), "line 1: sites: expected names of 1-64 ch");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f viewer r1\n"), "line 1: a viewer token takes no robot id or sites, got \"r1\"");
  EXPECT_EQ(Error("3f9a1c0e7b2d4a6f viewer\n3f9a1c0e7b2d4a6f admin\n"),
            "line 2: this token is already given on an earlier line");
  EXPECT_EQ(Error("# nothing\n"), "no tokens");
}

TEST_F(AuthTest, AgentTokensMayBeScopedToSites) {
  auto auth = Load("3f9a1c0e7b2d4a6f agent r1 sites=hall,lab-2\n"
                   "b81c44e0a9f3d2c1 agent r2\n");
  ASSERT_TRUE(auth.ok()) << auth.message();
  const auto scoped = auth->Check("3f9a1c0e7b2d4a6f");
  ASSERT_TRUE(scoped);
  EXPECT_EQ(scoped->sites, (std::vector<std::string>{"hall", "lab-2"}));
  EXPECT_TRUE(scoped->MayWriteSite("hall"));
  EXPECT_TRUE(scoped->MayWriteSite("lab-2"));
  EXPECT_FALSE(scoped->MayWriteSite("lab"));
  EXPECT_FALSE(scoped->MayWriteSite(""));
  EXPECT_TRUE(auth->Check("b81c44e0a9f3d2c1")->MayWriteSite("anything"));  // no sites=: any
}

// Shards' sign-ins: a cookie one server makes holds on another with the
// same token file, not with another file, not tampered with, not once its
// token has left the file; a logout ends it where it is given.
TEST_F(AuthTest, ASharedSignInHoldsOnEveryServerOfTheSameFile) {
  const std::string file = "b81c44e0a9f3d2c1 viewer\n0d7e2a5b9c1f4e83 admin\n";
  auto auth = Load(file);
  auto same = Load(file);
  ASSERT_TRUE(auth.ok() && same.ok());
  EXPECT_EQ(auth->file_key(), same->file_key());
  EXPECT_EQ(auth->file_key().size(), 64u);
  LoginSessions here(3600), there(3600);
  here.ShareAcrossShards(auth->file_key(), &*auth);
  there.ShareAcrossShards(same->file_key(), &*same);
  const std::string cookie = here.Create(Principal{Role::kViewer, ""}, "b81c44e0a9f3d2c1");
  EXPECT_EQ(cookie.substr(0, 3), "v1.");
  EXPECT_EQ(cookie.find("b81c44e0a9f3d2c1"), std::string::npos);  // the token's id, not the token
  ASSERT_TRUE(there.Check(cookie));
  EXPECT_EQ(there.Check(cookie)->role, Role::kViewer);
  std::string tampered = cookie;
  tampered[3] = tampered[3] == '9' ? '8' : '9';  // another expiry
  EXPECT_FALSE(there.Check(tampered));
  EXPECT_FALSE(there.Check(cookie.substr(0, cookie.size() - 1)));
  EXPECT_FALSE(there.Check("v1.9999999999." + Auth::TokenId("0d7e2a5b9c1f4e83") + "." + std::string(64, '0')));
  // A server of another file (another key) refuses it.
  auto other = Load("b81c44e0a9f3d2c1 viewer\n");
  ASSERT_TRUE(other.ok());
  LoginSessions elsewhere(3600);
  elsewhere.ShareAcrossShards(other->file_key(), &*other);
  EXPECT_FALSE(elsewhere.Check(cookie));
  // The same key, the token gone from the file: refused.
  auto without = Load("0d7e2a5b9c1f4e83 admin\n");
  ASSERT_TRUE(without.ok());
  LoginSessions revoked(3600);
  revoked.ShareAcrossShards(auth->file_key(), &*without);
  EXPECT_FALSE(revoked.Check(cookie));
  // Expired: a lifetime of 0 s.
  LoginSessions brief(0);
  brief.ShareAcrossShards(auth->file_key(), &*auth);
  EXPECT_FALSE(brief.Check(brief.Create(Principal{Role::kAdmin, ""}, "0d7e2a5b9c1f4e83")));
  // A logout here ends it here.
  here.Remove(cookie);
  EXPECT_FALSE(here.Check(cookie));
  EXPECT_TRUE(there.Check(cookie));
}

TEST(OpenAuthTest, WithoutAFileEveryoneIsAdmin) {
  const Auth open = Auth::Open();
  EXPECT_FALSE(open.enabled());
  EXPECT_EQ(open.Check("anything")->role, Role::kAdmin);
}

struct FakeSession {
  std::atomic<int> received{0};
  void Send(const std::shared_ptr<const std::string>&) { ++received; }
};

TEST(SessionRegistryTest, SendsToTheLiveSessionsOnly) {
  SessionRegistry<FakeSession> registry;
  auto a = std::make_shared<FakeSession>();
  auto b = std::make_shared<FakeSession>();
  registry.Join(a);
  registry.Join(b);
  EXPECT_EQ(registry.size(), 2u);
  const auto message = std::make_shared<const std::string>("delta");
  registry.SendToAll(message);
  EXPECT_EQ(a->received, 1);
  EXPECT_EQ(b->received, 1);
  // A session gone without leaving (its destructor has not run Leave yet)
  // is skipped, not dereferenced.
  FakeSession* raw_b = b.get();
  b.reset();
  registry.SendToAll(message);
  EXPECT_EQ(a->received, 2);
  EXPECT_EQ(registry.Live().size(), 1u);
  registry.Leave(raw_b);
  registry.Leave(a.get());
  EXPECT_EQ(registry.size(), 0u);
}

TEST(SessionRegistryTest, JoinLeaveAndSendFromManyThreads) {
  SessionRegistry<FakeSession> registry;
  auto keeper = std::make_shared<FakeSession>();
  registry.Join(keeper);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&] {
      for (int i = 0; i < 500; ++i) {
        auto s = std::make_shared<FakeSession>();
        registry.Join(s);
        registry.SendToAll(std::make_shared<const std::string>("x"));
        registry.Leave(s.get());
      }
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(registry.size(), 1u);
  EXPECT_EQ(keeper->received, 2000);
}

// Every way out of the web root, refused; what is inside, served.
TEST(QuerySiteTest, TheSiteParameterOfATarget) {
  EXPECT_EQ(QuerySite("/ws/agent?site=lab"), "lab");
  EXPECT_EQ(QuerySite("/ws/viewer?x=1&site=hall&y=2"), "hall");
  EXPECT_EQ(QuerySite("/ws/agent"), "");
  EXPECT_EQ(QuerySite("/ws/agent?website=lab"), "");  // a parameter named otherwise
  EXPECT_EQ(QuerySite("/ws/agent?site="), "");
}

TEST(ShardPeersTest, ParseOrNameTheBadPart) {
  auto peers = ParseShardPeers("s2=http://sonomap-s2:8080,s3=http://10.0.0.3:9000");
  ASSERT_TRUE(peers.ok()) << peers.message();
  ASSERT_EQ(peers->size(), 2u);
  EXPECT_EQ((*peers)[0].name, "s2");
  EXPECT_EQ((*peers)[0].url(), "http://sonomap-s2:8080");
  EXPECT_EQ((*peers)[1].host, "10.0.0.3");
  EXPECT_EQ((*peers)[1].port, 9000);
  // IPv6 in brackets, as --listen takes it: resolved without them, written with them.
  auto v6 = ParseShardPeers("s4=http://[::1]:8084");
  ASSERT_TRUE(v6.ok()) << v6.message();
  EXPECT_EQ((*v6)[0].host, "::1");
  EXPECT_EQ((*v6)[0].url(), "http://[::1]:8084");
  for (const auto& [text, says] : std::vector<std::pair<std::string, std::string>>{
           {"s2", "expected NAME=http://HOST:PORT, got \"s2\""},
           {"s2=https://h:1", "expected NAME=http://HOST:PORT, got \"s2=https://h:1\""},
           {"s2=http://h", "shard \"s2\": expected http://HOST:PORT"},
           {"s2=http://h:0", "port in [1, 65535]"},
           {"s2=http://h:8080/api", "got \"http://h:8080/api\""},
           {"../x=http://h:1", "a shard's name: \"../x\" is not"},
           {"s2=http://a:1,s2=http://b:2", "shard \"s2\" is named twice"},
           {"s2=http://a:1,", "got \"\""}}) {
    const auto parsed = ParseShardPeers(text);
    ASSERT_FALSE(parsed.ok()) << text;
    EXPECT_NE(parsed.message().find(says), std::string::npos) << text << ": " << parsed.message();
  }
}

TEST(StaticFilesTest, NothingOutsideTheRootIsReachable) {
  const auto base = ::sonomap::testing::FreshTestDir("web");
  namespace fs = std::filesystem;
  fs::create_directories(base / "web" / "sub");
  fs::create_directories(base / "web-private");
  std::ofstream(base / "web" / "index.html") << "<html>";
  std::ofstream(base / "web" / "sub" / "a.js") << "x";
  std::ofstream(base / "web-private" / "secret.txt") << "secret";
  std::ofstream(base / "outside.txt") << "secret";
  fs::create_symlink(base / "outside.txt", base / "web" / "link.txt");
  fs::create_directory_symlink(base / "web-private", base / "web" / "dirlink");
  const std::string root = fs::canonical(base / "web").string();
  using Kind = StaticTarget::Kind;
  struct Case {
    std::string target;
    Kind kind;
    int status;
  };
  const Case cases[] = {
      {"/", Kind::kFile, 200},
      {"/index.html?v=3", Kind::kFile, 200},
      {"/sub/a.js", Kind::kFile, 200},
      {"/sub", Kind::kRedirect, 301},               // a folder without its slash
      {"/sub/", Kind::kError, 404},                  // no index.html there
      {"-private/secret.txt", Kind::kError, 400},    // no leading '/': was <root>-private/secret.txt
      {"/../outside.txt", Kind::kError, 400},
      {"/sub/../../outside.txt", Kind::kError, 400},
      {"/%2e%2e/outside.txt", Kind::kError, 400},
      {"/..\\outside.txt", Kind::kError, 400},
      {"/link.txt", Kind::kError, 404},              // a symlink out of the root
      {"/dirlink/secret.txt", Kind::kError, 404},
      {"//etc/passwd", Kind::kError, 404},
      {"/nothing", Kind::kError, 404},
  };
  for (const auto& c : cases) {
    const StaticTarget t = ResolveStaticTarget(root, c.target);
    EXPECT_EQ(t.kind, c.kind) << c.target << " -> " << t.path << t.message;
    EXPECT_EQ(t.status, c.status) << c.target;
    if (t.kind == Kind::kFile) {
      EXPECT_EQ(t.path.rfind(root + "/", 0), 0u) << c.target;
    }
  }
  EXPECT_EQ(ResolveStaticTarget(root, "/sub").path, "/sub/");
  // Never "//sub/": a browser reads a Location starting "//" as another host.
  EXPECT_EQ(ResolveStaticTarget(root, "//sub").path, "/sub/");
  EXPECT_EQ(ResolveStaticTarget(root, "///sub").path, "/sub/");
  fs::remove_all(base);
}

// One write in flight, in order; a connection still being set up (the
// caller not starting) holds what is pushed; a failed write stops writing.
TEST(WriteQueueTest, OneWriteInFlightInOrder) {
  WriteQueue<std::string> q;
  EXPECT_TRUE(q.idle());
  EXPECT_FALSE(q.StartWrite());  // nothing waits
  q.Push("a");
  q.Push("b");
  EXPECT_EQ(q.size(), 2u);
  ASSERT_TRUE(q.StartWrite());
  EXPECT_EQ(q.front(), "a");
  q.Push("c");
  EXPECT_FALSE(q.StartWrite());  // "a" is in flight
  q.Written();
  ASSERT_TRUE(q.StartWrite());
  EXPECT_EQ(q.front(), "b");
  q.Abandon();  // the write failed
  EXPECT_FALSE(q.writing());
  EXPECT_EQ(q.size(), 2u);  // b and c stay
  ASSERT_TRUE(q.StartWrite());
  q.Written();
  ASSERT_TRUE(q.StartWrite());
  EXPECT_EQ(q.front(), "c");
  EXPECT_FALSE(q.idle());
  q.Written();
  EXPECT_TRUE(q.idle());
}

}  // namespace
}  // namespace sonomap::net
