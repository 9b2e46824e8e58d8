#include <gtest/gtest.h>

#include <random>

#include "wire/map_conversions.h"
#include "proto/sonomap/v1/agent.pb.h"

namespace sonomap {
namespace {

TEST(ProtoRoundTripTest, Pose2) {
  const Pose2 pose{1.25, -3.5, 0.75};
  const Pose2 back = FromProto(ToProto(pose));
  EXPECT_EQ(back.x, pose.x);
  EXPECT_EQ(back.y, pose.y);
  EXPECT_EQ(back.theta, pose.theta);
}

TEST(ProtoRoundTripTest, OccupancyGridThroughBytes) {
  OccupancyGrid grid(31, 17, 0.05, {-0.5, 2.0});
  std::mt19937 rng(3);
  const Cell values[] = {Cell::kFree, Cell::kOccupied, Cell::kUnknown};
  for (int y = 0; y < grid.height(); ++y)
    for (int x = 0; x < grid.width(); ++x) grid.set({x, y}, values[rng() % 3]);
  std::string wire;
  ASSERT_TRUE(ToProto(grid).SerializeToString(&wire));
  v1::OccupancyGridMap parsed;
  ASSERT_TRUE(parsed.ParseFromString(wire));
  const auto back = FromProto(parsed);
  ASSERT_TRUE(back.ok()) << back.message();
  EXPECT_EQ(*back, grid);
}

TEST(ProtoRoundTripTest, GridFromProtoRejectsBadInput) {
  v1::OccupancyGridMap m = ToProto(OccupancyGrid(4, 4, 0.1, {0, 0}, Cell::kFree));
  m.set_cells(m.cells().substr(1));
  auto r = FromProto(m);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.message(), "prior_map.cells: expected width*height = 16 bytes, got 15");
  m = ToProto(OccupancyGrid(4, 4, 0.1, {0, 0}, Cell::kFree));
  (*m.mutable_cells())[5] = 42;
  r = FromProto(m);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.message(), "prior_map.cells[5]: expected 0, 100 or 255, got 42");
  m.set_resolution(-1);
  EXPECT_FALSE(FromProto(m).ok());
}

TEST(ProtoRoundTripTest, FrameEnvelopeSurvivesTheWire) {
  v1::AgentMessage msg;
  v1::Frame& frame = *msg.mutable_frame();
  frame.set_seq(42);
  frame.set_time_unix_ns(1'700'000'000'123'456'789);
  *frame.mutable_pose()->mutable_pose() = ToProto(Pose2{1, 2, 0.5});
  for (int i = 0; i < 9; ++i) frame.mutable_pose()->add_covariance(i == 0 || i == 4 || i == 8 ? 0.01 : 0);
  auto& audio = *frame.add_audio_scans();
  audio.set_method(v1::DOA_METHOD_SRP);
  audio.set_unit(v1::SCAN_POWER_UNIT_MEAN_SQUARE_PA2);
  for (int i = 0; i < 360; ++i) audio.add_powers(static_cast<float>(i) * 1e-4f);
  auto& laser = *frame.add_lasers();
  laser.set_name("front");
  for (int i = 0; i < 1080; ++i) laser.add_ranges(i == 7 ? std::numeric_limits<float>::infinity() : 2.0f);

  std::string wire;
  ASSERT_TRUE(msg.SerializeToString(&wire));
  v1::AgentMessage back;
  ASSERT_TRUE(back.ParseFromString(wire));
  ASSERT_EQ(back.body_case(), v1::AgentMessage::kFrame);
  EXPECT_EQ(back.frame().seq(), 42u);
  EXPECT_EQ(back.frame().time_unix_ns(), 1'700'000'000'123'456'789);
  EXPECT_EQ(back.frame().audio_scans(0).powers_size(), 360);
  EXPECT_TRUE(std::isinf(back.frame().lasers(0).ranges(7)));
  EXPECT_EQ(back.SerializeAsString(), wire);
}

}  // namespace
}  // namespace sonomap
