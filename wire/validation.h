#pragma once
// What a Hello and a Frame must be on the wire: the server checks every one
// it receives, and `sonomap-agent frames` checks a frames file with the same
// rules. Every check returns an error that names the field and the value;
// nothing here trusts the wire.

#include <cstdint>

#include "common/status.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "sensor/session_shape.h"

namespace sonomap::sensor {

// Checks a Hello: robot id and site names, the array, processing, lasers and
// (when present) the prior map. Returns the shape its frames must have.
Result<SessionShape> ValidateHello(const v1::Hello& hello);

// Checks a frame against its session: seq > 0, every number finite and in
// its range, scans of the Hello's methods, azimuths and band (the STFT bins
// of its processing) with a unit their method can have, laser scans of
// declared lasers with the Hello's mounting, angles, range and size, ranges
// >= 0 or +inf (no return), and time strictly after `previous_time_unix_ns`
// (pass INT64_MIN for the first frame, or to check a stored frame again).
Status ValidateFrame(const v1::Frame& frame, const SessionShape& shape, int64_t previous_time_unix_ns);

}  // namespace sonomap::sensor
