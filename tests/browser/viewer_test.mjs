// The viewer in a real browser against a real server fed by three real
// agents on a 20 m x 20 m site at 5 cm cells (tests/browser/hall20.json):
// the page loads, the map and layer render and their pixels change as
// frames arrive, the robots move, the sources match REST's, a source's rose
// opens on a click, layers and sessions switch, and the page recovers after
// the server restarts. It prints what it measured (ingest-to-pixels latency
// with three robots, the initial load) and saves screenshots.
//
//   node tests/browser/viewer_test.mjs [--build build] [--out DIR]
// (make bench runs it too, for its table of figures).
import { writeFileSync } from "node:fs";
import { join } from "node:path";
import { args, check, failed, getJson, launch, patientMs, percentile, scenarioFor, startAgent, startServer, tempDir, waitFor, watchConsole } from "./harness.mjs";

const opts = args();
const dir = tempDir("viewer");
const db = join(dir, "viewer.db");
const site = "hall";
const world = "tests/browser/hall20.json";
// Three loops in three parts of the hall, each past a machine on a wall,
// 25-36 s at 0.8 m/s.
const robots = [
  ["r1", [3, 1.5, 0], [[16, 1.5], [16, 3], [3, 3], [3, 1.5]]],
  ["r2", [17.3, 4, 90], [[17.3, 15], [16, 15], [16, 4], [17.3, 4]]],
  ["r3", [1.5, 17, -90], [[1.5, 9], [3, 9], [3, 17], [1.5, 17], [1.5, 12]]],
];

const figures = {};
let server = await startServer(opts.build, { db });
const agents = [];
const browser = await launch();
try {
  const [first, ...others] = robots;
  agents.push(startAgent(opts.build, { scenario: scenarioFor(dir, world, ...first), server, site, robot: first[0], dir }));
  await waitFor("the site", async () => (await getJson(server, "/api/v1/sites")).some((s) => s.name === site), patientMs);

  const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  const consoleSeen = watchConsole(page);
  await page.goto(`${server.url}/#site=${site}`);
  await waitFor("the first snapshot", () => page.evaluate(() => window.__sonomap.snapshots >= 1), patientMs);
  check(await page.locator("#connection.live").count() === 1, "the connection indicator says live");
  const geometry = await page.evaluate(() => {
    const [prior, layer] = document.querySelectorAll("canvas.leaflet-image-layer");
    return { prior: [prior.width, prior.height], layer: [layer.width, layer.height] };
  });
  check(geometry.prior[0] === 400 && geometry.prior[1] === 400 && geometry.layer[0] === 400, `the 20 m x 20 m site is drawn at 5 cm cells (${geometry.prior})`);
  for (const r of others) agents.push(startAgent(opts.build, { scenario: scenarioFor(dir, world, ...r), server, site, robot: r[0], dir }));

  // The heatmap's pixels: how many cells are painted, and a hash of them.
  const heat = () =>
    page.evaluate(() => {
      const canvas = document.querySelectorAll("canvas.leaflet-image-layer")[1];
      const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
      let painted = 0, hash = 0;
      for (let i = 3; i < data.length; i += 4) if (data[i]) { painted++; hash = (hash * 31 + data[i - 3] * 7 + data[i - 2] * 3 + data[i - 1] + i) | 0; }
      return { painted, hash };
    });
  const before = await heat();
  await waitFor("three live robots", () => page.evaluate(() => [...document.querySelectorAll("#robots li")].filter((li) => li.textContent.includes("live")).length === 3), patientMs);
  const robotMarkers = await waitFor("three robot markers", async () => {
    const n = await page.locator(".robot-icon").count();
    return n === 3 && n;
  }, patientMs).catch(() => page.locator(".robot-icon").count());
  check(robotMarkers === 3, `each robot has its marker with heading (${robotMarkers})`);
  // How soon the pixels change depends on the machine's load, not on the
  // viewer: wait for it, within the one wide bound.
  const after = await waitFor("the heatmap's pixels to change", async () => {
    const now = await heat();
    return now.painted > before.painted && now.hash !== before.hash && now;
  }, patientMs).catch(() => heat());
  check(after.painted > before.painted && after.hash !== before.hash, `the heatmap's pixels change as frames arrive (${before.painted} -> ${after.painted} cells painted)`);
  // The legend spans the server's colour policy: the loudest 30 dB.
  const ticks = (await page.locator("#legend .ticks span").allTextContents()).map((t) => parseFloat(t));
  check(ticks.length === 3 && Math.abs(ticks[2] - ticks[0] - 30) < 0.01, `the legend spans the loudest 30 dB, as the PNG renders do (${ticks.join(", ")})`);
  // Ingest-to-pixels latency, while the three robots stream: at least 12 s,
  // and on until ten deltas have arrived (a loaded machine sends fewer).
  const latencyStart = await page.evaluate(() => window.__sonomap.latenciesMs.length);
  const windowStart = Date.now();
  await page.waitForTimeout(12000);
  await waitFor("ten deltas", () => page.evaluate((k) => window.__sonomap.latenciesMs.length >= k + 10, latencyStart), patientMs).catch(() => null);
  const windowS = Math.round((Date.now() - windowStart) / 1000);
  const live = await page.evaluate(() => window.__sonomap);
  const latencies = live.latenciesMs.slice(latencyStart);
  figures.latency_three_robots_ms = { deltas: latencies.length, p50: percentile(latencies, 50), p95: percentile(latencies, 95), max: Math.max(...latencies) };
  check(latencies.length > 0, `deltas reach the page with three robots (${latencies.length} in ${windowS} s)`);
  await page.screenshot({ path: join(opts.out, "viewer-live.png") });

  for (const a of agents) {
    let timer;
    const exit = await Promise.race([a.done, new Promise((r) => (timer = setTimeout(() => r(null), 300000)))]);
    clearTimeout(timer);
    check(exit && exit.code === 0, `${a.name} streamed its loop and exited 0${exit && exit.code === 0 ? "" : `: ${a.text.slice(-500)}`}`);
  }

  // Sources in the list where REST has them (once the feed has stored the ends):
  // first the site's one answer (the engines fused, REST's default), then the
  // shown map's engine alone.
  let rest = [];
  const listMatches = (path, allowEmpty = false) => async () => {
    rest = await getJson(server, path);
    const rows = await page.evaluate(() => [...document.querySelectorAll("#sources tbody tr")].map((r) => [Number(r.dataset.x), Number(r.dataset.y)]));
    return (allowEmpty || rest.length > 0) && rows.length === rest.length && rows.every(([x, y], i) => Math.abs(x - rest[i].x) < 0.01 && Math.abs(y - rest[i].y) < 0.01);
  };
  // The answer lists the sources more likely right than not (it may hold
  // none on a short run); "doubtful too" lists every fused source.
  let matched = await waitFor("the list to match REST's fused answer", listMatches(`/api/v1/sites/${site}/sources`, true), patientMs).catch((e) => String(e));
  check(matched === true, `the sources in the list are REST's fused answer, in its order (${rest.length}: ${rest.map((s) => `(${s.x.toFixed(2)}, ${s.y.toFixed(2)})`).join(" ")})`);
  const confident = rest.length;
  check((await page.locator("#sources-title").textContent()).includes("fused"), "the list says it is the fused answer");
  await page.locator("#source-doubtful").check();
  matched = await waitFor("the list to match every fused source", listMatches(`/api/v1/sites/${site}/sources?min_confidence=0`), patientMs).catch((e) => String(e));
  check(matched === true && rest.length >= confident,
        `"doubtful too": the list is every fused source, REST's min_confidence=0, in its order (${rest.length}, of which ${confident} confident)`);
  await page.locator("#sources tbody tr").first().click();
  await waitFor("the fused details", () => page.locator("#details").isVisible(), patientMs);
  const facts = await page.locator("#details-facts").textContent();
  check(facts.includes("found by") && facts.includes("confidence") && facts.includes("placement"),
        `a fused source's details say which engines found it, its confidence and placement (${facts.slice(0, 160)})`);
  await page.selectOption("#source-method", "engine");
  matched = await waitFor("the list to match REST", listMatches(`/api/v1/sites/${site}/sources?method=intensity`), patientMs).catch((e) => String(e));
  check(matched === true, `the map's engine alone: the sources in the list are REST's, in its order (${rest.length}: ${rest.map((s) => `(${s.x.toFixed(2)}, ${s.y.toFixed(2)})`).join(" ")})`);

  await page.locator("#sources tbody tr").first().click();
  await waitFor("the details", () => page.locator("#details").isVisible(), patientMs);
  const sectors = await page.locator("#details-rose path.sector").count();
  check(sectors === rest[0].sectors.length && sectors > 0, `clicking a source shows its rose with its ${rest[0].sectors.length} sectors (${sectors})`);
  const unobserved = rest[0].sectors.filter((s) => s.count === 0).length;
  check((await page.locator("#details-rose path.unobserved").count()) === unobserved, `unobserved sectors are greyed (${unobserved})`);
  const href = await page.locator("#details-link").getAttribute("href");
  check(href === `/api/v1/sites/${site}/sources?method=intensity`, `the details link to the source's REST URL (${href})`);
  const seen = await waitFor("sessions seen", async () => {
    const t = await page.locator("#details-facts dd").last().textContent();
    return t !== "…" && t;
  }, patientMs);
  check(/^\d+( to \d+)?$/.test(seen), `the details say which sessions heard it (${seen})`);
  await page.locator(".source-icon").first().click();
  check(await page.locator("#details").isVisible(), "a marker on the map opens the details too");

  // Another engine's layer.
  const snapshots = await page.evaluate(() => window.__sonomap.snapshots);
  await page.selectOption("#layer", "raytrace/probability");
  await waitFor("the raytrace snapshot", () => page.evaluate((n) => window.__sonomap.snapshots > n, snapshots), patientMs);
  check((await page.locator("#legend").getAttribute("title")) === "probability", "switching to the ray tracer's layer shows a probability legend");
  check((await page.locator("#sources-title").textContent()).includes("raytrace"), "and the ray tracer's sources");

  // Sessions: one session's sources, and what changed between two.
  const sessionRows = await page.locator("#sessions tbody tr").count();
  check(sessionRows === 3, `the session list has the three sessions (${sessionRows})`);
  await page.selectOption("#layer", "intensity/max");
  await waitFor("the intensity snapshot", () => page.evaluate((n) => window.__sonomap.snapshots > n + 1, snapshots), patientMs);
  await page.locator("#sessions tbody tr").first().locator("button", { hasText: "sources" }).click();
  await waitFor("a session's sources", async () => (await page.locator("#sources-title").textContent()).includes("end of session"), patientMs);
  const firstSession = (await getJson(server, `/api/v1/sites/${site}/sessions`))[0].id;
  const sessionSources = await getJson(server, `/api/v1/sites/${site}/sources?method=intensity&session=${firstSession}`);
  check((await page.locator("#sources tbody tr").count()) === sessionSources.length, `one session's sources are shown (${sessionSources.length})`);
  await page.locator("#compare").click();
  await waitFor("changes", async () => (await page.locator("#sources-title").textContent()).startsWith("Changes"), patientMs);
  const title = await page.locator("#sources-title").textContent();
  check(/Changes, session \d+ → \d+/.test(title), `comparing two sessions lists the changes (${title}: ${await page.locator("#sources tbody tr").count()} rows)`);
  await page.screenshot({ path: join(opts.out, "viewer-changes.png") });
  await page.locator("#live").click();

  // A fresh page on the full map: the initial load.
  const second = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  const secondConsole = watchConsole(second);
  await second.goto(`${server.url}/#site=${site}`);
  await waitFor("the second page's first paint", () => second.evaluate(() => window.__sonomap.loadMs !== null), patientMs);
  figures.initial_load_ms = await second.evaluate(() => window.__sonomap.loadMs);
  check(secondConsole.errors.length === 0, `a fresh page logs no errors (${secondConsole.errors.join("; ")})`);
  await second.close();

  // The server restarts: the page says so and comes back by itself.
  consoleSeen.expect = /WebSocket|ERR_CONNECTION_REFUSED|Failed to load resource/;
  const port = server.port;
  const before_restart = await page.evaluate(() => window.__sonomap.snapshots);
  await server.stop();
  await waitFor("offline", async () => (await page.locator("#connection.offline").count()) === 1, patientMs);
  check(true, `the indicator shows the server gone (${await page.locator("#connection").textContent()})`);
  server = await startServer(opts.build, { db, port });
  await waitFor("back", () => page.evaluate((n) => window.__sonomap.snapshots > n, before_restart), patientMs);
  check(await page.locator("#connection.live").count() === 1, "after the restart it reconnects by itself and gets a new snapshot");
  consoleSeen.expect = null;
  await page.waitForTimeout(500);
  const errors = consoleSeen.errors.concat(await page.evaluate(() => window.__sonomap.errors));
  check(errors.length === 0, `no errors in the console (${errors.join("; ") || "none"}; ${consoleSeen.expected.length} expected while the server was down)`);
  await page.screenshot({ path: join(opts.out, "viewer-after-restart.png") });
} finally {
  await browser.close();
  for (const a of agents) await a.stop();
  await server.stop();
}

const l = figures.latency_three_robots_ms ?? {};
writeFileSync(join(opts.out, "viewer-figures.json"), JSON.stringify(figures, null, 2) + "\n");
const table = [
  "| measure (three robots, 20 m x 20 m at 5 cm, loopback) | value | target |",
  "|---|---|---|",
  `| ingest-to-pixels latency, p50 | ${l.p50?.toFixed(0)} ms | |`,
  `| ingest-to-pixels latency, p95 (${l.deltas} deltas) | ${l.p95?.toFixed(0)} ms | ≤ 150 ms |`,
  `| ingest-to-pixels latency, max | ${l.max?.toFixed(0)} ms | |`,
  `| initial load of the site, full map | ${figures.initial_load_ms?.toFixed(0)} ms | ≤ 1000 ms |`,
];
console.log(table.join("\n"));
console.log(`screenshots and figures: ${opts.out}`);
if (failed()) {
  console.log(`${failed()} check(s) failed`);
  process.exit(1);
}
