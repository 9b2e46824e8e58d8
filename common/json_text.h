#pragma once
// JSON text for people and programs alike. Boost.JSON 1.81 writes every
// double in scientific notation with 17 digits ("8.898E0",
// "9.900000000000001E-1"); this writes the shortest decimal that reads back
// as the same double ("8.898", "0.99"), as JavaScript and Python do, and
// everything else as Boost.JSON does. Every JSON document Sonomap answers
// or writes goes through it.

#include <string>

#include <boost/json.hpp>

namespace sonomap {

std::string JsonText(const boost::json::value& value);

}  // namespace sonomap
