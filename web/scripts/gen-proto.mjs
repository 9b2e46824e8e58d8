// Generates the viewer's protobuf code (src/gen/) from ../proto with Debian's
// protoc and protoc-gen-es, so the browser decodes exactly the server's schema.
import { execFileSync } from "node:child_process";
import { mkdirSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const web = join(dirname(fileURLToPath(import.meta.url)), "..");
const proto = join(web, "..", "proto");
mkdirSync(join(web, "src", "gen"), { recursive: true });
execFileSync(
  "protoc",
  [
    `-I${proto}`,
    `--plugin=protoc-gen-es=${join(web, "node_modules", ".bin", "protoc-gen-es")}`,
    `--es_out=${join(web, "src", "gen")}`,
    "--es_opt=target=ts,import_extension=js",
    ...["geometry", "map", "viewer"].map((n) => join(proto, "sonomap", "v1", `${n}.proto`)),
  ],
  { stdio: "inherit" },
);
