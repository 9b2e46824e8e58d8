#!/usr/bin/env python3
"""Every code folder keeps a README that says what it owns and what it may
include (issue 22, "House"): a folder with C++ sources has a README.md that
names each of its headers (`name.h`, as the file tables do) and says what
it may include. So a header added without a word in its folder's README
fails here. Standard library only.

  tests/layout/readmes_test.py [REPO]
"""

import os
import re
import sys

REPO = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# The trees of the product's C++ code (proto/ holds .proto files, described
# in proto/README.md; tests/ and web/ in their own READMEs).
TREES = ["common", "mapping", "sensor", "wire", "robot_agent", "server"]


def main():
    problems = []
    folders = 0
    for tree in TREES:
        for folder, _, files in os.walk(os.path.join(REPO, tree)):
            headers = sorted(f for f in files if f.endswith(".h") or f.endswith(".h.in"))
            if not any(f.endswith((".cpp", ".h")) for f in files):
                continue
            folders += 1
            rel = os.path.relpath(folder, REPO)
            readme = os.path.join(folder, "README.md")
            if not os.path.exists(readme):
                problems.append(f"{rel}/: no README.md (what the folder owns, what it may include, its files)")
                continue
            text = re.sub(r"\s+", " ", open(readme, encoding="utf-8").read())
            for h in headers:
                if not re.search(r"`(?:[\w./]*/)?" + re.escape(h) + r"`", text):
                    problems.append(f"{rel}/README.md: does not name `{h}`")
            if "may include" not in text.lower():
                problems.append(f"{rel}/README.md: does not say what the folder may include (\"May include: ...\")")
    for p in problems:
        print("FAIL " + p)
    print(f"{folders} code folders, {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
