// The viewer as a person reads and uses it (issue 25), in a real browser
// against a real server fed by a real agent on the 20 m x 20 m hall: the
// intensity layer's few cells can be seen, levels say dB SPL and their
// band, every mark has a key, the list filters and centres the map on a
// source, the cursor reads out x, y and the value under it, the exports
// download, times carry their zone (or UTC), and a bad bookmark says what
// is wrong and shows what exists, a 10-minute session's timeline scrubs
// frame by frame (while a third robot streams) with the site's sources as
// they stood, and a source's level is plotted by session. Saves a
// screenshot of each view and prints the scrub's time per step.
//
//   node tests/browser/readable_test.mjs [--build build] [--out DIR]
import { writeFileSync } from "node:fs";
import { join } from "node:path";
import { args, check, failed, getJson, launch, patientMs, scenarioFor, startAgent, startServer, tempDir, waitFor, watchConsole } from "./harness.mjs";

const opts = args();
const dir = tempDir("readable");
const site = "hall";
const server = await startServer(opts.build, { db: join(dir, "readable.db") });
// As fast as they can (the test is about the page, not the timing): r1 one
// loop, r2 twenty (31 s each: a 10-minute session for the timeline).
const agents = [
  startAgent(opts.build, { scenario: scenarioFor(dir, "tests/browser/hall20.json", "r1", [3, 1.5, 0], [[16, 1.5], [16, 3], [3, 3], [3, 1.5]]),
                           server, site, robot: "r1", dir, realtime: false }),
  startAgent(opts.build, { scenario: scenarioFor(dir, "tests/browser/hall20.json", "r2", [17.3, 4, 90], [[17.3, 15], [16, 15], [16, 4], [17.3, 4]], 20),
                           server, site, robot: "r2", dir, realtime: false }),
];
const browser = await launch();
const figures = {};
try {
  for (const agent of agents) {
    const exit = await agent.done;
    check(exit.code === 0, `${agent.name} streamed its loops and exited 0${exit.code === 0 ? "" : `: ${agent.text.slice(-500)}`}`);
  }
  await waitFor("the sessions' ends", async () => (await getJson(server, `/api/v1/sites/${site}/sessions`)).every((s) => s.ended_at), patientMs);
  // The mapping feed runs behind the ingest: a session's sources are kept
  // once the feed has applied its last frame, and then the maps hold it all.
  const ids = (await getJson(server, `/api/v1/sites/${site}/sessions`)).map((s) => s.id);
  await waitFor("the maps to hold every frame", async () => {
    for (const id of ids) if ((await fetch(`${server.url}/api/v1/sites/${site}/sources?method=intensity&session=${id}`)).status !== 200) return false;
    return true;
  }, patientMs);
  const rest = await waitFor("the intensity sources", async () => {
    const list = await getJson(server, `/api/v1/sites/${site}/sources?method=intensity`);
    return list.length > 0 && list;
  }, patientMs);

  // In Berlin, so that local time and UTC differ (an hour in winter).
  const page = await browser.newPage({ viewport: { width: 1400, height: 900 }, timezoneId: "Europe/Berlin" });
  const consoleSeen = watchConsole(page);
  await page.goto(`${server.url}/#site=${site}&map=intensity/max`);
  await waitFor("the snapshot", () => page.evaluate(() => window.__sonomap.snapshots >= 1 && window.__sonomap.paints >= 1), patientMs);

  // What was observed can be seen: the layer's few cells are painted as
  // discs at least 7 px across on the screen. With the whole site in view
  // (zoom 5: a 5 cm cell is 1.6 px) every observed cell's disc reaches two
  // cells out each way (7 px across); close up (zoom 8: 12.8 px a cell) each
  // cell is large enough itself and is painted alone, as REST has it.
  const layer = await getJson(server, `/api/v1/sites/${site}/layers/intensity`);
  const cells = layer.values.flatMap((v, i) => (v === null ? [] : [i]));
  const paintedAt = (zoom) =>
    page.evaluate(([z, cells]) => {
      window.__sonomap.setView(10, 10, z);
      const canvas = document.querySelectorAll("canvas.leaflet-image-layer")[1];
      const { width, height } = canvas;
      const data = canvas.getContext("2d").getImageData(0, 0, width, height).data;
      const at = (x, y) => x >= 0 && y >= 0 && x < width && y < height && data[((height - 1 - y) * width + x) * 4 + 3] > 0;
      let painted = 0, reached = 0;
      for (let i = 3; i < data.length; i += 4) if (data[i]) painted++;
      for (const i of cells) {
        const x = i % width, y = Math.floor(i / width);
        if ([[2, 0], [-2, 0], [0, 2], [0, -2]].every(([dx, dy]) => at(x + dx, y + dy) || x + dx < 0 || y + dy < 0 || x + dx >= width || y + dy >= height)) reached++;
      }
      return { painted, reached };
    }, [zoom, cells]);
  const far = await paintedAt(5), near = await paintedAt(8);
  check(cells.length > 0 && far.reached === cells.length && near.painted === cells.length,
        `the intensity layer's ${cells.length} observed cells are drawn large enough to see: each a disc two cells out (7 px across) with the site in view (${far.reached} of ${cells.length}, ${far.painted} pixels), each cell alone close up (${near.painted} pixels)`);
  await paintedAt(5);

  // Levels say what they are: dB SPL re 1 m, and the band.
  const unit = (await page.locator("#legend .ticks").textContent()) ?? "";
  check(/dB SPL re 1 m, [\d.]+-[\d.]+ kHz/.test(unit), `the legend says dB SPL re 1 m and the band (${unit})`);
  await page.selectOption("#source-method", "engine");
  await waitFor("the intensity list", async () => (await page.locator("#sources tbody tr").count()) === rest.length, patientMs);
  const unitLine = await page.locator("#level-unit").textContent();
  check(unitLine.includes(rest[0].level_unit), `the list says its levels' unit and band (${unitLine})`);
  const key = await page.locator("#key").textContent();
  check(key.includes("rose") && key.includes("the way it faces") && key.includes("robot"), `every mark has a key (${key.slice(0, 120)}...)`);

  // Find and follow a source: the filter, a click that centres on it.
  await page.fill("#source-filter", "zzzz");
  check((await page.locator("#sources tbody tr").count()) === 0 && (await page.locator("#sources-mode").textContent()).includes("matches the filter"),
        "a filter that matches nothing empties the list and says so");
  const wanted = rest[rest.length - 1];
  const number = `#${rest.length}`;
  await page.fill("#source-filter", number);
  check((await page.locator("#sources tbody tr").count()) === 1, `the filter ${number} finds that source alone`);
  await page.locator("#sources tbody tr").first().click();
  const centre = await waitFor("the map centred on the source", async () => {
    const v = await page.evaluate(() => window.__sonomap.mapView());
    return Math.hypot(v.x - wanted.x, v.y - wanted.y) < 0.05 && v.zoom >= 6 && v;
  }, patientMs).catch(() => page.evaluate(() => window.__sonomap.mapView()));
  check(Math.hypot(centre.x - wanted.x, centre.y - wanted.y) < 0.05 && centre.zoom >= 6,
        `clicking it centres and zooms the map on it (${centre.x.toFixed(2)}, ${centre.y.toFixed(2)} at zoom ${centre.zoom} for (${wanted.x}, ${wanted.y}))`);
  const box = await page.locator("#map").boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  const readout = await page.locator("#readout").textContent();
  const [, rx, ry] = /x (-?[\d.]+) m, y (-?[\d.]+) m/.exec(readout) ?? [];
  check(Math.hypot(Number(rx) - wanted.x, Number(ry) - wanted.y) < 0.1 && readout.includes("dB SPL"),
        `the cursor reads out x, y in site metres and the level under it (${readout})`);
  await page.screenshot({ path: join(opts.out, "readable-source.png") });
  await page.fill("#source-filter", "");

  // Take it away: every export downloads what it says.
  const fetched = await page.evaluate(async () => {
    const out = {};
    for (const id of ["export-png", "export-csv", "export-geojson", "export-ros"]) {
      const a = document.getElementById(id);
      const r = await fetch(a.href);
      const body = await r.arrayBuffer();
      out[id] = { status: r.status, type: r.headers.get("content-type") ?? "", bytes: body.byteLength, text: id === "export-csv" ? new TextDecoder().decode(body) : "", name: a.download };
    }
    return out;
  });
  check(fetched["export-png"].status === 200 && fetched["export-png"].type === "image/png", `the map exports as a PNG (${fetched["export-png"].bytes} bytes, ${fetched["export-png"].name})`);
  const csv = fetched["export-csv"].text.trim().split("\n");
  check(csv[0].startsWith("rank,x_m,y_m,level_db,level_unit") && csv.length === rest.length + 1, `the sources export as CSV, a row each (${csv.length - 1} rows, ${fetched["export-csv"].name})`);
  check(fetched["export-geojson"].status === 200, `and as GeoJSON (${fetched["export-geojson"].bytes} bytes)`);
  check(fetched["export-ros"].status === 200 && fetched["export-ros"].type === "application/zip", `the ROS map exports as a zip (${fetched["export-ros"].bytes} bytes)`);
  const png = await page.evaluate(async (u) => [...new Uint8Array(await (await fetch(u)).arrayBuffer())], `/api/v1/sites/${site}/layers/intensity.png`);
  writeFileSync(join(opts.out, "readable-intensity-render.png"), Buffer.from(png));

  // Times with their zone, or UTC.
  await page.selectOption("#time-zone", "utc");
  const utc = await page.locator("#sessions tbody tr td").nth(2).textContent();
  check(/^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC$/.test(utc), `times in UTC when asked (${utc})`);
  await page.selectOption("#time-zone", "local");
  const local = await page.locator("#sessions tbody tr td").nth(2).textContent();
  const hour = (t) => Number(t.slice(11, 13));
  check(/^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d (CET|CEST|GMT\+[12])$/.test(local) && (hour(local) - hour(utc) + 24) % 24 >= 1,
        `else in the browser's zone, named (${local} in Berlin)`);

  // Look back: the 10-minute session's timeline, scrubbed step by step
  // while a third robot streams live on the same site (in real time, so
  // that its frames arrive throughout).
  const sessions = await getJson(server, `/api/v1/sites/${site}/sessions`);
  const long = sessions.find((x) => x.robot === "r2");
  const live = startAgent(opts.build, { scenario: scenarioFor(dir, "tests/browser/hall20.json", "r3", [10, 10, 0], [[12, 10], [12, 12], [10, 12], [10, 10]], 10),
                                        server, site, robot: "r3", dir, realtime: true });
  agents.push(live);
  await waitFor("r3's frames", async () => (await getJson(server, `/api/v1/sites/${site}/sessions`)).some((x) => x.robot === "r3" && x.frame_count > 20), patientMs);
  await page.locator("#sessions tbody tr").filter({ hasText: "r2" }).locator("button", { hasText: "timeline" }).click();
  await waitFor("the timeline", () => page.locator("#timeline").isVisible(), patientMs);
  const steps = Number(await page.locator("#timeline-slider").getAttribute("max")) + 1;
  figures.timeline_frames = steps;
  figures.timeline_duration_s = (await getJson(server, `/api/v1/sessions/${long.id}/timeline?max_frames=2`)).duration_s;
  figures.timeline_bytes = (await (await fetch(`${server.url}/api/v1/sessions/${long.id}/timeline`)).arrayBuffer()).byteLength;
  check(steps === long.frame_count && figures.timeline_duration_s > 590,
        `the timeline holds every frame of the ${figures.timeline_duration_s.toFixed(0)} s session (${steps} of ${long.frame_count})`);
  const scrubbed = await page.evaluate(async (n) => {
    const slider = document.getElementById("timeline-slider");
    const before = window.__sonomap.scrubMs.length;
    for (let k = 0; k < 40; ++k) {
      slider.value = String(Math.round(((n - 1) * k) / 39));
      slider.dispatchEvent(new Event("input"));
      await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
    }
    return window.__sonomap.scrubMs.slice(before);
  }, steps);
  const sorted = [...scrubbed].sort((a, b) => a - b);
  figures.scrub_ms = { steps: scrubbed.length, p50: sorted[Math.floor(sorted.length / 2)], p95: sorted[Math.floor(sorted.length * 0.95)], max: sorted[sorted.length - 1] };
  check(scrubbed.length === 40, `40 steps across the session, each measured from the slider to its frame on screen (p95 ${figures.scrub_ms.p95?.toFixed(1)} ms)`);
  const streamed = await getJson(server, `/api/v1/sites/${site}/sessions`);
  check(streamed.some((x) => x.robot === "r3" && x.status === "open") && live.exited === null,
        `r3 was streaming throughout the scrub (${streamed.find((x) => x.robot === "r3")?.frame_count} frames)`);
  const told = await page.locator("#timeline-time").textContent();
  check(/^t = [\d.]+ s of [\d.]+ s, frame \d+/.test(told) && (await page.locator(".leaflet-overlay-pane path").count()) > 1,
        `each step shows where the robot was, its path and its peaks as rays (${told.slice(0, 90)}...)`);
  // The sources as the map stood: at the session's start (r1's session
  // ended before it), along it, and at its end (the site's answer once both
  // had ended; r3 came after).
  const history = (await getJson(server, `/api/v1/sessions/${long.id}/timeline?max_frames=2`)).sources_history;
  figures.timeline_states = history.length;
  check(history.length >= Math.floor(figures.timeline_duration_s / 30),
        `the server kept the map's state ${history.length} times along the ${figures.timeline_duration_s.toFixed(0)} s session (every 30 s, and its end)`);
  const listAt = async (value) => {
    await page.evaluate((v) => {
      const slider = document.getElementById("timeline-slider");
      slider.value = String(v);
      slider.dispatchEvent(new Event("input"));
    }, value);
    return { title: await page.locator("#sources-title").textContent(), rows: await page.locator("#sources tbody tr").count() };
  };
  const atStart = await listAt(0), atEnd = await listAt(steps - 1);
  const counts = history.map((h) => h.sources.length);
  check(atStart.title.includes(`t = 0 s of session ${long.id}`) && atStart.rows === counts[0] &&
          atEnd.title.includes(`of session ${long.id}`) && atEnd.rows === counts[counts.length - 1] && new Set(counts).size > 1,
        `the list shows the sources as they stood: ${atStart.rows} at the start, ${atEnd.rows} at the end (REST's states: ${counts.join(", ")}) — "${atEnd.title}"`);
  await listAt(Math.round(steps / 3));
  await page.screenshot({ path: join(opts.out, "readable-timeline.png") });
  await page.locator("#live").click();
  check(!(await page.locator("#timeline").isVisible()) && (await page.locator("#sources-title").textContent()).includes("live"),
        "\"live\" closes the timeline and lists the live sources again");

  // A source by session: did it get louder? (Each ended session: r3's is open.)
  await waitFor("a live source", async () => (await page.locator("#sources tbody tr").count()) > 0, patientMs);
  await page.locator("#sources tbody tr").first().click();
  await waitFor("the plot by session", async () => (await page.locator("#details-history svg circle").count()) === sessions.length, patientMs)
    .catch(() => null);
  const points = await page.locator("#details-history svg circle").count();
  check(points === sessions.length, `the details plot the source's level in each of the ${sessions.length} ended sessions (${points} points)`);
  await page.screenshot({ path: join(opts.out, "readable-history.png") });
  check(consoleSeen.errors.length === 0, `no errors in the console (${consoleSeen.errors.join("; ") || "none"})`);

  // Bookmarks that fail loudly.
  const lost = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  await lost.goto(`${server.url}/#site=nosuch`);
  await waitFor("a notice", () => lost.locator("#notice").isVisible(), patientMs);
  const notice = await lost.locator("#notice").textContent();
  check(notice.includes('site "nosuch" does not exist') && notice.includes(site), `#site=nosuch says so and names the sites (${notice})`);
  check((await lost.locator("#site").inputValue()) === site, "and shows a site that exists");
  await lost.close();
  // A fresh page (the one before would write its own map into the hash).
  const bogusPage = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  await bogusPage.goto(`${server.url}/#site=${site}&map=bogus`);
  await waitFor("the default map", () => bogusPage.evaluate(() => window.__sonomap.snapshots >= 1), patientMs);
  const bogus = await bogusPage.locator("#notice").textContent();
  const options = await bogusPage.locator("#layer option").count();
  check(bogus.includes('map "bogus/"') && bogus.includes("expected one of") && options > 1,
        `#map=bogus says what is wrong and shows the default map, with ${options} maps to choose from (${bogus})`);
  await bogusPage.screenshot({ path: join(opts.out, "readable-bad-bookmark.png") });
  await bogusPage.close();
} finally {
  await browser.close();
  for (const agent of agents) await agent.stop();
  await server.stop();
}
writeFileSync(join(opts.out, "readable-figures.json"), JSON.stringify(figures, null, 2) + "\n");
const s = figures.scrub_ms ?? {};
console.log(["| measure (a 10-minute session, 20 m x 20 m at 5 cm, a third robot streaming) | value | target |", "|---|---|---|",
  `| timeline: frames answered | ${figures.timeline_frames} of ${figures.timeline_duration_s?.toFixed(0)} s (${(figures.timeline_bytes / 1e6).toFixed(2)} MB of JSON) | |`,
  `| timeline: states of the map's sources | ${figures.timeline_states} | |`,
  `| timeline scrub, per step: p50 | ${s.p50?.toFixed(1)} ms | |`,
  `| timeline scrub, per step: p95 (${s.steps} steps) | ${s.p95?.toFixed(1)} ms | ≤ 200 ms |`,
  `| timeline scrub, per step: max | ${s.max?.toFixed(1)} ms | |`].join("\n"));
console.log(`screenshots and figures: ${opts.out}`);
if (failed()) {
  console.log(`${failed()} check(s) failed`);
  process.exit(1);
}
