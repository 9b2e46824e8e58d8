// The viewer in Debian's Chromium through a proxy in front of several
// servers (deploy/shards/), as a person uses it: signs in once, opens one
// site, then a site held by another server. Run by
// tests/containers/shards_test.py against its proxy:
//   node tests/browser/proxy_viewer.mjs --url http://127.0.0.1:PORT --token VIEWER --sites hall,yard
// Prints ok/FAIL lines; exits 1 on a failure.
import { check, failed, launch, patientMs, waitFor, watchConsole } from "./harness.mjs";

const opts = { url: null, token: null, sites: [] };
const argv = process.argv.slice(2);
for (let i = 0; i < argv.length; ++i) {
  if (argv[i] === "--url") opts.url = argv[++i];
  else if (argv[i] === "--token") opts.token = argv[++i];
  else if (argv[i] === "--sites") opts.sites = argv[++i].split(",");
  else throw new Error(`unknown argument ${argv[i]} (--url URL --token T --sites A,B)`);
}
if (!opts.url || !opts.token || opts.sites.length !== 2) throw new Error("needs --url, --token and --sites A,B (two sites on two servers)");
const [first, second] = opts.sites;

const browser = await launch();
try {
  const page = await browser.newPage();
  const seen = watchConsole(page);
  await page.goto(`${opts.url}/#site=${first}`);
  await waitFor("the sign-in form", () => page.locator("#signin").isVisible(), patientMs);
  await page.fill("#token", opts.token);
  await page.click("#signin-form button");
  await waitFor(`${first}'s snapshot`, () => page.evaluate(() => window.__sonomap.snapshots >= 1), patientMs);
  check(true, `signed in once through the proxy, ${first}'s map arrives over /ws/viewer?site=${first}`);
  const before = await page.evaluate(() => window.__sonomap.snapshots);
  await page.selectOption("#site", second);
  await waitFor(`${second}'s snapshot`, () => page.evaluate((b) => window.__sonomap.snapshots > b, before), patientMs);
  const rows = async () => page.locator("#sessions tbody tr").count();
  await waitFor(`${second}'s sessions`, async () => (await rows()) >= 1, patientMs);
  check(await page.locator("#site").inputValue() === second,
    `${second}, held by another server, opens with the same sign-in (its map and ${await rows()} session(s))`);
  check(seen.errors.length === 0, `no console or page errors (${seen.errors.slice(0, 3).join("; ")})`);
} finally {
  await browser.close();
}
process.exit(failed() ? 1 : 0);
