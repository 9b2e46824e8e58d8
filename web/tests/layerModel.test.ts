import { describe, expect, it } from "vitest";
import { LayerModel, paintOccupancy } from "../src/layerModel.js";

const grey = (t: number): [number, number, number] => [Math.round(t * 255), Math.round(t * 255), Math.round(t * 255)];

describe("LayerModel", () => {
  it("applies deltas cell by cell, NaN clearing a cell", () => {
    const m = new LayerModel(3, 2, [NaN, NaN, NaN, NaN, NaN, NaN]);
    expect(m.range()).toBeNull();
    expect(m.applyDelta([1, 4], [50, 60])).toBe(2);
    expect(m.range()).toEqual({ min: 50, max: 60 });
    m.applyDelta([4], [NaN]);
    expect(m.range()).toEqual({ min: 50, max: 50 });
  });

  it("refuses a delta that does not fit the grid, and applies none of it", () => {
    const m = new LayerModel(2, 2, [1, 2, 3, 4]);
    expect(() => m.applyDelta([0, 4], [9, 9])).toThrow(/cell 4 outside the 4 cells/);
    expect(() => m.applyDelta([0], [9, 9])).toThrow(/1 indices but 2 values/);
    expect(Array.from(m.values)).toEqual([1, 2, 3, 4]);
    expect(() => new LayerModel(2, 2, [1])).toThrow(/expected 4 values/);
  });

  it("paints row 0 (minimum y) at the bottom, empty cells transparent", () => {
    // 2 x 2: bottom-left 0 dB, bottom-right empty, top row 10 dB.
    const m = new LayerModel(2, 2, [0, NaN, 10, 10]);
    const px = m.paint(m.scale("dB"), grey);
    const at = (x: number, yFromTop: number) => Array.from(px.slice((yFromTop * 2 + x) * 4, (yFromTop * 2 + x) * 4 + 4));
    expect(at(0, 1)).toEqual([0, 0, 0, 210]); // (0, 0): the scale's minimum
    expect(at(1, 1)[3]).toBe(0); // empty
    expect(at(0, 0)).toEqual([255, 255, 255, 210]); // (0, 1): the maximum
  });

  it("keeps probability on [0, 1] and widens a flat map's scale", () => {
    const p = new LayerModel(1, 2, [0.2, 0.4]);
    expect(p.scale("probability")).toMatchObject({ min: 0, max: 1, fixed: true });
    const flat = new LayerModel(1, 2, [60, 60]);
    expect(flat.scale("dB re 1 m")).toMatchObject({ min: 59.5, max: 60.5 });
  });

  it("colours as the server's PNG renders do, with the layer's colour_range_db", () => {
    const m = new LayerModel(1, 3, [20.2, 51.5, 64.3]);
    // The loudest cell rounded up to a whole dB, and 30 dB below it.
    expect(m.scale("dB re 1 m", 30)).toMatchObject({ min: 35, max: 65 });
    const px = m.paint(m.scale("dB re 1 m", 30), (t) => [t * 255, 0, 0]);
    expect(px[8]).toBe(0); // 20.2 dB (y = 0, the bottom row): below the foot, drawn at it
    expect(px[0]).toBe(Math.round(((64.3 - 35) / 30) * 255)); // the top row: y = 2
    // Counts from 0 to the largest, at least 1.
    expect(m.scale("frames")?.min).toBe(0);
    expect(m.scale("frames")?.max).toBeCloseTo(64.3, 4);
    expect(new LayerModel(1, 1, [0.5]).scale("frames")).toMatchObject({ min: 0, max: 1 });
  });
});

describe("paintOccupancy", () => {
  it("draws free light, occupied dark, unknown grey, flipped to the top row first", () => {
    const px = paintOccupancy(3, 1, new Uint8Array([0, 100, 255]));
    expect([px[0], px[4], px[8]]).toEqual([250, 40, 190]);
    const two = paintOccupancy(1, 2, new Uint8Array([100, 0]));
    expect([two[0], two[4]]).toEqual([250, 40]); // row 1 (free) on top
    expect(() => paintOccupancy(2, 2, new Uint8Array(3))).toThrow(/expected 4 cells/);
  });
});

describe("LayerModel stamps", () => {
  it("paints a sparse layer's cells as discs, the loudest on top", () => {
    const values = new Float32Array(9 * 9).fill(NaN);
    values[4 * 9 + 4] = 10; // the centre
    values[4 * 9 + 5] = 5; // its quieter neighbour
    const m = new LayerModel(9, 9, values);
    expect(m.sparse()).toBe(true);
    const red = (t: number): [number, number, number] => [t * 255, 0, 0];
    const scale = { min: 0, max: 10, unit: "dB", fixed: false };
    const plain = m.paint(scale, red);
    const alpha = (px: Uint8ClampedArray, x: number, y: number) => px[((8 - y) * 9 + x) * 4 + 3];
    expect(alpha(plain, 4, 6)).toBe(0); // two cells above: empty
    const stamped = m.paint(scale, red, undefined, 2);
    expect(alpha(stamped, 4, 6)).toBeGreaterThan(0); // within the disc of radius 2
    expect(alpha(stamped, 6, 6)).toBe(0); // a corner outside it
    expect(stamped[((8 - 4) * 9 + 5) * 4]).toBe(255); // the centre's disc covers its quieter neighbour
    expect(new LayerModel(2, 1, [1, 2]).sparse()).toBe(false);
  });
});
