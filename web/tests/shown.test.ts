import { create } from "@bufbuild/protobuf";
import { describe, expect, it } from "vitest";
import type { RestSource } from "../src/api.js";
import { ViewerSourceSchema } from "../src/gen/sonomap/v1/viewer_pb.js";
import { colour, fromLive, fromRest, matchesFilter, rgbOf, sectorColourOn, sourcesCsv } from "../src/shown.js";

const rest = (extra: Partial<RestSource> = {}): RestSource => ({ id: "s1", method: "intensity", x: 2, y: 3, confidence: 0.7, ...extra });

describe("shown sources", () => {
  it("takes REST's degrees as radians and keeps a missing level missing", () => {
    const s = fromRest(rest({ direction_deg: 90, level_db: null, sectors: [{ from_deg: 0, to_deg: 30, level_db: null, count: 0 }] }));
    expect(s.directionRad).toBeCloseTo(Math.PI / 2);
    expect(s.levelDb).toBeUndefined();
    expect(s.sectors[0].toRad).toBeCloseTo(Math.PI / 6);
    expect(Number.isNaN(s.sectors[0].levelDb)).toBe(true); // unobserved: greyed by the rose
  });
  it("gives a confidence to the fused answer only (it names its engines)", () => {
    expect(fromRest(rest()).confidence).toBeUndefined();
    const fused = fromRest(rest({ method: "fused", engines: ["intensity", "triangulation"], placement: "free" }), "appeared");
    expect(fused.confidence).toBe(0.7);
    expect(fused.engines).toEqual(["intensity", "triangulation"]);
    expect(fused.label).toBe("appeared");
  });
  it("takes the live channel's source as it comes", () => {
    const live = create(ViewerSourceSchema, { x: 1, y: -2, levelDb: 61, directionRad: 1, onWall: true, sectors: [{ fromRad: 0, toRad: 1, levelDb: 60, count: 4 }] });
    const s = fromLive(live);
    expect([s.x, s.y, s.levelDb, s.directionRad, s.onWall]).toEqual([1, -2, 61, 1, true]);
    expect(s.sectors).toEqual([{ fromRad: 0, toRad: 1, levelDb: 60, count: 4 }]);
    expect(s.label).toBe("");
  });
});

describe("colours", () => {
  it("reads both CSS forms d3 writes", () => {
    expect(rgbOf("#440154")).toEqual([0x44, 0x01, 0x54]);
    expect(rgbOf("rgb(253, 231, 37)")).toEqual([253, 231, 37]);
    expect(rgbOf("nonsense")).toEqual([0, 0, 0]);
  });
  it("colours a sector on the layer's scale, clamped, and red on a probability layer", () => {
    const scale = { min: 40, max: 80, unit: "dB", fixed: false };
    const rgb = (t: number) => `rgb(${colour(t).join(",")})`;
    expect(sectorColourOn(scale, 40)).toBe(rgb(0));
    expect(sectorColourOn(scale, 60)).toBe(rgb(0.5));
    expect(sectorColourOn(scale, 95)).toBe(rgb(1));
    expect(sectorColourOn({ min: 0, max: 1, unit: "probability", fixed: true }, 0.5)).toBe("#e53935");
    expect(sectorColourOn(null, 60)).toBe("#e53935");
  });
});

describe("the source list's filter and export", () => {
  const fused = fromRest(rest({ method: "fused", engines: ["intensity", "triangulation"], placement: "on_wall", level_db: 61.234, level_unit: "dB SPL re 1 m, 1-5 kHz", direction_deg: 266 }));
  const ray = fromRest(rest({ method: "raytrace", x: 7.5, y: 1.25, probability: 0.91 }), "appeared");
  it("matches every word of the filter against what the row says", () => {
    expect(matchesFilter(fused, 1, "")).toBe(true);
    expect(matchesFilter(fused, 1, "on wall")).toBe(true);
    expect(matchesFilter(fused, 1, "triangulation #1")).toBe(true);
    expect(matchesFilter(fused, 1, "raytrace")).toBe(false);
    expect(matchesFilter(ray, 2, "appeared")).toBe(true);
    expect(matchesFilter(ray, 2, "7.50")).toBe(true);
    expect(matchesFilter(ray, 2, "#1")).toBe(false);
  });
  it("writes the shown sources as CSV with their units, quoted where needed", () => {
    const lines = sourcesCsv([fused, ray]).trimEnd().split("\n");
    expect(lines[0]).toBe("rank,x_m,y_m,level_db,level_unit,direction_deg,confidence,probability,uncertainty_m,placement,engines,change");
    expect(lines[1]).toBe('1,2,3,61.23,"dB SPL re 1 m, 1-5 kHz",266,0.7,,,on_wall,intensity triangulation,');
    expect(lines[2]).toBe("2,7.5,1.25,,,,,0.91,,,,appeared");
  });
});
