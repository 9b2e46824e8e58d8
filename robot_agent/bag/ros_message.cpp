#include "robot_agent/bag/ros_message.h"

#include <cstring>
#include <limits>
#include <optional>

namespace sonomap::bag {

namespace {

struct PrimitiveName {
  const char* name;
  RosPrimitive type;
};
constexpr PrimitiveName kPrimitives[] = {
    {"bool", RosPrimitive::kBool},       {"int8", RosPrimitive::kInt8},       {"byte", RosPrimitive::kInt8},
    {"uint8", RosPrimitive::kUint8},     {"char", RosPrimitive::kUint8},      {"int16", RosPrimitive::kInt16},
    {"uint16", RosPrimitive::kUint16},   {"int32", RosPrimitive::kInt32},     {"uint32", RosPrimitive::kUint32},
    {"int64", RosPrimitive::kInt64},     {"uint64", RosPrimitive::kUint64},   {"float32", RosPrimitive::kFloat32},
    {"float64", RosPrimitive::kFloat64}, {"string", RosPrimitive::kString},   {"time", RosPrimitive::kTime},
    {"duration", RosPrimitive::kDuration},
};

std::optional<RosPrimitive> PrimitiveNamed(std::string_view name) {
  for (const auto& p : kPrimitives)
    if (name == p.name) return p.type;
  return std::nullopt;
}

// Bytes on the wire; 0 for a string (variable).
size_t FixedSize(RosPrimitive t) {
  switch (t) {
    case RosPrimitive::kBool: case RosPrimitive::kInt8: case RosPrimitive::kUint8: return 1;
    case RosPrimitive::kInt16: case RosPrimitive::kUint16: return 2;
    case RosPrimitive::kInt32: case RosPrimitive::kUint32: case RosPrimitive::kFloat32: return 4;
    case RosPrimitive::kInt64: case RosPrimitive::kUint64: case RosPrimitive::kFloat64:
    case RosPrimitive::kTime: case RosPrimitive::kDuration: return 8;
    case RosPrimitive::kString: return 0;
  }
  return 0;
}

// A definition may name itself: decoding stops this deep.
constexpr int kMaxMessageDepth = 32;

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

bool IsSeparator(std::string_view line) {
  return line.size() >= 3 && line.find_first_not_of('=') == std::string_view::npos;
}

double ReadNumber(RosPrimitive t, const uint8_t* p) {
  auto get = [p](auto v) {
    std::memcpy(&v, p, sizeof v);
    return static_cast<double>(v);
  };
  switch (t) {
    case RosPrimitive::kBool: case RosPrimitive::kUint8: return p[0];
    case RosPrimitive::kInt8: return static_cast<int8_t>(p[0]);
    case RosPrimitive::kInt16: return get(int16_t{});
    case RosPrimitive::kUint16: return get(uint16_t{});
    case RosPrimitive::kInt32: return get(int32_t{});
    case RosPrimitive::kUint32: return get(uint32_t{});
    case RosPrimitive::kInt64: return get(int64_t{});
    case RosPrimitive::kUint64: return get(uint64_t{});
    case RosPrimitive::kFloat32: return get(float{});
    case RosPrimitive::kFloat64: return get(double{});
    default: return 0;
  }
}

}  // namespace

const RosValue* RosValue::Find(std::string_view path) const {
  const RosValue* v = this;
  while (!path.empty()) {
    const size_t dot = path.find('.');
    const std::string_view name = path.substr(0, dot);
    const RosValue* next = nullptr;
    if (v->kind == Kind::kMessage)
      for (size_t i = 0; i < v->field_names.size(); ++i)
        if (v->field_names[i] == name) next = &v->fields[i];
    if (!next) return nullptr;
    v = next;
    path = dot == std::string_view::npos ? std::string_view() : path.substr(dot + 1);
  }
  return v;
}

std::vector<double> RosValue::Numbers() const {
  std::vector<double> out;
  if (kind != Kind::kPrimitiveArray) return out;
  const size_t size = FixedSize(element);
  if (size == 0 || element == RosPrimitive::kTime || element == RosPrimitive::kDuration) return out;
  out.reserve(count);
  for (size_t i = 0; i < count; ++i) out.push_back(ReadNumber(element, raw.data() + i * size));
  return out;
}

Result<MessageSchema> MessageSchema::Parse(const std::string& type, const std::string& definition) {
  // Sections: the type's own, then "MSG: pkg/Name" ones.
  struct Section {
    std::string name;
    std::vector<std::pair<size_t, std::string_view>> lines;  // (line number, text)
  };
  std::vector<Section> sections{{type, {}}};
  std::string_view text(definition);
  size_t line_no = 0;
  bool expect_name = false;
  while (!text.empty()) {
    const size_t nl = text.find('\n');
    std::string_view line = text.substr(0, nl);
    text = nl == std::string_view::npos ? std::string_view() : text.substr(nl + 1);
    ++line_no;
    if (const size_t hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
    line = Trim(line);
    if (line.empty()) continue;
    if (IsSeparator(line)) {
      expect_name = true;
      continue;
    }
    if (expect_name) {
      if (line.rfind("MSG:", 0) != 0)
        return Status::Error("message definition of " + type + ": line " + std::to_string(line_no) +
                             ": expected \"MSG: pkg/Name\" after a separator, got \"" + std::string(line) + "\"");
      sections.push_back({std::string(Trim(line.substr(4))), {}});
      expect_name = false;
      continue;
    }
    sections.back().lines.push_back({line_no, line});
  }
  auto package_of = [](const std::string& name) {
    const size_t slash = name.find('/');
    return slash == std::string::npos ? std::string() : name.substr(0, slash);
  };
  auto find_section = [&](const std::string& name) -> std::optional<size_t> {
    for (size_t i = 0; i < sections.size(); ++i)
      if (sections[i].name == name) return i;
    return std::nullopt;
  };

  MessageSchema schema;
  schema.types_.resize(sections.size());
  for (size_t s = 0; s < sections.size(); ++s) {
    Type& t = schema.types_[s];
    t.name = sections[s].name;
    for (const auto& [number, line] : sections[s].lines) {
      auto fail = [&, number = number, line = line](const std::string& why) {
        return Status::Error("message definition of " + type + ": line " + std::to_string(number) + " (\"" +
                             std::string(line) + "\"): " + why);
      };
      const size_t space = line.find_first_of(" \t");
      if (space == std::string_view::npos) return fail("expected \"TYPE NAME\"");
      std::string_view type_token = line.substr(0, space);
      const std::string_view rest = Trim(line.substr(space));
      if (rest.find('=') != std::string_view::npos) continue;  // a constant: not on the wire
      if (rest.empty() || rest.find_first_of(" \t") != std::string_view::npos) return fail("expected \"TYPE NAME\"");
      Field f;
      f.name = std::string(rest);
      if (const size_t bracket = type_token.find('['); bracket != std::string_view::npos) {
        if (type_token.back() != ']') return fail("an array type ends with ']'");
        const std::string_view length = type_token.substr(bracket + 1, type_token.size() - bracket - 2);
        f.array = true;
        if (!length.empty()) {
          uint64_t n = 0;
          for (const char c : length) {
            if (c < '0' || c > '9' || n > 100000000) return fail("a fixed array's length is a number up to 1e8");
            n = n * 10 + static_cast<uint64_t>(c - '0');
          }
          if (n == 0) return fail("a fixed array's length is a number up to 1e8");
          f.fixed_length = static_cast<uint32_t>(n);
        }
        type_token = type_token.substr(0, bracket);
      }
      if (const auto primitive = PrimitiveNamed(type_token)) {
        f.type = *primitive;
      } else {
        f.primitive = false;
        std::string full(type_token);
        if (full == "Header") full = "std_msgs/Header";
        else if (full.find('/') == std::string::npos) full = package_of(t.name) + "/" + full;
        std::optional<size_t> found = find_section(full);
        if (!found) {  // old writers name a nested type by its short name only
          const std::string suffix = "/" + std::string(type_token);
          for (size_t i = 1; i < sections.size() && !found; ++i)
            if (sections[i].name.size() > suffix.size() &&
                sections[i].name.compare(sections[i].name.size() - suffix.size(), suffix.size(), suffix) == 0)
              found = i;
        }
        if (!found) return fail("type " + full + " has no \"MSG: " + full + "\" section");
        f.message = *found;
      }
      t.fields.push_back(std::move(f));
    }
  }
  return schema;
}

namespace {

class Decoder {
 public:
  Decoder(std::span<const uint8_t> bytes) : bytes_(bytes) {}
  size_t remaining() const { return bytes_.size() - at_; }
  bool Take(size_t n, const uint8_t*& p) {
    if (n > remaining()) return false;
    p = bytes_.data() + at_;
    at_ += n;
    return true;
  }
  bool U32(uint32_t& v) {
    const uint8_t* p;
    if (!Take(4, p)) return false;
    std::memcpy(&v, p, 4);
    return true;
  }

 private:
  std::span<const uint8_t> bytes_;
  size_t at_ = 0;
};

}  // namespace

Result<RosValue> MessageSchema::Decode(std::span<const uint8_t> bytes) const {
  Decoder in(bytes);
  // Explicit recursion with a depth bound: a definition may name itself.
  struct Walk {
    const MessageSchema& schema;
    Decoder& in;
    std::string error;

    bool Primitive(RosPrimitive t, RosValue& out, const std::string& where) {
      const uint8_t* p;
      if (t == RosPrimitive::kString) {
        uint32_t n;
        if (!in.U32(n) || !in.Take(n, p)) return Fail(where, "a string's length runs past the message's end");
        out.kind = RosValue::Kind::kString;
        out.text.assign(reinterpret_cast<const char*>(p), n);
        return true;
      }
      if (!in.Take(FixedSize(t), p)) return Fail(where, "the message ends inside this field");
      if (t == RosPrimitive::kTime || t == RosPrimitive::kDuration) {
        out.kind = RosValue::Kind::kTime;
        if (t == RosPrimitive::kTime) {
          uint32_t s, ns;
          std::memcpy(&s, p, 4), std::memcpy(&ns, p + 4, 4);
          out.sec = s, out.nsec = ns;
        } else {
          int32_t s, ns;
          std::memcpy(&s, p, 4), std::memcpy(&ns, p + 4, 4);
          out.sec = s, out.nsec = ns;
        }
        return true;
      }
      out.kind = RosValue::Kind::kNumber;
      out.number = ReadNumber(t, p);
      return true;
    }

    bool Message(size_t type, RosValue& out, const std::string& where, int depth) {
      if (depth > kMaxMessageDepth) return Fail(where, "nested more than 32 deep");
      out.kind = RosValue::Kind::kMessage;
      const auto& fields = schema.types_[type].fields;
      out.field_names.resize(fields.size());
      out.fields.resize(fields.size());
      for (size_t i = 0; i < fields.size(); ++i) {
        const Field& f = fields[i];
        out.field_names[i] = f.name;
        RosValue& v = out.fields[i];
        const std::string at = where.empty() ? f.name : where + "." + f.name;
        if (!f.array) {
          if (!(f.primitive ? Primitive(f.type, v, at) : Message(f.message, v, at, depth + 1))) return false;
          continue;
        }
        uint32_t count = f.fixed_length;
        if (count == 0 && !in.U32(count)) return Fail(at, "the message ends before the array's length");
        if (f.primitive && FixedSize(f.type) > 0) {  // numbers: kept as bytes
          const uint8_t* p;
          const uint64_t n = static_cast<uint64_t>(count) * FixedSize(f.type);
          if (n > in.remaining() || !in.Take(static_cast<size_t>(n), p))
            return Fail(at, std::to_string(count) + " elements run past the message's end");
          v.kind = RosValue::Kind::kPrimitiveArray;
          v.element = f.type;
          v.count = count;
          v.raw.assign(p, p + n);
          continue;
        }
        // Strings and messages: each takes at least one byte of most types,
        // and at least 4 of a string; an empty message type none, so its
        // count is bounded on its own.
        if (count > in.remaining() && !(count <= 100000 && !f.primitive && schema.types_[f.message].fields.empty()))
          return Fail(at, std::to_string(count) + " elements run past the message's end");
        v.kind = RosValue::Kind::kArray;
        v.items.resize(count);
        for (uint32_t k = 0; k < count; ++k) {
          const std::string item = at + "[" + std::to_string(k) + "]";
          if (!(f.primitive ? Primitive(f.type, v.items[k], item) : Message(f.message, v.items[k], item, depth + 1)))
            return false;
        }
      }
      return true;
    }

    bool Fail(const std::string& where, const std::string& why) {
      error = schema.type() + (where.empty() ? "" : " field " + where) + ": " + why;
      return false;
    }
  } walk{*this, in, {}};
  RosValue value;
  if (!walk.Message(0, value, "", 0)) return Status::Error(walk.error);
  if (in.remaining() != 0)
    return Status::Error(type() + ": " + std::to_string(in.remaining()) +
                         " bytes after the message's last field (another type than its definition?)");
  return value;
}

void RosWriter::U32(uint32_t v) {
  const size_t at = bytes_.size();
  bytes_.resize(at + 4);
  std::memcpy(bytes_.data() + at, &v, 4);
}
void RosWriter::F32(float v) {
  const size_t at = bytes_.size();
  bytes_.resize(at + 4);
  std::memcpy(bytes_.data() + at, &v, 4);
}
void RosWriter::F64(double v) {
  const size_t at = bytes_.size();
  bytes_.resize(at + 8);
  std::memcpy(bytes_.data() + at, &v, 8);
}
void RosWriter::String(std::string_view s) {
  U32(static_cast<uint32_t>(s.size()));
  bytes_.insert(bytes_.end(), s.begin(), s.end());
}

}  // namespace sonomap::bag
