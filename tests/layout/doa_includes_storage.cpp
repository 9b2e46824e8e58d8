// Must NOT compile: the math (robot_agent/doa) may not include storage. The
// layout test builds this against sonomap_doa's include folders and expects
// the compiler to say the header is not there (README.md, "Layout").
#include "server/storage/database.h"
