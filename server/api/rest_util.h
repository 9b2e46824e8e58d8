#pragma once
// What the REST handlers share, internal to server/api: the JSON and error
// replies, the request target's parsing (percent-decoding, the query, the
// route patterns), the checks of common parameters, and the JSON of the
// stored records.

#include <array>
#include <cstdint>
#include <initializer_list>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <boost/json.hpp>

#include "server/api/rest.h"
#include "server/storage/repository.h"

namespace sonomap::api {

namespace json = boost::json;

RestResponse Json(int status, const json::value& v);
RestResponse Error(int status, const std::string& message);

// RFC 3339, UTC, milliseconds (rounded down, also before 1970).
std::string Rfc3339(int64_t unix_ns);
json::object SiteJson(const storage::SiteRecord& s);
json::object SessionJson(const storage::SessionRecord& s, bool detail);

// RFC 3986 percent-decoding of one path segment or query component into
// `out`; false on a malformed escape ("%", "%4", "%G1") or one that decodes
// to a control character. In a query '+' is a space, as HTML forms and
// URLSearchParams write it (application/x-www-form-urlencoded).
bool PercentDecode(std::string_view text, bool plus_is_space, std::string& out);
// Splits "/a/b/c?q" into {"a", "b", "c"}, each segment percent-decoded
// (an escaped "/" stays inside its segment); nullopt on a bad escape.
std::optional<std::vector<std::string>> Segments(const std::string& target);
// "a=1&b=2" of a target's query, keys and values percent-decoded; `twice`
// gets a key given twice (which of the two would count is a guess: the
// request is refused), `bad` a pair with a malformed escape.
std::map<std::string, std::string> ParseQuery(const std::string& target, std::string& twice, std::string& bad);
// Matches a path against a route pattern; "{name}" takes one segment,
// "{name}.png" one segment ending in .png (without it).
bool Match(const std::vector<std::string>& path, const char* pattern, std::map<std::string, std::string>& captures);

// A finite number, the whole text.
bool ParseNumber(const std::string& text, double& out);
// A positive integer id, strictly.
std::optional<int64_t> ParseId(const std::string& text);
// bbox=x0,y0,x1,y1 (site metres) into `box`; everywhere when absent.
bool ParseBbox(const std::map<std::string, std::string>& query, std::array<double, 4>& box);
std::string BboxError(const std::map<std::string, std::string>& query);
// Refuses a query key outside `allowed` (named in the message).
std::optional<std::string> UnknownKey(const std::map<std::string, std::string>& query, std::initializer_list<const char*> allowed);

// The query's method (an engine, or the engines' answers fused), fused
// when none: the site's one answer (mapping/source_fusion.h).
std::string MethodOf(const std::map<std::string, std::string>& query);
bool IsEngine(const std::string& name);
bool IsMethod(const std::string& name);
std::string MethodList();
// `min_confidence` of /sources and /changes, by default the method's
// (mapping::DefaultMinConfidence); the error to give, if any.
std::optional<std::string> ParseMinConfidence(const std::map<std::string, std::string>& query, const std::string& method,
                                              double& min_confidence);

}  // namespace sonomap::api
