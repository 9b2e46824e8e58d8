#include "robot_agent/sim/simulated_source.h"

namespace sonomap::sim {
namespace {

class SimulatedSource : public seams::SensorSource {
 public:
  explicit SimulatedSource(std::unique_ptr<Simulator> sim) : sim_(std::move(sim)) {
    const auto& s = sim_->scenario();
    setup_.name = s.name;
    setup_.description = "simulate " + s.name + " (seed " + std::to_string(sim_->seed()) + ")";
    setup_.array = s.robot.array;
    setup_.lasers = s.robot.lasers;
    setup_.map = sim_->world().prior_map();
    setup_.start_pose = s.robot.start;
    setup_.start_time = UnixClock::now();
    setup_.processing = s.processing;
    setup_.seed = sim_->seed();
    setup_.expected_duration_s = sim_->ExpectedDuration();
    for (const auto& src : s.sources) setup_.truth_sources.push_back({src.id, src.position});
  }
  const seams::SensorSetup& setup() const override { return setup_; }
  Result<bool> Next(seams::SensorChunk& chunk) override {
    chunk.Clear();
    if (!sim_->Next(block_)) return false;
    const auto at = [&](double t_s) { return setup_.start_time + FromSeconds(t_s); };
    chunk.start = at(block_.t_s);
    chunk.samples = block_.samples;
    chunk.audio.swap(block_.audio);
    chunk.odometry.push_back({at(block_.odometry.t_s), block_.odometry.pose});
    chunk.ground_truth.push_back({at(block_.truth.t_s), block_.truth.pose});
    for (auto& s : block_.sweeps) chunk.sweeps.push_back({s.laser, at(s.t_s), std::move(s.ranges)});
    return true;
  }

 private:
  std::unique_ptr<Simulator> sim_;
  seams::SensorSetup setup_;
  SimBlock block_;
};

}  // namespace

Result<std::unique_ptr<seams::SensorSource>> OpenSimulation(const std::string& scenario_path,
                                                              const SimulatorOptions& options) {
  auto scenario = LoadScenario(scenario_path);
  if (!scenario.ok()) return scenario.status();
  auto simulator = Simulator::Create(std::move(scenario).value(), options);
  if (!simulator.ok()) return simulator.status();
  return std::unique_ptr<seams::SensorSource>(new SimulatedSource(std::move(simulator).value()));
}

}  // namespace sonomap::sim
