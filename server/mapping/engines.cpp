#include "server/mapping/engines.h"

#include "common/json_reader.h"
#include "server/mapping/intensity_engine.h"
#include "server/mapping/raytrace_engine.h"
#include "server/mapping/triangulation_engine.h"

namespace sonomap::mapping {

Result<std::string> EngineParameters(const SiteContext& site, const std::string& engine) {
  if (site.parameters.empty() || site.parameters == "{}") return std::string();
  auto parsed = ParseJson(site.parameters);
  if (!parsed.ok()) return parsed.status().WithContext("site parameters");
  if (const auto* o = parsed->if_object(); o && o->contains(engine)) return boost::json::serialize(o->at(engine));
  return std::string();
}

const std::vector<std::string>& EngineNames() {
  static const std::vector<std::string> names = {"intensity", "raytrace", "raytrace_plain", "triangulation"};
  return names;
}

namespace {
std::string NameList() {
  std::string list;
  for (const auto& n : EngineNames()) list += (list.empty() ? "" : ", ") + n;
  return list;
}
}  // namespace

Status ValidateEngineParameters(std::string_view parameters_json) {
  auto parsed = ParseJson(std::string(parameters_json));
  if (!parsed.ok()) return parsed.status().WithContext("parameters");
  const auto* object = parsed->if_object();
  if (!object) return Status::Error("parameters: expected a JSON object keyed by method (" + NameList() + ")");
  for (const auto& [key, value] : *object) {
    if (!value.is_object()) return Status::Error("parameters." + std::string(key) + ": expected an object");
    const std::string text = boost::json::serialize(value);
    Status status = OkStatus();
    if (key == "intensity") status = IntensityParameters::FromJson(text).status();
    else if (key == "raytrace") status = RaytraceParameters::FromJson(text, "raytrace", true).status();
    else if (key == "raytrace_plain") status = RaytraceParameters::FromJson(text, "raytrace_plain", false).status();
    else if (key == "triangulation") status = TriangulationEngineParameters::FromJson(text).status();
    else return Status::Error("parameters: unknown method \"" + std::string(key) + "\" (expected " + NameList() + ")");
    if (!status.ok()) return status;
  }
  return OkStatus();
}

std::vector<std::unique_ptr<MappingEngine>> MakeEngines(const SiteContext& site, std::vector<std::string>* problems) {
  std::vector<std::unique_ptr<MappingEngine>> engines;
  const auto keep = [&](const std::string& name, auto made) {
    if (made.ok()) engines.push_back(std::move(made).value());
    else if (problems) problems->push_back(name + ": " + made.message());
  };
  keep("intensity", IntensityEngine::Create(site));
  keep("raytrace", RaytraceEngine::Create(site, RaytraceEngine::Kind::kThreeLayer));
  keep("raytrace_plain", RaytraceEngine::Create(site, RaytraceEngine::Kind::kPlain));
  keep("triangulation", TriangulationEngine::Create(site));
  return engines;
}

}  // namespace sonomap::mapping
