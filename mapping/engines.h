#pragma once
// The mapping engines every site runs, in one table: each engine's name (its
// key in storage, REST's `method` and the site's parameters), the check of
// its parameters and its factory. A site's parameters are a JSON object keyed
// by engine name, e.g. {"intensity": {"sectors": 8}}; "{}" = every engine's
// defaults. Adding an engine is one row.

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "mapping/mapping_engine.h"

namespace sonomap::mapping {

struct EngineEntry {
  std::string name;
  std::string description;  // one line, for help texts
  // Checks the engine's own parameter object (JSON text, "" = defaults).
  Status (*validate)(std::string_view parameters_json);
  // The engine for a site (reads its object of the site's parameters).
  Result<std::unique_ptr<MappingEngine>> (*make)(const SiteContext& site);
};

// Every engine, in the order sites run them and lists show them.
const std::vector<EngineEntry>& EngineRegistry();
// The entry of `name`, or null.
const EngineEntry* FindEngine(std::string_view name);

// The names of the engines, in registry order.
const std::vector<std::string>& EngineNames();
// "intensity, raytrace, ...": for messages that list what is accepted.
std::string EngineNameList();
// Checks a site's parameters: a JSON object whose keys are engine names and
// whose values each engine accepts. The error names the key and the value.
Status ValidateEngineParameters(std::string_view parameters_json);
// The site's engines (all, or those named in `only`, in registry order); one
// whose parameters are bad is left out (and said in `problems`).
std::vector<std::unique_ptr<MappingEngine>> MakeEngines(const SiteContext& site, std::vector<std::string>* problems,
                                                        const std::vector<std::string>& only = {});

}  // namespace sonomap::mapping
