// The viewer behind --auth, in a real browser: no token gives the sign-in
// form and 401s, a wrong token is refused, a viewer token gives the maps, an
// agent token cannot sign in, a page of another origin cannot open the
// live channel with the signed-in cookie (cross-site WebSocket hijacking),
// and signing out ends it.
//
//   node tests/browser/auth_test.mjs [--build build] [--out DIR]
import { createServer } from "node:http";
import { request } from "node:http";
import { writeFileSync } from "node:fs";
import { join } from "node:path";
import { args, check, failed, launch, patientMs, root, startAgent, startServer, tempDir, waitFor, watchConsole } from "./harness.mjs";

const opts = args();
const dir = tempDir("auth");
const tokens = { agent: "agent-token-0123456789abcdef", viewer: "viewer-token-0123456789abcdef", admin: "admin-token-0123456789abcdef" };
writeFileSync(join(dir, "tokens"), `${tokens.agent} agent r1\n${tokens.viewer} viewer\n${tokens.admin} admin\n`);
const server = await startServer(opts.build, { db: join(dir, "auth.db"), extra: ["--auth", join(dir, "tokens")] });
const site = "corridor";
// A short session, so the site and its maps exist.
const agent = startAgent(opts.build, {
  scenario: join(root, "robot_agent/scenarios/corridor-3src.json"), server, site, robot: "r1", dir, realtime: false,
  extra: ["--duration", "8", "--token", tokens.agent],
});
const agentExit = await agent.done;
check(agentExit.code === 0, `the agent streams with its token (exit ${agentExit.code}${agentExit.code ? `: ${agent.text.slice(-300)}` : ""})`);

// A raw WebSocket upgrade to /ws/viewer: the status the server answers.
function upgrade(headers) {
  return new Promise((resolve, reject) => {
    const req = request({
      host: "127.0.0.1", port: server.port, path: "/ws/viewer",
      headers: { Connection: "Upgrade", Upgrade: "websocket", "Sec-WebSocket-Version": "13", "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==", Host: `127.0.0.1:${server.port}`, ...headers },
    });
    req.on("upgrade", (res, socket) => {
      socket.destroy();
      resolve(res.statusCode);
    });
    req.on("response", (res) => {
      res.resume();
      resolve(res.statusCode);
    });
    req.on("error", reject);
    req.setTimeout(5000, () => req.destroy(new Error("timeout")));
    req.end();
  });
}

// Another site's page, on another port of the same machine (same site as
// far as SameSite goes: the cookie goes along, the Origin is its own).
const evil = createServer((_, res) => {
  res.writeHead(200, { "Content-Type": "text/html" });
  res.end(`<!doctype html><script>
    const ws = new WebSocket("ws://127.0.0.1:${server.port}/ws/viewer");
    ws.onopen = () => (window.result = "open");
    ws.onerror = () => (window.result = "refused");
  </script>`);
});
await new Promise((r) => evil.listen(0, "127.0.0.1", r));
const evilUrl = `http://127.0.0.1:${evil.address().port}/`;

const browser = await launch();
try {
  const context = await browser.newContext();
  const page = await context.newPage();
  const seen = watchConsole(page);
  seen.expect = /401|403|Unauthorized|Forbidden/; // what the test asks for and is refused on purpose
  await page.goto(`${server.url}/#site=${site}`);
  await waitFor("the sign-in form", () => page.locator("#signin").isVisible(), patientMs);
  check(true, "no token: the page shows its sign-in form");
  const restStatus = await page.evaluate(async () => (await fetch("/api/v1/sites")).status);
  check(restStatus === 401, `no token: REST answers 401 (${restStatus})`);
  check((await upgrade({})) === 401, "no token: /ws/viewer refuses the upgrade with 401");

  await page.fill("#token", "not-a-token-0123456789");
  await page.click("#signin-form button");
  await waitFor("the refusal", async () => (await page.locator("#signin-error").textContent()).length > 0, patientMs);
  check((await page.locator("#signin-error").textContent()).includes("token refused") && (await page.locator("#signin").isVisible()), "a wrong token is refused and the form stays");
  await page.fill("#token", tokens.agent);
  await page.click("#signin-form button");
  await waitFor("the agent refusal", async () => (await page.locator("#signin-error").textContent()).includes("agent"), patientMs);
  check(true, "an agent token cannot sign in to the viewer");

  await page.fill("#token", tokens.viewer);
  await page.click("#signin-form button");
  await waitFor("the snapshot", () => page.evaluate(() => window.__sonomap.snapshots >= 1), patientMs);
  check(!(await page.locator("#signin").isVisible()), "a viewer token: the form closes and the maps arrive over /ws/viewer");
  const cookies = await context.cookies(server.url);
  const session = cookies.find((c) => c.name === "sonomap_session");
  check(session && session.httpOnly && session.sameSite === "Strict" && session.expires > Date.now() / 1000,
    `the sign-in is an HttpOnly, SameSite=Strict cookie with an expiry (${session && new Date(session.expires * 1000).toISOString()})`);
  check(!(await page.evaluate(() => document.cookie.includes("sonomap_session"))), "the page's scripts cannot read it");
  const signedIn = await page.evaluate(async () => [(await fetch("/api/v1/sites")).status, (await fetch("/api/v1/whoami").then((r) => r.json())).role]);
  check(seen.expected.every((e) => !/WebSocket/.test(e)), "a signed-out page opened no WebSocket to be refused");
  check(signedIn[0] === 200 && signedIn[1] === "viewer", `signed in, REST answers with the cookie (${signedIn})`);
  const rebuild = await page.evaluate(async (s) => (await fetch(`/api/v1/sites/${s}/rebuild`, { method: "POST" })).status, site);
  check(rebuild === 403, `a viewer may not change anything (rebuild: ${rebuild})`);
  await page.screenshot({ path: join(opts.out, "viewer-signed-in.png") });

  // The cookie does not open the channel from anywhere else.
  const cookie = `sonomap_session=${session.value}`;
  check((await upgrade({ Cookie: cookie, Origin: server.url })) === 101, "the cookie with this server's Origin opens /ws/viewer");
  check((await upgrade({ Cookie: cookie, Origin: "http://evil.example" })) === 403, "the cookie with another Origin is refused (403)");
  check((await upgrade({ Cookie: cookie })) === 403, "the cookie without an Origin is refused (403)");
  check((await upgrade({ Authorization: `Bearer ${tokens.viewer}` })) === 101, "a bearer token needs no Origin (programs, not browsers)");
  const other = await context.newPage();
  await other.goto(evilUrl);
  const result = await waitFor("the other page's attempt", () => other.evaluate(() => window.result), patientMs);
  check(result === "refused", `a page of another origin cannot open the channel with the signed-in browser's cookie (${result})`);
  await other.close();

  await page.click("#logout");
  await page.waitForLoadState();
  await waitFor("the sign-in form again", () => page.locator("#signin").isVisible(), patientMs);
  const after = await page.evaluate(async () => (await fetch("/api/v1/sites")).status);
  check(after === 401, `signing out ends the session (REST: ${after})`);
  check((await upgrade({ Cookie: cookie, Origin: server.url })) === 401, "and the old cookie no longer opens the channel");
  check(seen.errors.length === 0, `no unexpected console errors (${seen.errors.join("; ") || "none"})`);
} finally {
  await browser.close();
  evil.close();
  await server.stop();
}
if (failed()) {
  console.log(`${failed()} check(s) failed`);
  process.exit(1);
}
