import { describe, expect, it } from "vitest";
import type { RestSource } from "../src/api.js";
import { historyOf, historySvg } from "../src/history.js";

const at = (x: number, y: number, level_db: number | null, extra: Partial<RestSource> = {}): RestSource => ({ id: "s", method: "fused", x, y, level_db, confidence: 0.9, ...extra });

describe("a source across sessions", () => {
  it("takes each session's nearest source within 0.5 m, else not heard", () => {
    const h = historyOf(2, 3, [
      { session: 1, sources: [at(2.1, 3, 60), at(2.3, 3, 70)] },
      { session: 2, sources: [at(5, 5, 80)] },
      { session: 3, sources: [at(2, 3.4, 64)] },
      { session: 4, sources: [at(2, 3, null, { probability: 0.8 })] },
    ]);
    expect(h).toEqual([
      { session: 1, heard: true, value: 60 },
      { session: 2, heard: false },
      { session: 3, heard: true, value: 64 },
      { session: 4, heard: true, value: 0.8 },
    ]);
  });
  it("plots a point per session, hollow where it was not heard", () => {
    const svg = historySvg(historyOf(2, 3, [{ session: 1, sources: [at(2, 3, 60)] }, { session: 2, sources: [] }, { session: 5, sources: [at(2, 3, 66)] }]), "dB SPL");
    expect(svg.match(/class="heard"/g)?.length).toBe(2);
    expect(svg.match(/class="not-heard"/g)?.length).toBe(1);
    expect(svg).toContain("session 5: 66.0 dB SPL");
    expect(historySvg([], "dB SPL")).toContain("no ended session yet");
  });
});
