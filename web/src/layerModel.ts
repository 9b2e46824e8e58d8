// One map layer as the viewer holds it: the values of the prior map's cells
// (row-major, row 0 at the minimum y, NaN where the map holds nothing),
// brought up to date by the server's deltas, and painted into RGBA pixels
// (row 0 at the top, as canvases store them).

export interface ColourScale {
  min: number;
  max: number;
  unit: string;
  fixed: boolean; // a probability's [0, 1]; else the finite values' range
}

export class LayerModel {
  readonly width: number;
  readonly height: number;
  readonly values: Float32Array;
  version = 0;

  constructor(width: number, height: number, values: ArrayLike<number>) {
    if (values.length !== width * height)
      throw new Error(`layer: expected ${width * height} values (${width} x ${height}), got ${values.length}`);
    this.width = width;
    this.height = height;
    this.values = Float32Array.from(values);
  }

  // Applies a delta; returns how many cells it set. Indices outside the grid
  // are an error (a delta for another layer or grid), and nothing is applied.
  applyDelta(indices: ArrayLike<number>, values: ArrayLike<number>): number {
    if (indices.length !== values.length)
      throw new Error(`delta: ${indices.length} indices but ${values.length} values`);
    const n = this.values.length;
    for (let i = 0; i < indices.length; ++i)
      if (indices[i] < 0 || indices[i] >= n) throw new Error(`delta: cell ${indices[i]} outside the ${n} cells`);
    for (let i = 0; i < indices.length; ++i) this.values[indices[i]] = values[i];
    return indices.length;
  }

  // The finite values' range; null when there are none.
  range(): { min: number; max: number } | null {
    let min = Infinity;
    let max = -Infinity;
    const values = this.values;
    for (let i = 0; i < values.length; ++i) {
      const v = values[i];
      if (!(v === v) || v === Infinity || v === -Infinity) continue; // NaN: empty
      if (v < min) min = v;
      if (v > max) max = v;
    }
    return min <= max ? { min, max } : null;
  }

  // The colour scale, as the server's PNG renders colour (the policy comes
  // with each layer, MapLayer.colour_range_db): a dB layer spans its loudest
  // value, rounded up to a whole dB, down rangeDb (quieter cells take the
  // foot); a probability [0, 1]; another unit (counts) [0, max(1, largest)].
  // rangeDb 0 on a dB layer: the values' whole range.
  scale(unit: string, rangeDb = 0): ColourScale | null {
    if (unit === "probability") return { min: 0, max: 1, unit, fixed: true };
    const r = this.range();
    if (!r) return null;
    if (!unit.startsWith("dB")) return { min: 0, max: Math.max(1, r.max), unit, fixed: false };
    if (rangeDb > 0) {
      const top = Math.ceil(r.max);
      return { min: top - rangeDb, max: top, unit, fixed: false };
    }
    // A flat map still gets a visible bar: 1 unit wide around its value.
    return r.max - r.min < 1e-6 ? { min: r.min - 0.5, max: r.max + 0.5, unit, fixed: false } : { ...r, unit, fixed: false };
  }

  // Whether few of the cells hold a value (under 1 in 20), as the intensity
  // map's, which holds only the cells its lasers saw: a line along the walls.
  sparse(): boolean {
    let finite = 0;
    for (let i = 0; i < this.values.length; ++i) if (Number.isFinite(this.values[i])) ++finite;
    return finite * 20 < this.values.length;
  }

  // RGBA pixels, top row first; empty cells transparent. `colour(t)` maps
  // t in [0, 1] to [r, g, b]. With stampCells > 0 each cell with a value is
  // painted as a disc of that radius (in cells), quietest first, so that a
  // sparse layer can be seen at any zoom (the server's PNG does the same).
  paint(scale: ColourScale | null, colour: (t: number) => [number, number, number], out?: Uint8ClampedArray<ArrayBuffer>, stampCells = 0): Uint8ClampedArray<ArrayBuffer> {
    const pixels = out ?? new Uint8ClampedArray(this.width * this.height * 4);
    pixels.fill(0);
    if (!scale) return pixels;
    const span = scale.max - scale.min;
    const table = colourTable(colour);
    if (stampCells > 0) {
      const cells: number[] = [];
      for (let i = 0; i < this.values.length; ++i) if (Number.isFinite(this.values[i])) cells.push(i);
      cells.sort((a, b) => this.values[a] - this.values[b]);
      const r = Math.ceil(stampCells);
      for (const i of cells) {
        const cx = i % this.width;
        const cy = (i - cx) / this.width;
        const t = Math.min(1, Math.max(0, (this.values[i] - scale.min) / span));
        const c = Math.round(t * 255) * 3;
        for (let dy = -r; dy <= r; ++dy)
          for (let dx = -r; dx <= r; ++dx) {
            const x = cx + dx;
            const y = cy + dy;
            if (x < 0 || y < 0 || x >= this.width || y >= this.height || dx * dx + dy * dy > stampCells * stampCells) continue;
            const p = ((this.height - 1 - y) * this.width + x) * 4;
            pixels[p] = table[c];
            pixels[p + 1] = table[c + 1];
            pixels[p + 2] = table[c + 2];
            pixels[p + 3] = 230;
          }
      }
      return pixels;
    }
    for (let y = 0; y < this.height; ++y) {
      const row = (this.height - 1 - y) * this.width;
      for (let x = 0; x < this.width; ++x) {
        const v = this.values[y * this.width + x];
        if (!Number.isFinite(v)) continue;
        const t = Math.min(1, Math.max(0, (v - scale.min) / span));
        const c = Math.round(t * 255) * 3;
        const p = (row + x) * 4;
        pixels[p] = table[c];
        pixels[p + 1] = table[c + 1];
        pixels[p + 2] = table[c + 2];
        pixels[p + 3] = 210;
      }
    }
    return pixels;
  }
}

// A table of 256 colours, made once per colour map: one lookup per cell, not
// a colour-map call.
const tables = new WeakMap<(t: number) => [number, number, number], Uint8ClampedArray>();
function colourTable(colour: (t: number) => [number, number, number]): Uint8ClampedArray {
  let table = tables.get(colour);
  if (!table) {
    table = new Uint8ClampedArray(256 * 3);
    for (let i = 0; i < 256; ++i) table.set(colour(i / 255), i * 3);
    tables.set(colour, table);
  }
  return table;
}

// The prior occupancy grid as RGBA pixels, top row first: free light,
// occupied dark, unknown grey (sonomap.v1.OccupancyGridMap's 0/100/255).
export function paintOccupancy(width: number, height: number, cells: Uint8Array): Uint8ClampedArray<ArrayBuffer> {
  if (cells.length !== width * height)
    throw new Error(`prior map: expected ${width * height} cells, got ${cells.length}`);
  const pixels = new Uint8ClampedArray(width * height * 4);
  for (let y = 0; y < height; ++y) {
    const row = (height - 1 - y) * width;
    for (let x = 0; x < width; ++x) {
      const c = cells[y * width + x];
      const grey = c === 255 ? 190 : c >= 50 ? 40 : 250;
      const p = (row + x) * 4;
      pixels[p] = pixels[p + 1] = pixels[p + 2] = grey;
      pixels[p + 3] = 255;
    }
  }
  return pixels;
}
