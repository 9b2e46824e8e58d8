// Must NOT compile: mapping/ may not include storage. The layout test builds
// this against sonomap_mapping's include folders and expects the compiler
// to say the header is not there (README.md, "Layout").
#include "server/storage/database.h"
