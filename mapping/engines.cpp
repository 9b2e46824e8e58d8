#include "mapping/engines.h"

#include <algorithm>

#include "common/json_reader.h"
#include "mapping/intensity_engine.h"
#include "mapping/raytrace_engine.h"
#include "mapping/triangulation_engine.h"

namespace sonomap::mapping {

Result<std::string> EngineParameters(const SiteContext& site, const std::string& engine) {
  if (site.parameters.empty() || site.parameters == "{}") return std::string();
  auto parsed = ParseJson(site.parameters);
  if (!parsed.ok()) return parsed.status().WithContext("site parameters");
  if (const auto* o = parsed->if_object(); o && o->contains(engine)) return boost::json::serialize(o->at(engine));
  return std::string();
}

namespace {

// Adapts a typed factory (Result<unique_ptr<Derived>>) to the table's.
template <typename Made>
Result<std::unique_ptr<MappingEngine>> Upcast(Made made) {
  if (!made.ok()) return made.status();
  return std::unique_ptr<MappingEngine>(std::move(made).value());
}

}  // namespace

const std::vector<EngineEntry>& EngineRegistry() {
  static const std::vector<EngineEntry> registry = {
      {"intensity", "paper 1: per-cell, per-sector Kalman filters of the radiated intensity; sources with directivity",
       [](std::string_view json) { return IntensityParameters::FromJson(json).status(); },
       [](const SiteContext& site) { return Upcast(IntensityEngine::Create(site)); }},
      {"raytrace", "paper 2: three-layered selective ray tracing (cones on the prior map), sources by clustering",
       [](std::string_view json) { return RaytraceParameters::FromJson(json, "raytrace", true).status(); },
       [](const SiteContext& site) { return Upcast(RaytraceEngine::Create(site, RaytraceEngine::Kind::kThreeLayer)); }},
      {"raytrace_plain", "paper 2's baseline: conventional ray tracing, every ray accepted",
       [](std::string_view json) { return RaytraceParameters::FromJson(json, "raytrace_plain", false).status(); },
       [](const SiteContext& site) { return Upcast(RaytraceEngine::Create(site, RaytraceEngine::Kind::kPlain)); }},
      {"triangulation", "paper 2's other baseline: sources where rays intersect (RANSAC)",
       [](std::string_view json) { return TriangulationEngineParameters::FromJson(json).status(); },
       [](const SiteContext& site) { return Upcast(TriangulationEngine::Create(site)); }},
  };
  return registry;
}

const EngineEntry* FindEngine(std::string_view name) {
  const auto& registry = EngineRegistry();
  const auto it = std::find_if(registry.begin(), registry.end(), [&](const EngineEntry& e) { return e.name == name; });
  return it == registry.end() ? nullptr : &*it;
}

const std::vector<std::string>& EngineNames() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> out;
    for (const auto& entry : EngineRegistry()) out.push_back(entry.name);
    return out;
  }();
  return names;
}

std::string EngineNameList() {
  std::string list;
  for (const auto& n : EngineNames()) list += (list.empty() ? "" : ", ") + n;
  return list;
}

Status ValidateEngineParameters(std::string_view parameters_json) {
  auto parsed = ParseJson(std::string(parameters_json));
  if (!parsed.ok()) return parsed.status().WithContext("parameters");
  const auto* object = parsed->if_object();
  if (!object) return Status::Error("parameters: expected a JSON object keyed by method (" + EngineNameList() + ")");
  for (const auto& [key, value] : *object) {
    if (!value.is_object()) return Status::Error("parameters." + std::string(key) + ": expected an object");
    const EngineEntry* entry = FindEngine(key);
    if (!entry)
      return Status::Error("parameters: unknown method \"" + std::string(key) + "\" (expected " + EngineNameList() + ")");
    SONOMAP_RETURN_IF_ERROR(entry->validate(boost::json::serialize(value)));
  }
  return OkStatus();
}

std::vector<std::unique_ptr<MappingEngine>> MakeEngines(const SiteContext& site, std::vector<std::string>* problems,
                                                        const std::vector<std::string>& only) {
  std::vector<std::unique_ptr<MappingEngine>> engines;
  for (const auto& entry : EngineRegistry()) {
    if (!only.empty() && std::find(only.begin(), only.end(), entry.name) == only.end()) continue;
    auto made = entry.make(site);
    if (made.ok()) engines.push_back(std::move(made).value());
    else if (problems) problems->push_back(entry.name + ": " + made.message());
  }
  return engines;
}

}  // namespace sonomap::mapping
