// The map view: a heatmap of the workspace (a slice of cuboids, or the extreme over the slices)
// per direction and figure; hovering shows a cuboid's statistics, clicking draws its Safety Map
// (reflected mass against velocity with the ISO/TS 15066 limit, payload-free and with the
// payload). The payload what-if sends UpdatePayload and redraws with before and after.
// The heatmap is the server's view of the choice (GetMap with `view`: one packed column of cells),
// drawn on a canvas (heatmap.js); a cuboid's figures when it is hovered, its samples only when it
// is clicked (then drawn by the chart library, which the page loads from the first hover on).
import { bodyRegions, call, received } from './api.js';
import { append, clear, count, el, guarded, num, numbers, plotly, table, warningList } from './dom.js';
import { heatmapChart } from './heatmap.js';
import { bindingName, parsePoints, shapeFields } from './payload.js';

const STATS = ['min', 'p05', 'median', 'p95', 'max'];
const FIGURES = {
  mass: { label: 'reflected mass (kg)', unit: 'kg' },
  omegaZero: { label: 'omega_zero: max velocity, no rotation (m/s)', unit: 'm/s' },
  omegaFree: { label: 'omega_free: max velocity, rotation free (m/s)', unit: 'm/s' },
  permitted: { label: 'ISO/TS 15066 permitted speed for the region (m/s)', unit: 'm/s' },
  faster: { label: 'share of samples faster than permitted (0 to 1)', unit: 'share' },
};
// The paper's payload (docs/paper_experiment.md): 2 kg, flange axes.
const PAPER_PAYLOAD = { mass: 2, com: '0.05,0.01,0.015', inertia: '0.2,0.3,0.4,0,0,0', poi: 'poi 0 0 0.1' };

// The payload's figure of a cuboid and direction (the tip's PointFigures of UpdatePayload).
function payloadValue(point, figure, stat) {
  if (figure === 'mass') return point.reflectedMassKg[stat];
  if (figure === 'omegaZero' && point.hasVelocities) return point.omegaZeroMps[stat];
  if (figure === 'omegaFree' && point.hasVelocities) return point.omegaFreeMps[stat];
  if (figure === 'permitted') return point.regions[0]?.safeVelocityMps[stat];
  if (figure === 'faster') return point.regions[0]?.fractionFaster;
  return undefined;
}

function finite(v) {
  const x = Number(v);
  return Number.isFinite(x) ? x : null;
}

// The server's view (GetMap with `view`, docs/api.md "Views of a map") of the page's choice.
const VIEW_FIGURES = {
  mass: 'VIEW_FIGURE_REFLECTED_MASS', omegaZero: 'VIEW_FIGURE_OMEGA_ZERO',
  omegaFree: 'VIEW_FIGURE_OMEGA_FREE', permitted: 'VIEW_FIGURE_SAFE_VELOCITY',
  faster: 'VIEW_FIGURE_FRACTION_FASTER',
};
const ISO_FIGURES = new Set(['permitted', 'faster']);

// Over the slices: the worst case (the largest mass or share, the lowest speed limit); a
// velocity's minimum takes the lowest, its other statistics the highest.
function extremeOf(figure, stat) {
  if (figure === 'permitted' || (figure.startsWith('omega') && stat === 'min')) return 'VIEW_EXTREME_MIN';
  return 'VIEW_EXTREME_MAX';
}

export function viewRequest(mapId, state) {
  const iso = ISO_FIGURES.has(state.figure);
  const view = { figure: VIEW_FIGURES[state.figure], extreme: extremeOf(state.figure, state.stat) };
  if (state.figure !== 'faster') view.statistic = `VIEW_STATISTIC_${state.stat.toUpperCase()}`;
  if (state.slice !== 'all') view.layer = Number(state.slice);
  return { map: { mapId }, directions: [state.direction], regions: iso ? [state.region] : [],
    contact: state.contact, view };
}

export async function showMap(root, mapId) {
  clear(root);
  const state = { mapId, direction: 0, figure: 'mass', stat: 'median', region: 'hand_fingers',
    contact: 'CONTACT_TYPE_TRANSIENT', slice: 'all', payload: null, payloadCells: null,
    selected: null };
  const regionsLoading = bodyRegions();
  // Each view and each cuboid's figures are fetched once.
  const views = new Map();
  const viewOf = async () => {
    const request = viewRequest(mapId, state);
    const key = JSON.stringify(request);
    if (!views.has(key)) {
      const before = received.total;
      const start = performance.now();
      const reply = await call('GetMap', request);
      views.set(key, { reply, bytes: received.total - before, ms: performance.now() - start });
    }
    return views.get(key);
  };
  const cuboids = new Map();
  const cuboidOf = async (cuboidId) => {
    const key = `${cuboidId}/${state.direction}/${state.region}/${state.contact}`;
    if (!cuboids.has(key)) {
      const fetched = call('GetMap', { map: { mapId }, cuboids: [cuboidId], directions: [state.direction],
        regions: [state.region], contact: state.contact }).then((r) => r.cuboids[0]);
      fetched.catch(() => cuboids.delete(key));  // a failure is asked again next time
      cuboids.set(key, fetched);
    }
    return cuboids.get(key);
  };
  let current = await viewOf();
  performance.mark('map-summary');
  const info = current.reply.map;
  const directions = info.params.directions;
  const side = info.params.cuboidSideM;

  const directionSelect = el('select', { id: 'mv-direction' }, directions.map((d, i) =>
    el('option', { value: i }, `${i}: (${d.x}, ${d.y}, ${d.z})`)));
  const figureSelect = el('select', { id: 'mv-figure' },
    Object.entries(FIGURES).map(([k, f]) => el('option', { value: k }, f.label)));
  const statSelect = el('select', { id: 'mv-stat' }, STATS.map((s) => el('option', { value: s }, s)));
  statSelect.value = state.stat;
  const regionSelect = el('select', { id: 'mv-region' }, (await regionsLoading).map((r) => el('option', { value: r }, r)));
  regionSelect.value = state.region;
  const contactSelect = el('select', { id: 'mv-contact' },
    el('option', { value: 'CONTACT_TYPE_TRANSIENT' }, 'transient'),
    el('option', { value: 'CONTACT_TYPE_QUASI_STATIC' }, 'quasi-static'));
  const grid = current.reply.view;
  const zs = Array.from({ length: grid.layers }, (_, k) => grid.firstLayer + k);
  const sliceSelect = el('select', { id: 'mv-slice' }, el('option', { value: 'all' }, 'extreme over z'),
    zs.map((z) => el('option', { value: z },
      `z slice ${z} (${(grid.originM.z + z * side).toFixed(2)} m)`)));
  const heatmap = el('div', { id: 'heatmap', class: 'chart heatmap' });
  // The chart library draws a clicked cuboid's Safety Map: it is loaded from the first hover on
  // (before that, it would delay the first heatmap or a change of page).
  const chart = heatmapChart(heatmap, {
    onHover: (id) => {
      plotly().catch(() => {});  // a failure shows at the click
      guarded(() => hover(id));
    },
    onClick: (id) => guarded(() => showCuboid(id)),
  });
  const hoverStats = el('div', { id: 'hover-stats', class: 'panel' }, el('p', { class: 'note' }, 'Hover a cuboid.'));
  const cuboidChart = el('div', { id: 'cuboid-chart', class: 'chart' });
  const cuboidInfo = el('div', { id: 'cuboid-info', class: 'panel' }, el('p', { class: 'note' }, 'Click a cuboid.'));
  const payloadPanel = payloadForm(state, () => redraw(), (cuboidId) => showCuboid(cuboidId));
  const transfer = el('p', { class: 'note', id: 'mv-transfer' });

  append(root, el('h2', { id: 'mv-title' }, `Map ${mapId}`),
    el('p', { class: 'note', id: 'mv-size' },
      `${count(info.sampleCount, 'sample')} in ${count(info.cuboidCount, 'cuboid')} of ` +
      `${num(side).textContent} m, ${count(directions.length, 'direction')} of motion`),
    el('details', { id: 'mv-details' }, el('summary', {}, 'Transfer details'), transfer),
    el('div', {}, el('label', {}, 'Direction ', directionSelect), el('label', {}, 'Figure ', figureSelect),
      el('label', {}, 'Statistic ', statSelect), el('label', {}, 'Body region ', regionSelect),
      el('label', {}, 'Contact ', contactSelect), el('label', {}, 'Slice ', sliceSelect)),
    el('div', { class: 'row' }, heatmap, hoverStats),
    payloadPanel,
    el('div', { class: 'row' }, cuboidChart, cuboidInfo));

  function payloadPointOf(cuboidId) {
    const cell = state.payloadCells?.get(`${cuboidId}/${state.direction}`);
    return cell ? cell.points[0] : null;
  }

  // Draws the current view: the server's cells, or with a payload the payload's figure of the
  // cuboid each cell shows.
  function redraw() {
    const v = current.reply.view;
    const xs = Array.from({ length: v.columns }, (_, i) => v.originM.x + (v.firstColumn + i + 0.5) * side);
    const ys = Array.from({ length: v.rows }, (_, j) => v.originM.y + (v.firstRow + j + 0.5) * side);
    const z = ys.map(() => xs.map(() => null));
    const ids = ys.map(() => xs.map(() => null));
    for (let j = 0; j < v.rows; ++j) {
      for (let i = 0; i < v.columns; ++i) {
        const id = v.cuboidIds[j * v.columns + i];
        if (id < 0) continue;
        ids[j][i] = id;
        const point = state.payload ? payloadPointOf(id) : null;
        z[j][i] = finite(point ? payloadValue(point, state.figure, state.stat) : v.values[j * v.columns + i]);
      }
    }
    const f = FIGURES[state.figure];
    const payloadNote = state.payload ? (state.slice === 'all'
      ? ', with payload (at the payload-free extreme\'s cuboids)' : ', with payload') : '';
    chart.draw({ x: xs, y: ys, side, z, ids, unit: f.unit,
      scale: state.figure === 'permitted' ? 'rdylgn' : 'viridis',
      title: `${f.label}, ${state.figure === 'faster' ? 'per cuboid' : state.stat}${payloadNote}` });
    heatmap.dataset.direction = String(state.direction);
    heatmap.dataset.choice = [state.direction, state.figure, state.stat, state.slice, state.region,
      state.contact].join('/');
    heatmap.dataset.view = JSON.stringify(viewRequest(mapId, state));
    heatmap.dataset.viewBytes = String(current.bytes);
    heatmap.dataset.viewMs = String(current.ms);
    transfer.textContent = `this view arrived as ${current.bytes} bytes of JSON ` +
      `(${v.columns} x ${v.rows} cells) in ${current.ms.toFixed(0)} ms`;
  }

  // The view of the choice; a reply for an older choice is not drawn.
  async function refresh() {
    const wanted = JSON.stringify(viewRequest(mapId, state));
    const reply = await viewOf();
    if (JSON.stringify(viewRequest(mapId, state)) !== wanted) return;
    current = reply;
    redraw();
  }

  function statsRows(cuboid) {
    const cell = cuboid.directions[0];
    const rows = [
      ['reflected mass (kg)', ...STATS.map((s) => num(cell.reflectedMassKg[s]))],
      ['omega_zero (m/s)', ...STATS.map((s) => num(cell.omegaZeroMps[s]))],
      ['omega_free (m/s)', ...STATS.map((s) => num(cell.omegaFreeMps[s]))],
    ];
    for (const r of cell.regions) rows.push([`permitted, ${r.region} (m/s)`, ...STATS.map((s) => num(r.safeVelocityMps[s]))]);
    return { cell, rows };
  }

  // One hover call in flight at a time: the pointer crossing many cells asks for the cuboid it
  // rests on last, not for every one it passed.
  let hovered = null;
  let hovering = false;
  async function hover(cuboidId) {
    if (cuboidId === null || cuboidId === undefined) return;
    hovered = cuboidId;
    if (hovering) return;
    hovering = true;
    try {
      for (;;) {
        const wanted = hovered;
        const cuboid = await cuboidOf(wanted);
        if (hovered === wanted) {
          showHover(wanted, cuboid);
          return;
        }
      }
    } finally {
      hovering = false;
    }
  }

  function showHover(cuboidId, cuboid) {
    const { cell, rows } = statsRows(cuboid);
    clear(hoverStats);
    append(hoverStats, el('h3', {}, `Cuboid ${cuboidId}`),
      el('p', {}, `indices (${cuboid.indexX}, ${cuboid.indexY}, ${cuboid.indexZ}), ${count(cell.count, 'sample')}`),
      table(['figure', ...STATS], rows, { id: 'hover-table', 'data-cuboid': cuboidId }),
      cell.regions.map((r) => el('p', { class: r.fractionFaster > 0 ? 'faster' : '' },
        `${r.region}: ${(100 * r.fractionFaster).toFixed(1)} % of samples faster than permitted`)));
  }

  async function showCuboid(cuboidId) {
    if (cuboidId === null || cuboidId === undefined) return;
    const library = plotly();  // loaded while the samples arrive
    const cuboid = await cuboidOf(cuboidId);
    state.selected = cuboidId;
    const request = { map: { mapId }, cuboids: [cuboidId], directions: [state.direction],
      regions: [state.region], contact: state.contact, seriesLimit: String(cuboid.sampleCount) };
    const detail = await call('GetMap', request);
    const cell = detail.cuboids[0].directions[0];
    const traces = [{
      type: 'scatter', mode: 'markers', name: 'samples, payload-free', x: cell.sampleReflectedMassKg,
      y: cell.sampleOmegaFreeMps, marker: { size: 4, color: '#1f77b4' },
    }, isoCurve(cell.reflectedMassKg, cell.regions[0], `${state.region} limit, payload-free`, '#2ca02c')];
    let payloadCell = null;
    if (state.payload) {
      // The series of every point: the tip's, each point of interest's and the leading point's.
      const leading = state.payload.payload.shape ? 1 : 0;
      const series = cuboid.sampleCount * (1 + state.payload.points.length + leading);
      const reply = await call('UpdatePayload', { ...request, payload: state.payload.payload,
        points: state.payload.points, velocities: state.payload.velocities,
        seriesLimit: String(series) });
      payloadCell = reply.cells[0];
      const tip = payloadCell.points[0];
      traces.push({ type: 'scatter', mode: 'markers', name: 'samples, with payload',
        x: tip.sampleMassKg, y: tip.sampleVelocityMps, marker: { size: 4, color: '#d62728' } });
      traces.push(isoCurve(tip.reflectedMassKg, tip.regions[0], `${state.region} limit, with payload`, '#ff7f0e'));
    }
    const Plotly = await library;
    await Plotly.react(cuboidChart, traces, {
      title: { text: `Safety Map of cuboid ${cuboidId}, direction ${state.direction}` },
      xaxis: { title: { text: 'reflected mass (kg)' } }, yaxis: { title: { text: 'velocity (m/s)' } },
      margin: { t: 40, l: 60, r: 20, b: 50 }, legend: { orientation: 'h' },
    }, { displaylogo: false, displayModeBar: false });
    clear(cuboidInfo);
    const { rows } = statsRows(cuboid);
    append(cuboidInfo, el('h3', {}, `Cuboid ${cuboidId}`), table(['payload-free', ...STATS], rows));
    if (payloadCell) append(cuboidInfo, payloadTable(payloadCell));
  }

  // The ISO/TS 15066 limit over the cell's mass range: the server's safe velocities of the cell's
  // masses (a safe velocity falls as the mass grows, so the largest mass has the lowest one).
  function isoCurve(mass, region, name, color) {
    if (!region) return { type: 'scatter', x: [], y: [], name };
    const pairs = STATS.map((s, i) => [finite(mass[s]), finite(region.safeVelocityMps[STATS[STATS.length - 1 - i]])])
      .filter(([m, v]) => m !== null && v !== null);
    return { type: 'scatter', mode: 'lines+markers', name, x: pairs.map((p) => p[0]),
      y: pairs.map((p) => p[1]), line: { color, width: 3 } };
  }

  directionSelect.addEventListener('change', () => guarded(async () => {
    state.direction = Number(directionSelect.value);
    dropPayload();
    await refresh();
  }));
  figureSelect.addEventListener('change', () => guarded(async () => { state.figure = figureSelect.value; await refresh(); }));
  statSelect.addEventListener('change', () => guarded(async () => { state.stat = statSelect.value; await refresh(); }));
  sliceSelect.addEventListener('change', () => guarded(async () => { state.slice = sliceSelect.value; await refresh(); }));
  const refetch = () => guarded(async () => {
    state.region = regionSelect.value;
    state.contact = contactSelect.value;
    dropPayload();
    await refresh();
  });
  regionSelect.addEventListener('change', refetch);
  contactSelect.addEventListener('change', refetch);

  // A new direction, region or contact: the payload's figures are for the old one.
  function dropPayload() {
    if (!state.payload) return;
    state.payload = null;
    state.payloadCells = null;
    document.getElementById('pl-status').textContent = 'payload-free (apply again for this choice)';
    clear(document.getElementById('pl-warnings'));
  }

  redraw();
  performance.mark('map-interactive');
  const at = (name) => performance.getEntriesByName(name).at(-1).startTime;
  root.dataset.summaryMs = String(at('map-summary'));
  root.dataset.interactiveMs = String(at('map-interactive'));

}

function payloadTable(cell) {
  const rows = [];
  for (const p of cell.points) {
    rows.push([`${p.name}: reflected mass (kg)`, ...STATS.map((s) => num(p.reflectedMassKg[s]))]);
    if (p.hasVelocities) rows.push([`${p.name}: omega_free (m/s)`, ...STATS.map((s) => num(p.omegaFreeMps[s]))]);
    for (const r of p.regions) {
      rows.push([`${p.name}: permitted, ${r.region} (m/s, ${bindingName(r.binding)} limit)`,
        ...STATS.map((s) => num(r.safeVelocityMps[s]))]);
    }
  }
  return table(['with payload', ...STATS], rows, { id: 'payload-table', 'data-cuboid': cell.cuboidId });
}

function payloadForm(state, redraw, reselect) {
  const mass = el('input', { id: 'pl-mass', type: 'number', step: 'any', value: PAPER_PAYLOAD.mass });
  const com = el('input', { id: 'pl-com', value: PAPER_PAYLOAD.com });
  const inertia = el('input', { id: 'pl-inertia', value: PAPER_PAYLOAD.inertia, size: 24 });
  const pois = el('textarea', { id: 'pl-points', rows: 2 }, PAPER_PAYLOAD.poi);
  const shape = shapeFields('pl');
  const velocities = el('input', { id: 'pl-velocities', type: 'checkbox' });
  const status = el('p', { id: 'pl-status' });
  const warnings = el('div', { id: 'pl-warnings' });
  const details = el('p', { class: 'note', id: 'pl-details' });
  const form = el('form', { id: 'payload' },
    el('h3', {}, 'Payload what-if (positions in tip axes)'),
    el('label', {}, 'mass (kg) ', mass), el('label', {}, 'centre of mass (m) ', com),
    el('label', {}, 'inertia ixx,iyy,izz,ixy,ixz,iyz (kg m^2) ', inertia),
    el('label', {}, 'points of interest, one "name x y z [location area_cm2]" a line ', pois),
    ...shape.elements,
    el('label', {}, velocities, ' also velocities (slower)'),
    el('button', { type: 'submit', id: 'pl-apply' }, 'Apply'),
    el('button', { type: 'button', id: 'pl-clear' }, 'Payload-free'), status, warnings,
    el('details', {}, el('summary', {}, 'Computation details'), details));
  form.addEventListener('submit', (event) => {
    event.preventDefault();
    guarded(async () => {
      const c = numbers(com.value, 3, 'centre of mass');
      const i = numbers(inertia.value, 6, 'inertia');
      const points = parsePoints(pois.value);
      const payload = { massKg: Number(mass.value), comM: { x: c[0], y: c[1], z: c[2] },
        inertiaKgm2: { ixx: i[0], iyy: i[1], izz: i[2], ixy: i[3], ixz: i[4], iyz: i[5] },
        ...shape.read() };
      status.textContent = 'computing';
      const reply = await call('UpdatePayload', { map: { mapId: state.mapId }, payload, points,
        directions: [state.direction], regions: [state.region], contact: state.contact,
        velocities: velocities.checked });
      state.payload = { payload, points, velocities: velocities.checked };
      state.payloadCells = new Map(reply.cells.map((cell) => [`${cell.cuboidId}/${cell.direction}`, cell]));
      status.textContent = `applied to ${count(reply.cells.length, 'cell')}`;
      details.textContent = `mass matrix evaluations for this update: ${reply.massMatrixEvaluations}` +
        ' (0: every figure came from the stored map)';
      clear(warnings);
      append(warnings, warningList(reply.warnings));
      redraw();
      if (state.selected !== null) await reselect(state.selected);
    });
  });
  form.querySelector('#pl-clear').addEventListener('click', () => {
    state.payload = null;
    state.payloadCells = null;
    status.textContent = 'payload-free';
    clear(warnings);
    details.textContent = '';
    redraw();
    if (state.selected !== null) guarded(() => reselect(state.selected));
  });
  return form;
}
