// The viewer as a person reads and uses it (issue 25), in a real browser
// against a real server fed by a real agent on the 20 m x 20 m hall: the
// intensity layer's few cells can be seen, levels say dB SPL and their
// band, every mark has a key, the list filters and centres the map on a
// source, the cursor reads out x, y and the value under it, the exports
// download, times carry their zone (or UTC), and a bad bookmark says what
// is wrong and shows what exists. Saves a screenshot of each view.
//
//   node tests/browser/readable_test.mjs [--build build] [--out DIR]
import { writeFileSync } from "node:fs";
import { join } from "node:path";
import { args, check, failed, getJson, launch, patientMs, scenarioFor, startAgent, startServer, tempDir, waitFor, watchConsole } from "./harness.mjs";

const opts = args();
const dir = tempDir("readable");
const site = "hall";
const server = await startServer(opts.build, { db: join(dir, "readable.db") });
const agent = startAgent(opts.build, {
  scenario: scenarioFor(dir, "tests/browser/hall20.json", "r1", [3, 1.5, 0], [[16, 1.5], [16, 3], [3, 3], [3, 1.5]]),
  server,
  site,
  robot: "r1",
  dir,
  realtime: false, // as fast as it can: the test is about the page, not the timing
});
const browser = await launch();
try {
  const exit = await agent.done;
  check(exit.code === 0, `the agent streamed its loop and exited 0${exit.code === 0 ? "" : `: ${agent.text.slice(-500)}`}`);
  await waitFor("the session's end", async () => (await getJson(server, `/api/v1/sites/${site}/sessions`)).every((s) => s.ended_at), patientMs);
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
  // discs, many pixels each, not one pixel of a 400 x 400 canvas each.
  const layer = await getJson(server, `/api/v1/sites/${site}/layers/intensity`);
  const observed = layer.values.filter((v) => v !== null).length;
  const painted = await page.evaluate(() => {
    const canvas = document.querySelectorAll("canvas.leaflet-image-layer")[1];
    const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
    let n = 0;
    for (let i = 3; i < data.length; i += 4) if (data[i]) n++;
    return n;
  });
  check(observed > 0 && painted >= 4 * observed, `the intensity layer's ${observed} observed cells are painted large enough to see (${painted} pixels)`);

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
  check(consoleSeen.errors.length === 0, `no errors in the console (${consoleSeen.errors.join("; ") || "none"})`);

  // Bookmarks that fail loudly.
  const lost = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  await lost.goto(`${server.url}/#site=nosuch`);
  await waitFor("a notice", () => lost.locator("#notice").isVisible(), patientMs);
  const notice = await lost.locator("#notice").textContent();
  check(notice.includes('site "nosuch" does not exist') && notice.includes(site), `#site=nosuch says so and names the sites (${notice})`);
  check((await lost.locator("#site").inputValue()) === site, "and shows a site that exists");
  await lost.goto(`${server.url}/#site=${site}&map=bogus`);
  await lost.reload();
  await waitFor("the default map", () => lost.evaluate(() => window.__sonomap.snapshots >= 1), patientMs);
  const bogus = await lost.locator("#notice").textContent();
  const options = await lost.locator("#layer option").count();
  check(bogus.includes('map "bogus/"') && bogus.includes("expected one of") && options > 1,
        `#map=bogus says what is wrong and shows the default map, with ${options} maps to choose from (${bogus})`);
  await lost.screenshot({ path: join(opts.out, "readable-bad-bookmark.png") });
  await lost.close();
} finally {
  await browser.close();
  await agent.stop();
  await server.stop();
}
console.log(`screenshots: ${opts.out}`);
if (failed()) {
  console.log(`${failed()} check(s) failed`);
  process.exit(1);
}
