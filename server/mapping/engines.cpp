#include "server/mapping/engines.h"

#include "common/json_reader.h"
#include "server/mapping/intensity_engine.h"

namespace sonomap::mapping {

const std::vector<std::string>& EngineNames() {
  static const std::vector<std::string> names = {"intensity"};
  return names;
}

Status ValidateEngineParameters(std::string_view parameters_json) {
  auto parsed = ParseJson(std::string(parameters_json));
  if (!parsed.ok()) return parsed.status().WithContext("parameters");
  const auto* object = parsed->if_object();
  if (!object) return Status::Error("parameters: expected a JSON object keyed by method (intensity)");
  for (const auto& [key, value] : *object) {
    if (key == "intensity") {
      if (!value.is_object()) return Status::Error("parameters.intensity: expected an object");
      auto p = IntensityParameters::FromJson(boost::json::serialize(value));
      if (!p.ok()) return p.status();
    } else {
      return Status::Error("parameters: unknown method \"" + std::string(key) + "\" (expected intensity)");
    }
  }
  return OkStatus();
}

std::vector<std::unique_ptr<MappingEngine>> MakeEngines(const SiteContext& site, std::vector<std::string>* problems) {
  std::vector<std::unique_ptr<MappingEngine>> engines;
  auto intensity = IntensityEngine::Create(site);
  if (intensity.ok()) engines.push_back(std::move(intensity).value());
  else if (problems) problems->push_back("intensity: " + intensity.message());
  return engines;
}

}  // namespace sonomap::mapping
