// What the browser tests share: a real sonomap-server on a free loopback
// port with a fresh SQLite file, real agents streaming simulated worlds to
// it, and Debian's Chromium driven by playwright-core (never a downloaded
// browser). Every wait is bounded.
import { spawn } from "node:child_process";
import { mkdirSync, mkdtempSync, readFileSync, writeFileSync } from "node:fs";
import { createRequire } from "node:module";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

export const root = join(dirname(fileURLToPath(import.meta.url)), "..", "..");
// playwright-core lives with the viewer's packages (web/package.json).
const requireFromWeb = createRequire(join(root, "web", "package.json"));
const { chromium } = requireFromWeb("playwright-core");

export function args() {
  const out = { build: join(root, "build"), out: null };
  const argv = process.argv.slice(2);
  for (let i = 0; i < argv.length; ++i) {
    if (argv[i] === "--build") out.build = argv[++i];
    else if (argv[i] === "--out") out.out = argv[++i];
    else throw new Error(`unknown argument ${argv[i]} (--build DIR, --out DIR)`);
  }
  out.out ??= join(out.build, "browser-artifacts");
  mkdirSync(out.out, { recursive: true });
  return out;
}

export const tempDir = (name) => mkdtempSync(join(tmpdir(), `sonomap-${name}-`));

// The bound of a wait for something the page or the server will do. A wait
// ends as soon as its condition holds, so the bound costs nothing when all
// is well; it is wide for a machine loaded by another build, where the CI
// has run these steps five times slower than an idle machine.
export const patientMs = 90000;

export async function waitFor(what, fn, timeoutMs = 30000, everyMs = 100) {
  const until = Date.now() + timeoutMs;
  let last;
  while (Date.now() < until) {
    try {
      last = await fn();
      if (last) return last;
    } catch (e) {
      last = e;
    }
    await new Promise((r) => setTimeout(r, everyMs));
  }
  throw new Error(`timed out after ${timeoutMs} ms waiting for ${what} (last: ${last})`);
}

// A process whose output is kept; `stop()` sends SIGTERM and waits.
function run(cmd, argv, name) {
  const child = spawn(cmd, argv, { stdio: ["ignore", "pipe", "pipe"] });
  const p = { child, text: "", name, exited: null };
  child.stdout.on("data", (d) => (p.text += d));
  child.stderr.on("data", (d) => (p.text += d));
  p.done = new Promise((resolve) => child.on("exit", (code, signal) => resolve((p.exited = { code, signal }))));
  p.stop = async (signal = "SIGTERM") => {
    if (p.exited) return p.exited;
    child.kill(signal);
    return p.done;
  };
  return p;
}

export async function startServer(build, { db, port = 0, extra = [] }) {
  const server = run(join(build, "bin", "sonomap-server"), ["--db", db, "--listen", `127.0.0.1:${port}`, "--web", join(build, "web"), ...extra], "server");
  const m = await waitFor("the server to listen", () => /listening on http:\/\/127\.0\.0\.1:(\d+)/.exec(server.text) || (server.exited && Promise.reject(new Error(server.text))), 20000, 20);
  server.port = Number(m[1]);
  server.url = `http://127.0.0.1:${server.port}`;
  return server;
}

// The test world in a fresh file, with this robot's start and path.
export function scenarioFor(dir, base, robot, start, path, loops = 1) {
  const scenario = JSON.parse(readFileSync(join(root, base), "utf8"));
  scenario.robot.start = start;
  scenario.robot.path = path;
  scenario.robot.loops = loops;
  const file = join(dir, `${robot}.json`);
  writeFileSync(file, JSON.stringify(scenario));
  return file;
}

export function startAgent(build, { scenario, server, site, robot, dir, realtime = true, extra = [] }) {
  const argv = ["simulate", "--scenario", scenario, "--server", `ws://127.0.0.1:${server.port}`, "--site", site, "--robot", robot,
    "--spool", join(dir, `spool-${robot}.db`), "--quiet", ...(realtime ? ["--realtime"] : []), ...extra];
  return run(join(build, "bin", "sonomap-agent"), argv, `agent ${robot}`);
}

export async function getJson(server, path, headers = {}) {
  const r = await fetch(`${server.url}${path}`, { headers });
  if (!r.ok) throw new Error(`${path}: ${r.status} ${await r.text()}`);
  return r.json();
}

export async function launch() {
  const browser = await chromium.launch({
    executablePath: "/usr/bin/chromium",
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
      "--disable-sync", "--no-first-run", "--disable-quic"],
  });
  return browser;
}

// Console errors and page errors, but for those a test expects (a reconnect
// while the server is down is logged as a failed WebSocket by the browser).
export function watchConsole(page) {
  const seen = { errors: [], expected: [], expect: null };
  page.on("console", (m) => {
    if (m.type() !== "error") return;
    (seen.expect && seen.expect.test(m.text()) ? seen.expected : seen.errors).push(m.text());
  });
  page.on("pageerror", (e) => seen.errors.push(`pageerror: ${e.message}`));
  return seen;
}

export function percentile(values, p) {
  if (!values.length) return NaN;
  const sorted = [...values].sort((a, b) => a - b);
  return sorted[Math.min(sorted.length - 1, Math.ceil((p / 100) * sorted.length) - 1)];
}

let failures = 0;
export function check(condition, message) {
  if (condition) {
    console.log(`ok   ${message}`);
  } else {
    failures++;
    console.log(`FAIL ${message}`);
  }
}
export const failed = () => failures;
