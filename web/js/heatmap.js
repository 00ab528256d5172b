// The map view's heatmap, drawn on a <canvas>: square cells coloured by value with a colour
// scale and its legend (with the unit), axes in metres with ticks, the details of the cell under
// the pointer (or the keyboard's cursor) as text in the DOM, and a click (or Enter) on a cell
// handing its cuboid to the page. Every label is canvas text or a text node, never markup.
// What was painted stays on the element: `element.drawn` (the grid as drawn), `element.cellCentre`
// (a cell's place on the screen) and `element.colourOf` (a value's colour), so that a test reads
// the drawing itself.

// Colour stops, low to high: Viridis (plotly's and matplotlib's), and ColorBrewer's RdYlGn for
// speed limits (a low permitted speed is red).
const SCALES = {
  viridis: ['#440154', '#48186a', '#472d7b', '#424086', '#3b528b', '#33638d', '#2c728e', '#26828e',
    '#21918c', '#1fa088', '#28ae80', '#3fbc73', '#5ec962', '#84d44b', '#addc30', '#d8e219', '#fde725'],
  rdylgn: ['#a50026', '#d73027', '#f46d43', '#fdae61', '#fee08b', '#ffffbf', '#d9ef8b', '#a6d96a',
    '#66bd63', '#1a9850', '#006837'],
};
const STEPS = 256;  // colours per scale
const WIDTH = 636;  // canvas size in CSS pixels
const HEIGHT = 440;
const MARGIN = { left: 62, right: 96, top: 12, bottom: 46 };
const LEGEND = { gap: 18, width: 16 };
const BACKGROUND = '#ffffff';
const EMPTY = '#eeeeee';  // the plot area where no cuboid is
const INK = '#333333';
const FONT = '12px system-ui, sans-serif';

function rgbOf(hex) {
  return [1, 3, 5].map((k) => parseInt(hex.slice(k, k + 2), 16));
}

// `STEPS` colours interpolated between a scale's stops, as [r, g, b].
function table(stops) {
  const rgb = stops.map(rgbOf);
  return Array.from({ length: STEPS }, (_, k) => {
    const at = (k / (STEPS - 1)) * (rgb.length - 1);
    const lo = Math.min(Math.floor(at), rgb.length - 2);
    const t = at - lo;
    return rgb[lo].map((c, n) => Math.round(c + t * (rgb[lo + 1][n] - c)));
  });
}
const TABLES = Object.fromEntries(Object.entries(SCALES).map(([k, stops]) => [k, table(stops)]));

/** Round tick values over [lo, hi]: steps of 1, 2 or 5 times a power of ten, about `count`. */
export function ticks(lo, hi, count) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / count;
  const power = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * power).find((s) => s >= raw * (1 - 1e-9));
  const out = [];
  for (let k = Math.ceil(lo / step - 1e-9); k * step <= hi + step * 1e-9 && out.length <= 2 * count + 2; ++k) {
    out.push(Number((k * step).toPrecision(12)));
  }
  return out;
}

/** A value for people: 4 significant digits. */
function short(value) {
  return Number(value.toPrecision(4)).toString();
}

/**
 * A heatmap in `container`. `onHover(cuboidId)` and `onClick(cuboidId)` are called for cells that
 * show a cuboid. Returns `draw(grid)`, where grid is { x, y (cell centres, m), side (m), z and ids
 * (rows of columns; null where no value or no cuboid), title, unit, scale: 'viridis' | 'rdylgn' }.
 */
export function heatmapChart(container, { onHover, onClick }) {
  const title = document.createElement('p');
  title.className = 'chart-title';
  const canvas = document.createElement('canvas');
  canvas.tabIndex = 0;
  const details = document.createElement('p');
  details.className = 'note heatmap-hover';
  details.setAttribute('aria-live', 'polite');
  const PROMPT = 'Point at a cell (or focus the chart and use the arrow keys) for its value.';
  details.textContent = PROMPT;
  container.append(title, canvas, details);
  const ratio = window.devicePixelRatio || 1;
  canvas.width = Math.round(WIDTH * ratio);
  canvas.height = Math.round(HEIGHT * ratio);
  canvas.style.width = `${WIDTH}px`;  // CSSOM, which the page's style policy allows
  canvas.style.height = `${HEIGHT}px`;
  const context = canvas.getContext('2d');

  let grid = null;
  let layout = null;  // where the cells are, in CSS pixels of the canvas
  let cursor = null;  // the highlighted cell: { j, i }

  // The cells' place: square cells (the same metres per pixel on both axes), row 0 at the bottom.
  function place(g) {
    const plotW = WIDTH - MARGIN.left - MARGIN.right;
    const plotH = HEIGHT - MARGIN.top - MARGIN.bottom;
    const columns = g.x.length;
    const rows = g.y.length;
    const cell = Math.min(plotW / Math.max(columns, 1), plotH / Math.max(rows, 1));
    return { cell, left: MARGIN.left, bottom: MARGIN.top + plotH, width: cell * columns, height: cell * rows,
      x0: (g.x[0] ?? 0) - g.side / 2, y0: (g.y[0] ?? 0) - g.side / 2, metre: cell / g.side };
  }

  function range(g) {
    let lo = Infinity;
    let hi = -Infinity;
    for (const row of g.z) {
      for (const v of row) {
        if (v === null) continue;
        lo = Math.min(lo, v);
        hi = Math.max(hi, v);
      }
    }
    return lo <= hi ? { lo, hi } : null;
  }

  function colourOf(value) {
    if (value === null || !grid || !grid.range) return null;
    const { lo, hi } = grid.range;
    const t = hi > lo ? (value - lo) / (hi - lo) : 0.5;
    return TABLES[grid.scale][Math.max(0, Math.min(STEPS - 1, Math.round(t * (STEPS - 1))))];
  }

  // A cell's edges in canvas pixels, rounded so that neighbours share an edge.
  function edges(j, i) {
    const l = Math.round(layout.left + i * layout.cell);
    const r = Math.round(layout.left + (i + 1) * layout.cell);
    const b = Math.round(layout.bottom - j * layout.cell);
    const t = Math.round(layout.bottom - (j + 1) * layout.cell);
    return { l, t, w: r - l, h: b - t };
  }

  function paint() {
    context.setTransform(ratio, 0, 0, ratio, 0, 0);
    context.fillStyle = BACKGROUND;
    context.fillRect(0, 0, WIDTH, HEIGHT);
    if (!grid) return;
    if (!grid.x.length || !grid.y.length) {
      context.fillStyle = INK;
      context.font = FONT;
      context.textAlign = 'center';
      context.fillText('No cuboid in this view.', WIDTH / 2, HEIGHT / 2);
      return;
    }
    context.fillStyle = EMPTY;
    context.fillRect(layout.left, layout.bottom - layout.height, layout.width, layout.height);
    for (let j = 0; j < grid.y.length; ++j) {
      for (let i = 0; i < grid.x.length; ++i) {
        const rgb = colourOf(grid.z[j][i]);
        if (!rgb) continue;
        const e = edges(j, i);
        context.fillStyle = `rgb(${rgb[0]},${rgb[1]},${rgb[2]})`;
        context.fillRect(e.l, e.t, e.w, e.h);
      }
    }
    axes();
    legend();
    if (cursor) {
      const e = edges(cursor.j, cursor.i);
      context.strokeStyle = '#000000';
      context.lineWidth = 2;
      context.strokeRect(e.l + 1, e.t + 1, Math.max(e.w - 2, 1), Math.max(e.h - 2, 1));
    }
  }

  function axes() {
    const { left, bottom, width, height, x0, y0, metre } = layout;
    context.strokeStyle = INK;
    context.fillStyle = INK;
    context.font = FONT;
    context.lineWidth = 1;
    context.strokeRect(left - 0.5, bottom - height - 0.5, width + 1, height + 1);
    context.textAlign = 'center';
    context.textBaseline = 'top';
    for (const v of ticks(x0, x0 + width / metre, 6)) {
      const px = Math.round(left + (v - x0) * metre) + 0.5;
      context.beginPath();
      context.moveTo(px, bottom);
      context.lineTo(px, bottom + 5);
      context.stroke();
      context.fillText(String(v), px, bottom + 7);
    }
    context.fillText('x (m)', left + width / 2, bottom + 26);
    context.textAlign = 'right';
    context.textBaseline = 'middle';
    for (const v of ticks(y0, y0 + height / metre, 6)) {
      const py = Math.round(bottom - (v - y0) * metre) + 0.5;
      context.beginPath();
      context.moveTo(left - 5, py);
      context.lineTo(left, py);
      context.stroke();
      context.fillText(String(v), left - 7, py);
    }
    context.save();
    context.translate(14, bottom - height / 2);
    context.rotate(-Math.PI / 2);
    context.textAlign = 'center';
    context.fillText('y (m)', 0, 0);
    context.restore();
  }

  // The colour bar right of the cells: its unit above, the values' ticks beside it.
  function legend() {
    if (!grid.range) return;
    const { lo, hi } = grid.range;
    const left = layout.left + layout.width + LEGEND.gap;
    const top = MARGIN.top + 18;
    const height = HEIGHT - MARGIN.bottom - top;
    const colours = TABLES[grid.scale];
    for (let y = 0; y < height; ++y) {
      const rgb = colours[Math.round((1 - y / Math.max(height - 1, 1)) * (STEPS - 1))];
      context.fillStyle = `rgb(${rgb[0]},${rgb[1]},${rgb[2]})`;
      context.fillRect(left, top + y, LEGEND.width, 1);
    }
    context.strokeStyle = INK;
    context.strokeRect(left - 0.5, top - 0.5, LEGEND.width + 1, height + 1);
    context.fillStyle = INK;
    context.font = FONT;
    context.textAlign = 'left';
    context.textBaseline = 'bottom';
    context.fillText(grid.unit, left, top - 4);
    context.textBaseline = 'middle';
    const marks = hi > lo ? ticks(lo, hi, 5).filter((v) => v >= lo && v <= hi) : [lo];
    for (const v of marks) {
      const py = Math.round(hi > lo ? top + (1 - (v - lo) / (hi - lo)) * (height - 1) : top + height / 2) + 0.5;
      context.beginPath();
      context.moveTo(left + LEGEND.width, py);
      context.lineTo(left + LEGEND.width + 4, py);
      context.stroke();
      context.fillText(short(v), left + LEGEND.width + 6, py);
    }
  }

  // The cell under a point of the screen, or null.
  function cellAt(clientX, clientY) {
    if (!grid) return null;
    const box = canvas.getBoundingClientRect();
    const x = clientX - box.left;
    const y = clientY - box.top;
    const i = Math.floor((x - layout.left) / layout.cell);
    const j = Math.floor((layout.bottom - y) / layout.cell);
    return i >= 0 && i < grid.x.length && j >= 0 && j < grid.y.length ? { j, i } : null;
  }

  function cellCentre(j, i) {
    const box = canvas.getBoundingClientRect();
    const e = edges(j, i);
    return { x: box.left + e.l + e.w / 2, y: box.top + e.t + e.h / 2 };
  }

  function describe(at) {
    const id = grid.ids[at.j][at.i];
    const value = grid.z[at.j][at.i];
    const where = `x ${grid.x[at.i].toFixed(3)} m, y ${grid.y[at.j].toFixed(3)} m`;
    if (id === null) return `${where}: no cuboid`;
    return `${where}: ${value === null ? 'no value' : `${short(value)} ${grid.unit}`}, cuboid ${id}`;
  }

  function point(at) {
    const moved = !cursor || !at || cursor.j !== at.j || cursor.i !== at.i;
    cursor = at;
    if (!moved) return;
    paint();
    details.textContent = at ? describe(at) : PROMPT;
    if (!at) return;
    const id = grid.ids[at.j][at.i];
    if (id !== null) onHover(id);
  }

  function choose(at) {
    if (!at) return;
    const id = grid.ids[at.j][at.i];
    if (id !== null) onClick(id);
  }

  canvas.addEventListener('mousemove', (event) => point(cellAt(event.clientX, event.clientY)));
  canvas.addEventListener('mouseleave', () => point(null));
  canvas.addEventListener('click', (event) => choose(cellAt(event.clientX, event.clientY)));
  canvas.addEventListener('keydown', (event) => {
    if (!grid) return;
    const steps = { ArrowLeft: [0, -1], ArrowRight: [0, 1], ArrowUp: [1, 0], ArrowDown: [-1, 0] };
    if (steps[event.key]) {
      event.preventDefault();
      const from = cursor ?? { j: 0, i: 0 };
      const [dj, di] = cursor ? steps[event.key] : [0, 0];
      point({ j: Math.max(0, Math.min(grid.y.length - 1, from.j + dj)),
        i: Math.max(0, Math.min(grid.x.length - 1, from.i + di)) });
    } else if ((event.key === 'Enter' || event.key === ' ') && cursor) {
      event.preventDefault();
      choose(cursor);
    }
  });

  container.drawn = null;
  container.cellCentre = cellCentre;
  container.colourOf = colourOf;

  return {
    draw(next) {
      grid = { ...next, range: range(next) };
      layout = place(grid);
      if (cursor && (cursor.j >= grid.y.length || cursor.i >= grid.x.length)) cursor = null;
      title.textContent = grid.title;
      const r = grid.range;
      canvas.setAttribute('aria-label', `Heatmap of ${grid.title}: ${grid.x.length} by ${grid.y.length} cells of ` +
        `${short(grid.side)} m, x from ${short(layout.x0)} m, y from ${short(layout.y0)} m; ` +
        (r ? `values from ${short(r.lo)} to ${short(r.hi)} ${grid.unit}` : 'no values') +
        '. The value of the cell at the cursor is shown below the chart.');
      paint();
      details.textContent = cursor ? describe(cursor) : PROMPT;
      container.drawn = { x: grid.x, y: grid.y, z: grid.z, ids: grid.ids, range: r, scale: grid.scale };
    },
  };
}
