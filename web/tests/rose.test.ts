import { describe, expect, it } from "vitest";
import { roseSvg, roseWedges } from "../src/rose.js";

const six = (levels: (number | null)[]) =>
  levels.map((l, i) => ({ fromRad: (i * Math.PI) / 3, toRad: ((i + 1) * Math.PI) / 3, levelDb: l ?? NaN, count: l === null ? 0 : 5 }));

describe("rose", () => {
  it("gives the loudest sector the rim and greys the unobserved ones", () => {
    const w = roseWedges(six([70, 60, null, 50, null, 70]), 100, 20);
    expect(w.map((x) => x.observed)).toEqual([true, true, false, true, false, true]);
    const radius = (path: string) => Number(/A([\d.]+),/.exec(path)![1]);
    expect(radius(w[0].path)).toBeCloseTo(49);
    expect(radius(w[1].path)).toBeCloseTo(49 * (0.25 + 0.75 * 0.5)); // 10 dB down of 20
    expect(radius(w[3].path)).toBeCloseTo(49 * 0.25); // 20 dB down: the inner ring
  });

  it("spans the server's policy, 15 dB, unless a layer says otherwise", () => {
    const radius = (path: string) => Number(/A([\d.]+),/.exec(path)![1]);
    const w = roseWedges(six([70, 62.5, null, 55, null, 70]), 100);
    expect(radius(w[1].path)).toBeCloseTo(49 * (0.25 + 0.75 * 0.5)); // 7.5 dB down of 15
    expect(radius(w[3].path)).toBeCloseTo(49 * 0.25);
    expect(roseSvg(six([70, 62.5, null, 55, null, 70]), 100, { rangeDb: 30 })).not.toEqual(roseSvg(six([70, 62.5, null, 55, null, 70]), 100));
  });

  it("draws world angles counterclockwise from +x with y up", () => {
    // One sector from 0 to 90 degrees: from the right edge to the top.
    const [w] = roseWedges([{ fromRad: 0, toRad: Math.PI / 2, levelDb: 60, count: 1 }], 100);
    expect(w.path).toMatch(/^M50.00,50.00 L99.00,50.00 A49.00,49.00 0 0 0 50.00,1.00 Z$/);
  });

  it("handles a sector across 0 degrees and marks the main direction", () => {
    const [w] = roseWedges([{ fromRad: (5 * Math.PI) / 3, toRad: 0, levelDb: 60, count: 1 }], 100);
    expect(w.path).toContain(" 0 0 0 99.00,50.00"); // ends on +x, the short way
    const svg = roseSvg(six([70, 60, null, 50, null, 70]), 80, { directionRad: Math.PI });
    expect(svg.match(/class="sector observed"/g)).toHaveLength(4);
    expect(svg.match(/class="sector unobserved"/g)).toHaveLength(2);
    expect(svg).toMatch(/class="direction" x1="40" y1="40" x2="1.00" y2="40.00"/);
  });
});
