#pragma once
// Reads typed values out of a JSON tree (Boost.JSON) with the key path in
// every error: `sources[2].level_db: expected a number, got "loud"`. The
// first error wins and is kept; later reads return defaults, so parsing code
// stays a straight list of fields and the caller checks error() once. Used
// by every JSON input: scenarios, recordings' meta.json, processing options.

#include <boost/json.hpp>
#include <Eigen/Core>
#include <initializer_list>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "common/status.h"

namespace sonomap {

class JsonReader {
 public:
  using Object = boost::json::object;
  using Value = boost::json::value;
  using Array = boost::json::array;

  const std::optional<std::string>& error() const { return error_; }
  // The first error as a Status (ok when there is none).
  Status status() const { return error_ ? Status::Error(*error_) : OkStatus(); }

  void Fail(const std::string& path, const std::string& what);
  // Keeps an error that already names its field (from a Validate).
  void Fail(const Status& status);
  // Fails with "expected <what>, got <value>" when !ok.
  void Check(bool ok, const std::string& path, const std::string& what, double value);

  // An object at `path`, refusing keys not in `allowed`.
  const Object* ObjectAt(const Value* v, const std::string& path, std::initializer_list<const char*> allowed);
  // The value under `key`, or null when absent; `required` makes absence an error.
  const Value* Field(const Object* o, const std::string& path, const char* key, bool required);

  double Number(const Value& v, const std::string& path);
  // A number; absent = `fallback` (no fallback: required).
  double Number(const Object* o, const std::string& path, const char* key, std::optional<double> fallback = std::nullopt);
  // A number or null; absent = `fallback`.
  std::optional<double> OptionalNumber(const Object* o, const std::string& path, const char* key,
                                       std::optional<double> fallback = std::nullopt);
  // An integer in [min, max] (a number with a fraction, or out of range, is an error).
  long long Integer(const Value& v, const std::string& path, long long min, long long max);
  long long Integer(const Object* o, const std::string& path, const char* key, std::optional<long long> fallback,
                    long long min, long long max);
  bool Bool(const Object* o, const std::string& path, const char* key, bool fallback);
  std::string String(const Object* o, const std::string& path, const char* key,
                     std::optional<std::string> fallback = std::nullopt);
  const Array* ArrayAt(const Value* v, const std::string& path);
  // A list of exactly n numbers (n = 0: any length); n zeros on error.
  std::vector<double> Numbers(const Value* v, const std::string& path, size_t n);
  Eigen::Vector2d Point(const Value* v, const std::string& path);
  std::vector<Eigen::Vector2d> Points(const Value* v, const std::string& path);

  // One of `choices` by name; the error lists them.
  template <typename Enum>
  Enum Choice(const std::string& value, const std::string& path,
              std::initializer_list<std::pair<const char*, Enum>> choices) {
    std::string names;
    for (const auto& [name, e] : choices) {
      if (value == name) return e;
      names += (names.empty() ? "" : ", ") + std::string(name);
    }
    Fail(path, "expected one of " + names + ", got \"" + value + "\"");
    return choices.begin()->second;
  }

  static std::string Join(const std::string& path, std::string_view key);
  static std::string Index(const std::string& path, size_t i);
  // A JSON value shortened for an error message.
  static std::string Describe(const Value& v);

 private:
  std::optional<std::string> error_;
};

// Parses JSON text (no comments, no key twice in one object); the error
// says where it is not JSON, or which key is repeated.
Result<boost::json::value> ParseJson(const std::string& text);

}  // namespace sonomap
