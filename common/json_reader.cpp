#include "common/json_reader.h"

#include <cmath>
#include <iomanip>
#include <set>
#include <sstream>
#include <vector>

#include <boost/json/basic_parser_impl.hpp>

namespace sonomap {

namespace json = boost::json;

std::string JsonReader::Describe(const Value& v) {
  std::string s = json::serialize(v);
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  return s;
}

std::string JsonReader::Join(const std::string& path, std::string_view key) {
  return path.empty() ? std::string(key) : path + "." + std::string(key);
}

std::string JsonReader::Index(const std::string& path, size_t i) { return path + "[" + std::to_string(i) + "]"; }

void JsonReader::Fail(const std::string& path, const std::string& what) {
  if (!error_) error_ = (path.empty() ? "(top level)" : path) + ": " + what;
}

void JsonReader::Fail(const Status& status) {
  if (!error_ && !status.ok()) error_ = status.message();
}

void JsonReader::Check(bool ok, const std::string& path, const std::string& what, double value) {
  if (ok) return;
  Fail(path, "expected " + what + ", got " + NumberText(value));
}

const JsonReader::Object* JsonReader::ObjectAt(const Value* v, const std::string& path,
                                               std::initializer_list<const char*> allowed) {
  if (!v) return nullptr;
  if (!v->is_object()) {
    Fail(path, "expected an object, got " + Describe(*v));
    return nullptr;
  }
  const std::set<std::string> keys(allowed.begin(), allowed.end());
  for (const auto& kv : v->as_object())
    if (!keys.count(std::string(kv.key()))) Fail(Join(path, kv.key()), "unknown key");
  return &v->as_object();
}

const JsonReader::Value* JsonReader::Field(const Object* o, const std::string& path, const char* key, bool required) {
  if (!o) return nullptr;
  const auto it = o->find(key);
  if (it == o->end()) {
    if (required) Fail(Join(path, key), "missing");
    return nullptr;
  }
  return &it->value();
}

double JsonReader::Number(const Value& v, const std::string& path) {
  if (v.is_double()) return v.as_double();
  if (v.is_int64()) return static_cast<double>(v.as_int64());
  if (v.is_uint64()) return static_cast<double>(v.as_uint64());
  Fail(path, "expected a number, got " + Describe(v));
  return 0.0;
}

double JsonReader::Number(const Object* o, const std::string& path, const char* key, std::optional<double> fallback) {
  const Value* v = Field(o, path, key, !fallback.has_value());
  return v ? Number(*v, Join(path, key)) : fallback.value_or(0.0);
}

std::optional<double> JsonReader::OptionalNumber(const Object* o, const std::string& path, const char* key,
                                                 std::optional<double> fallback) {
  const Value* v = Field(o, path, key, false);
  if (!v) return fallback;
  if (v->is_null()) return std::nullopt;
  return Number(*v, Join(path, key));
}

long long JsonReader::Integer(const Value& v, const std::string& path, long long min, long long max) {
  std::optional<long long> n;
  if (v.is_int64()) n = v.as_int64();
  else if (v.is_uint64() && v.as_uint64() <= static_cast<uint64_t>(max)) n = static_cast<long long>(v.as_uint64());
  else if (v.is_double() && std::isfinite(v.as_double()) && v.as_double() == std::floor(v.as_double()) &&
           std::abs(v.as_double()) < 9e15)
    n = static_cast<long long>(v.as_double());
  if (!n || *n < min || *n > max) {
    Fail(path, "expected an integer in [" + std::to_string(min) + ", " + std::to_string(max) + "], got " + Describe(v));
    return min;
  }
  return *n;
}

long long JsonReader::Integer(const Object* o, const std::string& path, const char* key,
                              std::optional<long long> fallback, long long min, long long max) {
  const Value* v = Field(o, path, key, !fallback.has_value());
  if (!v) return fallback.value_or(min);
  return Integer(*v, Join(path, key), min, max);
}

bool JsonReader::Bool(const Object* o, const std::string& path, const char* key, bool fallback) {
  const Value* v = Field(o, path, key, false);
  if (!v) return fallback;
  if (v->is_bool()) return v->as_bool();
  Fail(Join(path, key), "expected true or false, got " + Describe(*v));
  return fallback;
}

std::string JsonReader::String(const Object* o, const std::string& path, const char* key,
                               std::optional<std::string> fallback) {
  const Value* v = Field(o, path, key, !fallback.has_value());
  if (!v) return fallback.value_or("");
  if (v->is_string()) return std::string(v->as_string());
  Fail(Join(path, key), "expected a string, got " + Describe(*v));
  return "";
}

const JsonReader::Array* JsonReader::ArrayAt(const Value* v, const std::string& path) {
  if (!v) return nullptr;
  if (!v->is_array()) {
    Fail(path, "expected a list, got " + Describe(*v));
    return nullptr;
  }
  return &v->as_array();
}

std::vector<double> JsonReader::Numbers(const Value* v, const std::string& path, size_t n) {
  const Array* a = ArrayAt(v, path);
  if (!a) return std::vector<double>(n, 0.0);
  if (n && a->size() != n) {
    Fail(path, "expected " + std::to_string(n) + " numbers, got " + Describe(*v));
    return std::vector<double>(n, 0.0);
  }
  std::vector<double> out;
  for (size_t i = 0; i < a->size(); ++i) out.push_back(Number((*a)[i], Index(path, i)));
  return out;
}

Eigen::Vector2d JsonReader::Point(const Value* v, const std::string& path) {
  const auto p = Numbers(v, path, 2);
  return {p[0], p[1]};
}

std::vector<Eigen::Vector2d> JsonReader::Points(const Value* v, const std::string& path) {
  std::vector<Eigen::Vector2d> out;
  if (const Array* a = ArrayAt(v, path))
    for (size_t i = 0; i < a->size(); ++i) out.push_back(Point(&(*a)[i], Index(path, i)));
  return out;
}

namespace {

// A JSON object with a key twice parses (the last one wins), so a typo'd
// copy of a field would silently replace the first. This handler of
// Boost.JSON's SAX parser tracks the keys of every open object and stops
// at the first repeat, with its path ("robot.array.fs", "lasers[1].name").
class DuplicateKeyFinder {
 public:
  static constexpr std::size_t max_object_size = std::size_t(-1);
  static constexpr std::size_t max_array_size = std::size_t(-1);
  static constexpr std::size_t max_key_size = std::size_t(-1);
  static constexpr std::size_t max_string_size = std::size_t(-1);

  const std::string& duplicate() const { return duplicate_; }

  bool on_document_begin(boost::system::error_code&) { return true; }
  bool on_document_end(boost::system::error_code&) { return true; }
  bool on_object_begin(boost::system::error_code&) { return Open(true); }
  bool on_object_end(std::size_t, boost::system::error_code&) { return Close(); }
  bool on_array_begin(boost::system::error_code&) { return Open(false); }
  bool on_array_end(std::size_t, boost::system::error_code&) { return Close(); }
  bool on_key_part(std::string_view s, std::size_t, boost::system::error_code&) { return key_.append(s), true; }
  bool on_key(std::string_view s, std::size_t, boost::system::error_code& ec) {
    key_.append(s);
    Level& top = levels_.back();
    if (!top.keys.insert(key_).second) {
      duplicate_ = JsonReader::Join(Path(), key_);
      ec = boost::system::errc::make_error_code(boost::system::errc::invalid_argument);
      return false;
    }
    top.key = std::move(key_);
    key_.clear();
    return true;
  }
  bool on_string_part(std::string_view, std::size_t, boost::system::error_code&) { return true; }
  bool on_string(std::string_view, std::size_t, boost::system::error_code&) { return Done(); }
  bool on_number_part(std::string_view, boost::system::error_code&) { return true; }
  bool on_int64(std::int64_t, std::string_view, boost::system::error_code&) { return Done(); }
  bool on_uint64(std::uint64_t, std::string_view, boost::system::error_code&) { return Done(); }
  bool on_double(double, std::string_view, boost::system::error_code&) { return Done(); }
  bool on_bool(bool, boost::system::error_code&) { return Done(); }
  bool on_null(boost::system::error_code&) { return Done(); }
  bool on_comment_part(std::string_view, boost::system::error_code&) { return true; }
  bool on_comment(std::string_view, boost::system::error_code&) { return true; }

 private:
  struct Level {
    bool object;
    std::set<std::string> keys;  // an object's keys so far
    std::string key;             // the object's current key
    size_t index = 0;            // an array's current element
  };
  bool Open(bool object) { return levels_.push_back({object, {}, {}, 0}), true; }
  bool Close() { return levels_.pop_back(), Done(); }
  bool Done() {
    if (!levels_.empty() && !levels_.back().object) ++levels_.back().index;
    return true;
  }
  // The path of the innermost open object, e.g. "lasers[1]".
  std::string Path() const {
    std::string path;
    for (size_t i = 0; i + 1 < levels_.size(); ++i)
      path = levels_[i].object ? JsonReader::Join(path, levels_[i].key) : JsonReader::Index(path, levels_[i].index);
    return path;
  }
  std::vector<Level> levels_;
  std::string key_;
  std::string duplicate_;
};

}  // namespace

Result<json::value> ParseJson(const std::string& text) {
  boost::system::error_code ec;
  json::parse_options options;
  options.allow_comments = false;
  json::value v = json::parse(text, ec, {}, options);
  if (ec) return Status::Error("not valid JSON: " + ec.message());
  json::basic_parser<DuplicateKeyFinder> keys(options);
  keys.write_some(false, text.data(), text.size(), ec);
  if (!keys.handler().duplicate().empty())
    return Status::Error("not valid JSON: the key " + keys.handler().duplicate() + " is given twice");
  return v;
}

}  // namespace sonomap
