// Must NOT compile: sensor/ may not include the generated protobuf
// messages. The layout test builds this against sonomap_sensor's include
// folders and expects the compiler to say the header is not there (README.md,
// "Layout").
#include "proto/sonomap/v1/sensors.pb.h"
