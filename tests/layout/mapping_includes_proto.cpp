// Must NOT compile: mapping/ may not include the generated protobuf
// messages. The layout test builds this against sonomap_mapping's include
// folders and expects the compiler to say the header is not there (README.md,
// "Layout").
#include "proto/sonomap/v1/agent.pb.h"
