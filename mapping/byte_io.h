#pragma once
// Fixed-size values appended to and read from the engines' stored bytes
// (host byte order: the bytes stay on the machine that wrote them, in its
// SQLite file).

#include <cstring>
#include <string>

namespace sonomap::mapping {

template <typename T>
void PutBytes(std::string& out, T v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}

// Reads a T at p and moves p past it; the caller has checked the length.
template <typename T>
T GetBytes(const char*& p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  p += sizeof v;
  return v;
}

}  // namespace sonomap::mapping
