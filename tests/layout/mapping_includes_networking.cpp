// Must NOT compile: mapping/ may not include networking. The layout test
// builds this against sonomap_mapping's include folders and expects the
// compiler to say the header is not there (README.md, "Layout").
#include "server/net/server.h"
