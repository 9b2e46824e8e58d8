import { describe, expect, it } from "vitest";
import type { Site } from "../src/api.js";
import { siteChoices } from "../src/siteList.js";

const site = (name: string, extra: Partial<Site> = {}): Site => ({ name, resolution: 0.05, width: 10, height: 10, ...extra });

describe("site choices", () => {
  it("lists each site once, in the order given, and marks one whose every server is silent", () => {
    const choices = siteChoices([
      site("room", { shard: "s1" }),
      site("office", { shard: "s1" }),
      site("hall", { shard: "s2", shard_unreachable: "Connection refused" }),
      site("office", { shard: "s3", shard_unreachable: "Connection refused" }), // moved to s1: still answered there
    ]);
    expect(choices).toEqual([
      { name: "room", label: "room" },
      { name: "office", label: "office" },
      { name: "hall", label: "hall (its server does not answer)" },
    ]);
  });
  it("takes a single server's list as it is", () => {
    expect(siteChoices([site("lab")])).toEqual([{ name: "lab", label: "lab" }]);
  });
});
