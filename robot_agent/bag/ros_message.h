#pragma once
// ROS 1 messages read from their own definition, without the message
// packages: a bag (and a topic's connection header) carries the full text of
// each type it holds ("uint32 seq\ntime stamp\n...", then one
// "MSG: pkg/Type" section per nested type), so any message, audio_common's
// included, is decoded from the bytes and that text alone.
//
// The wire format is ROS 1 serialisation (wiki.ros.org/msg, "Serialization"):
// little-endian primitives, a string is a uint32 length and its bytes, a
// variable array a uint32 count and its elements, a fixed array [N] only the
// elements, time and duration two 32-bit words (seconds, nanoseconds).
//
// Everything here reads untrusted bytes: a count or a length past the end of
// the message is an error naming the field, never a read out of bounds.

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"

namespace sonomap::bag {

enum class RosPrimitive {
  kBool, kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kInt64, kUint64,
  kFloat32, kFloat64, kString, kTime, kDuration,
};

// A decoded message, or one field of it.
struct RosValue {
  enum class Kind { kNumber, kString, kTime, kMessage, kArray, kPrimitiveArray };
  Kind kind = Kind::kNumber;
  double number = 0;                 // kNumber (every integer and float type)
  std::string text;                  // kString
  int64_t sec = 0;                   // kTime: time or duration
  int64_t nsec = 0;
  std::vector<std::string> field_names;  // kMessage: its fields in definition order
  std::vector<RosValue> fields;          // (two vectors: a pair cannot hold the incomplete RosValue)
  std::vector<RosValue> items;       // kArray: of messages or strings
  RosPrimitive element = RosPrimitive::kUint8;  // kPrimitiveArray: fixed-size numbers,
  std::vector<uint8_t> raw;                     // kept as their little-endian bytes
  size_t count = 0;

  // The field at a dotted path ("header.stamp", "pose.pose.position.x"), or
  // null when there is none.
  const RosValue* Find(std::string_view path) const;
  // A kPrimitiveArray of numbers as doubles (empty for any other kind).
  std::vector<double> Numbers() const;
  int64_t Nanoseconds() const { return sec * 1000000000 + nsec; }
};

class MessageSchema {
 public:
  // `type` is "pkg/Name"; `definition` its full text (a connection's
  // message_definition). Errors name the line.
  static Result<MessageSchema> Parse(const std::string& type, const std::string& definition);

  // The whole message must be consumed: trailing bytes mean another type.
  Result<RosValue> Decode(std::span<const uint8_t> bytes) const;
  const std::string& type() const { return types_.front().name; }

 private:
  struct Field {
    std::string name;
    bool primitive = true;
    RosPrimitive type = RosPrimitive::kUint8;
    size_t message = 0;        // index into types_ when !primitive
    bool array = false;
    uint32_t fixed_length = 0;  // elements of a fixed array; 0 = variable
  };
  struct Type {
    std::string name;  // pkg/Name
    std::vector<Field> fields;
  };
  std::vector<Type> types_;  // [0] is the message's own
};

// Serialises primitives the way ROS does: for tests that write messages.
class RosWriter {
 public:
  void U8(uint8_t v) { bytes_.push_back(v); }
  void U32(uint32_t v);
  void I32(int32_t v) { U32(static_cast<uint32_t>(v)); }
  void F32(float v);
  void F64(double v);
  void Time(uint32_t sec, uint32_t nsec) { U32(sec); U32(nsec); }
  void String(std::string_view s);
  const std::vector<uint8_t>& bytes() const { return bytes_; }

 private:
  std::vector<uint8_t> bytes_;
};

}  // namespace sonomap::bag
