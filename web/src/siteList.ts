// The site picker's entries from GET /api/v1/sites. Behind a proxy in front
// of several servers (deploy/shards/README.md) the list is every server's,
// each site with its shard: a site moved between servers is listed by both
// (one choice here: the proxy routes its name), and a site whose server does
// not answer is marked, when no listing of it answers. Pure (tests/siteList.test.ts).
import type { Site } from "./api.js";

export interface SiteChoice {
  name: string;
  label: string;
}

export function siteChoices(sites: Site[]): SiteChoice[] {
  const down = new Map<string, boolean>(); // name -> every listing of it unreachable
  for (const s of sites) down.set(s.name, (down.get(s.name) ?? true) && s.shard_unreachable !== undefined);
  return [...down.keys()].map((name) => ({ name, label: down.get(name) ? `${name} (its server does not answer)` : name }));
}
