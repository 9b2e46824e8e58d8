import { describe, expect, it } from "vitest";
import { Backoff } from "../src/reconnect.js";
import { formatAngle, formatLevel, formatTime, markerSize } from "../src/format.js";

describe("format", () => {
  it("writes angles in degrees in [0, 360) and levels with their unit", () => {
    expect(formatAngle(-Math.PI / 2)).toBe("270°");
    expect(formatAngle(undefined)).toBe("–");
    expect(formatLevel(71.26)).toBe("71.3 dB SPL");
    expect(formatLevel(NaN)).toBe("–");
  });

  it("writes times with their zone: UTC, or the browser's with its name", () => {
    expect(formatTime("2026-12-15T06:11:20Z", "utc")).toBe("2026-12-15 06:11:20 UTC");
    expect(formatTime("2026-12-15T06:11:20.5Z", "local")).toMatch(/^2026-12-1[45] \d\d:\d\d:20 \S+$/);
    expect(formatTime(null, "utc")).toBe("–");
    expect(formatTime("yesterday", "utc")).toBe("yesterday");
  });

  it("sizes markers by level among those shown, else by probability, within bounds", () => {
    expect(markerSize(70, undefined, 70)).toBe(48); // the loudest
    expect(markerSize(60, undefined, 70)).toBe(34); // 10 dB down of 20
    expect(markerSize(40, undefined, 70)).toBe(20); // 20 dB down or more
    expect(markerSize(55, undefined)).toBe(48); // alone, it is the loudest
    expect(markerSize(undefined, 0.5)).toBe(34);
    expect(markerSize(undefined, undefined)).toBe(24);
  });
});

describe("Backoff", () => {
  it("doubles up to its ceiling and starts over after a connection holds", () => {
    const b = new Backoff(250, 2000);
    expect([b.next(), b.next(), b.next(), b.next(), b.next()]).toEqual([250, 500, 1000, 2000, 2000]);
    b.reset();
    expect(b.next()).toBe(250);
  });
});
