import { describe, expect, it } from "vitest";
import { Backoff } from "../src/reconnect.js";
import { formatAngle, formatLevel, markerSize } from "../src/format.js";

describe("format", () => {
  it("writes angles in degrees in [0, 360) and levels with their unit", () => {
    expect(formatAngle(-Math.PI / 2)).toBe("270°");
    expect(formatAngle(undefined)).toBe("–");
    expect(formatLevel(71.26)).toBe("71.3 dB");
    expect(formatLevel(NaN)).toBe("–");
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
