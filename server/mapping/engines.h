#pragma once
// The mapping engines the server runs on every site, made from the site's
// prior map and parameters (a JSON object keyed by engine name, e.g.
// {"intensity": {"sectors": 8}}; "{}" = every engine's defaults).

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "server/mapping/mapping_engine.h"

namespace sonomap::mapping {

// The names of the engines, as REST's `method` takes them.
const std::vector<std::string>& EngineNames();
// Checks a site's parameters: a JSON object whose keys are engine names and
// whose values each engine accepts. The error names the key and the value.
Status ValidateEngineParameters(std::string_view parameters_json);
// The site's engines; one whose parameters are bad is left out (and said in
// `problems`).
std::vector<std::unique_ptr<MappingEngine>> MakeEngines(const SiteContext& site, std::vector<std::string>* problems);

}  // namespace sonomap::mapping
