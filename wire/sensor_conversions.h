#pragma once
// ToProto/FromProto for the sensor types (Cartographer style, beside them).
// FromProto of the parts of a Hello validates them (they come from the wire);
// FromProto of a Frame converts only: the server validates a frame against
// its session first (wire/validation.h).

#include <optional>
#include <utility>

#include "common/status.h"
#include "proto/sonomap/v1/agent.pb.h"
#include "proto/sonomap/v1/sensors.pb.h"
#include "sensor/array_geometry.h"
#include "sensor/audio_scan.h"
#include "sensor/frame.h"
#include "sensor/laser.h"
#include "sensor/processing_options.h"

namespace sonomap::sensor {

v1::DoaMethod ToProto(DoaMethod m);
Result<DoaMethod> FromProto(v1::DoaMethod m);

v1::ArrayGeometry ToProto(const ArrayGeometry& array);
Result<ArrayGeometry> FromProto(const v1::ArrayGeometry& proto);

v1::ProcessingParameters ToProto(const ProcessingOptions& options);
// Validated against the array (errors name hello.processing.FIELD).
Result<ProcessingOptions> FromProto(const v1::ProcessingParameters& proto, const ArrayGeometry& array);

v1::LaserMounting ToProto(const LaserMounting& mounting);
Result<LaserMounting> FromProto(const v1::LaserMounting& proto);

// A scan's powers and a sweep's ranges travel compact (sensors.proto:
// levels in thousandths of a dB, as each step's change from the step
// before; ranges in millimetres, as steps from one value to the next), to
// 0.0005 dB and 0.5 mm; values the compact form
// cannot hold (negative, not finite: invalid, for the server to refuse)
// go as floats.
inline constexpr int32_t kSilentMilliDb = -300000;  // a power under 1e-30, read as 0
inline constexpr int32_t kNoReturnMm = -1;         // a range of +inf
// The powers and ranges of any form, decoded (the compact forms' differences
// summed; codes no agent sends, NaN).
std::vector<float> ScanPowers(const v1::AudioScan& scan);
// How many powers the scan holds, in whichever form, without decoding them.
size_t ScanPowerCount(const v1::AudioScan& scan);
// The first of the powers (as ScanPowers decodes them) that is not a finite
// power >= 0, with its index; none when every one is. The compact forms'
// codes are checked without decoding them (a pow each: validation reads
// every frame twice, at ingest and before the engines).
std::optional<std::pair<size_t, float>> FirstBadScanPower(const v1::AudioScan& scan);
std::vector<float> LaserRanges(const v1::LaserScan& scan);

v1::AudioScan ToProto(const AudioScan& scan);
AudioScan FromProto(const v1::AudioScan& proto);

v1::LaserScan ToProto(const LaserScan& scan);
LaserScan FromProto(const v1::LaserScan& proto);

v1::Frame ToProto(const Frame& frame);
Frame FromProto(const v1::Frame& proto);

}  // namespace sonomap::sensor
