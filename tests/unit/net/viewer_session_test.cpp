// The viewer WebSocket session's own logic and the sign-in sessions: no
// network needed (the publisher behind them is tests/unit/live/).
#include "server/net/viewer_session.h"

#include <gtest/gtest.h>

#include <thread>

#include "server/net/auth.h"

namespace sonomap::net {
namespace {

// A slow viewer's pending deltas merge into one: the latest value of each cell.
TEST(ViewerSessionTest, PendingDeltasMergeLatestValueWins) {
  auto patch = [](uint64_t version, std::vector<uint32_t> indices, std::vector<float> values, double received) {
    auto p = std::make_shared<live::LayerPatch>();
    p->engine = "intensity";
    p->layer = "max";
    p->version = version;
    p->indices = std::move(indices);
    p->values = std::move(values);
    p->newest_received_unix_ms = received;
    return std::shared_ptr<const live::LayerPatch>(p);
  };
  const live::LayerPatch merged = ViewerSession::Merge({patch(2, {1, 5, 9}, {1, 5, 9}, 100), patch(3, {5, 7}, {50, 70}, 300),
                                                  patch(4, {0, 9}, {0, std::nanf("")}, 200)});
  EXPECT_EQ(merged.version, 4u);
  EXPECT_EQ(merged.newest_received_unix_ms, 300);
  EXPECT_EQ(merged.indices, (std::vector<uint32_t>{0, 1, 5, 7, 9}));
  ASSERT_EQ(merged.values.size(), 5u);
  EXPECT_EQ(merged.values[2], 50);  // the later value
  EXPECT_TRUE(std::isnan(merged.values[4]));  // cleared later
  EXPECT_TRUE(ViewerSession::Merge({}).indices.empty());
}

TEST(LoginSessionsTest, RandomIdsThatExpireAndEnd) {
  LoginSessions logins(3600, 2);
  const std::string a = logins.Create({Role::kViewer, ""});
  const std::string b = logins.Create({Role::kAdmin, ""});
  EXPECT_EQ(a.size(), 64u);
  EXPECT_NE(a, b);
  EXPECT_EQ(logins.Check(a)->role, Role::kViewer);
  EXPECT_EQ(logins.Check(b)->role, Role::kAdmin);
  EXPECT_FALSE(logins.Check(""));
  EXPECT_FALSE(logins.Check(a.substr(1) + "0"));
  EXPECT_EQ(logins.Create({Role::kViewer, ""}), "");  // full: no more
  logins.Remove(a);
  EXPECT_FALSE(logins.Check(a));
  EXPECT_NE(logins.Create({Role::kViewer, ""}), "");  // room again
  LoginSessions expired(0, 2);
  EXPECT_FALSE(expired.Check(expired.Create({Role::kViewer, ""})));
  // Expired ones make room for new ones.
  expired.Create({Role::kViewer, ""});
  EXPECT_NE(expired.Create({Role::kViewer, ""}), "");
}

// Viewers cannot take the slots kept for admins.
TEST(LoginSessionsTest, ATenthOfTheSlotsIsKeptForAdmins) {
  LoginSessions logins(3600, 20);
  int viewers = 0;
  while (!logins.Create({Role::kViewer, ""}).empty()) ++viewers;
  EXPECT_EQ(viewers, 18);
  EXPECT_FALSE(logins.Create({Role::kAdmin, ""}).empty());
  EXPECT_FALSE(logins.Create({Role::kAdmin, ""}).empty());
  EXPECT_TRUE(logins.Create({Role::kAdmin, ""}).empty());  // now full
}

TEST(SignInThrottleTest, TenWrongThenWaitARightOneClears) {
  SignInThrottle throttle;
  for (int i = 0; i < SignInThrottle::kFreeFailures; ++i) {
    EXPECT_EQ(throttle.WaitSeconds("10.0.0.1"), 0);
    throttle.Failed("10.0.0.1");
  }
  EXPECT_GT(throttle.WaitSeconds("10.0.0.1"), 0);
  EXPECT_LE(throttle.WaitSeconds("10.0.0.1"), 60);
  EXPECT_EQ(throttle.WaitSeconds("10.0.0.2"), 0);  // per address
  throttle.Succeeded("10.0.0.1");
  EXPECT_EQ(throttle.WaitSeconds("10.0.0.1"), 0);
}

TEST(LoginSessionsTest, CookieHeaderValues) {
  EXPECT_EQ(CookieValue("sonomap_session=abc", "sonomap_session"), "abc");
  EXPECT_EQ(CookieValue("a=1; sonomap_session=abc ; b=2", "sonomap_session"), "abc");
  EXPECT_EQ(CookieValue("xsonomap_session=abc; sonomap_session=def", "sonomap_session"), "def");
  EXPECT_EQ(CookieValue("a=1", "sonomap_session"), "");
  EXPECT_EQ(CookieValue("", "sonomap_session"), "");
  EXPECT_EQ(CookieValue("sonomap_session", "sonomap_session"), "");
}

}  // namespace
}  // namespace sonomap::net
