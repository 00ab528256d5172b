// The map view: a heatmap of the workspace (a slice of cuboids, or the extreme over the slices)
// per direction and figure; hovering shows a cuboid's statistics, clicking draws its Safety Map
// (reflected mass against velocity with the ISO/TS 15066 limit, payload-free and with the
// payload). The payload what-if sends UpdatePayload and redraws with before and after.
// Summaries come first (GetMap without series); a cuboid's samples only when it is clicked.
import { call, received } from './api.js';
import { REGIONS, append, clear, count, el, guarded, num, numbers, plotly, table, warningList } from './dom.js';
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

// A cell's value of a figure and statistic: payload-free (DirectionCell) or with the payload
// (the tip's PointFigures).
function value(cell, figure, stat, payloadPoint) {
  if (payloadPoint) {
    if (figure === 'mass') return payloadPoint.reflectedMassKg[stat];
    if (figure === 'omegaZero' && payloadPoint.hasVelocities) return payloadPoint.omegaZeroMps[stat];
    if (figure === 'omegaFree' && payloadPoint.hasVelocities) return payloadPoint.omegaFreeMps[stat];
    if (figure === 'permitted') return payloadPoint.regions[0]?.safeVelocityMps[stat];
    if (figure === 'faster') return payloadPoint.regions[0]?.fractionFaster;
  }
  if (figure === 'mass') return cell.reflectedMassKg[stat];
  if (figure === 'omegaZero') return cell.omegaZeroMps[stat];
  if (figure === 'omegaFree') return cell.omegaFreeMps[stat];
  if (figure === 'permitted') return cell.regions[0]?.safeVelocityMps[stat];
  return cell.regions[0]?.fractionFaster;
}

function finite(v) {
  const x = Number(v);
  return Number.isFinite(x) ? x : null;
}

export async function showMap(root, mapId) {
  clear(root);
  const state = { mapId, direction: 0, figure: 'mass', stat: 'median', region: 'hand_fingers',
    contact: 'CONTACT_TYPE_TRANSIENT', slice: 'all', payload: null, payloadCells: null,
    selected: null };
  const before = received.total;
  const loading = plotly();  // compiled by the browser while the server answers
  // One direction's summaries at a time (a sixth of the map's), each fetched once.
  const summaries = new Map();
  const summaryOf = async (direction) => {
    const key = `${direction}/${state.region}/${state.contact}`;
    if (!summaries.has(key)) {
      summaries.set(key, await call('GetMap', { map: { mapId }, directions: [direction],
        regions: [state.region], contact: state.contact }));
    }
    return summaries.get(key);
  };
  const summary = await summaryOf(state.direction);
  performance.mark('map-summary');
  await loading;
  performance.mark('map-plotly');
  state.map = summary;
  const bytes = received.total - before;
  const directions = summary.map.params.directions;

  const directionSelect = el('select', { id: 'mv-direction' }, directions.map((d, i) =>
    el('option', { value: i }, `${i}: (${d.x}, ${d.y}, ${d.z})`)));
  const figureSelect = el('select', { id: 'mv-figure' },
    Object.entries(FIGURES).map(([k, f]) => el('option', { value: k }, f.label)));
  const statSelect = el('select', { id: 'mv-stat' }, STATS.map((s) => el('option', { value: s }, s)));
  statSelect.value = state.stat;
  const regionSelect = el('select', { id: 'mv-region' }, REGIONS.map((r) => el('option', { value: r }, r)));
  regionSelect.value = state.region;
  const contactSelect = el('select', { id: 'mv-contact' },
    el('option', { value: 'CONTACT_TYPE_TRANSIENT' }, 'transient'),
    el('option', { value: 'CONTACT_TYPE_QUASI_STATIC' }, 'quasi-static'));
  const zs = [...new Set(summary.cuboids.map((c) => c.indexZ))].sort((a, b) => a - b);
  const sliceSelect = el('select', { id: 'mv-slice' }, el('option', { value: 'all' }, 'extreme over z'),
    zs.map((z) => el('option', { value: z }, `z slice ${z} (${(z * summary.map.params.cuboidSideM).toFixed(2)} m)`)));
  const heatmap = el('div', { id: 'heatmap', class: 'chart' });
  const hoverStats = el('div', { id: 'hover-stats', class: 'panel' }, el('p', { class: 'note' }, 'Hover a cuboid.'));
  const cuboidChart = el('div', { id: 'cuboid-chart', class: 'chart' });
  const cuboidInfo = el('div', { id: 'cuboid-info', class: 'panel' }, el('p', { class: 'note' }, 'Click a cuboid.'));
  const payloadPanel = payloadForm(state, () => redraw(), (cuboidId) => showCuboid(cuboidId));

  append(root, el('h2', { id: 'mv-title' }, `Map ${mapId}`),
    el('p', { class: 'note', id: 'mv-size' },
      `${count(summary.map.sampleCount, 'sample')} in ${count(summary.cuboids.length, 'cuboid')} of ` +
      `${num(summary.map.params.cuboidSideM).textContent} m, ${count(directions.length, 'direction')} of motion`),
    el('details', { id: 'mv-details' }, el('summary', {}, 'Transfer details'),
      el('p', { class: 'note', id: 'mv-transfer' },
        `this view's summary (one direction) arrived as ${bytes} bytes of JSON`)),
    el('div', {}, el('label', {}, 'Direction ', directionSelect), el('label', {}, 'Figure ', figureSelect),
      el('label', {}, 'Statistic ', statSelect), el('label', {}, 'Body region ', regionSelect),
      el('label', {}, 'Contact ', contactSelect), el('label', {}, 'Slice ', sliceSelect)),
    el('div', { class: 'row' }, heatmap, hoverStats),
    payloadPanel,
    el('div', { class: 'row' }, cuboidChart, cuboidInfo));

  function cellOf(cuboid) {
    return cuboid.directions.find((d) => d.direction === state.direction);
  }
  function payloadPointOf(cuboidId) {
    const cell = state.payloadCells?.get(`${cuboidId}/${state.direction}`);
    return cell ? cell.points[0] : null;
  }

  function redraw() {
    const cuboids = state.map.cuboids;
    const xs = [...new Set(cuboids.map((c) => c.indexX))].sort((a, b) => a - b);
    const ys = [...new Set(cuboids.map((c) => c.indexY))].sort((a, b) => a - b);
    const side = state.map.map.params.cuboidSideM;
    const z = ys.map(() => xs.map(() => null));
    const ids = ys.map(() => xs.map(() => null));
    const low = state.figure === 'permitted' || (state.figure === 'mass' ? false : state.stat === 'min');
    for (const cuboid of cuboids) {
      if (state.slice !== 'all' && cuboid.indexZ !== Number(state.slice)) continue;
      const cell = cellOf(cuboid);
      if (!cell) continue;
      const v = finite(value(cell, state.figure, state.stat, payloadPointOf(cuboid.cuboidId)));
      if (v === null) continue;
      const i = xs.indexOf(cuboid.indexX);
      const j = ys.indexOf(cuboid.indexY);
      const old = z[j][i];
      // Over the slices: the worst case (the largest mass or share, the lowest speed limit).
      if (old === null || (low ? v < old : v > old)) {
        z[j][i] = v;
        ids[j][i] = cuboid.cuboidId;
      }
    }
    const f = FIGURES[state.figure];
    window.Plotly.react(heatmap, [{
      type: 'heatmap', x: xs.map((i) => (i + 0.5) * side), y: ys.map((j) => (j + 0.5) * side), z,
      customdata: ids, colorscale: state.figure === 'permitted' ? 'RdYlGn' : 'Viridis',
      hovertemplate: 'x %{x:.3f} m, y %{y:.3f} m<br>%{z:.4g} ' + f.unit + '<extra>cuboid %{customdata}</extra>',
      colorbar: { title: { text: f.unit } },
    }], {
      title: { text: `${f.label}, ${state.stat}${state.payload ? ', with payload' : ''}` },
      xaxis: { title: { text: 'x (m)' }, scaleanchor: 'y' }, yaxis: { title: { text: 'y (m)' } },
      margin: { t: 40, l: 60, r: 20, b: 50 },
    }, { displaylogo: false, displayModeBar: false });
    heatmap.dataset.direction = String(state.direction);
  }

  function statsRows(cuboid) {
    const cell = cellOf(cuboid);
    const rows = [
      ['reflected mass (kg)', ...STATS.map((s) => num(cell.reflectedMassKg[s]))],
      ['omega_zero (m/s)', ...STATS.map((s) => num(cell.omegaZeroMps[s]))],
      ['omega_free (m/s)', ...STATS.map((s) => num(cell.omegaFreeMps[s]))],
    ];
    for (const r of cell.regions) rows.push([`permitted, ${r.region} (m/s)`, ...STATS.map((s) => num(r.safeVelocityMps[s]))]);
    return { cell, rows };
  }

  function hover(cuboidId) {
    const cuboid = state.map.cuboids.find((c) => c.cuboidId === cuboidId);
    if (!cuboid) return;
    const { cell, rows } = statsRows(cuboid);
    clear(hoverStats);
    append(hoverStats, el('h3', {}, `Cuboid ${cuboidId}`),
      el('p', {}, `indices (${cuboid.indexX}, ${cuboid.indexY}, ${cuboid.indexZ}), ${count(cell.count, 'sample')}`),
      table(['figure', ...STATS], rows, { id: 'hover-table', 'data-cuboid': cuboidId }),
      cell.regions.map((r) => el('p', { class: r.fractionFaster > 0 ? 'faster' : '' },
        `${r.region}: ${(100 * r.fractionFaster).toFixed(1)} % of samples faster than permitted`)));
  }

  async function showCuboid(cuboidId) {
    const cuboid = state.map.cuboids.find((c) => c.cuboidId === cuboidId);
    if (!cuboid) return;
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
    window.Plotly.react(cuboidChart, traces, {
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
    state.map = await summaryOf(state.direction);
    dropPayload();
    redraw();
  }));
  figureSelect.addEventListener('change', () => { state.figure = figureSelect.value; redraw(); });
  statSelect.addEventListener('change', () => { state.stat = statSelect.value; redraw(); });
  sliceSelect.addEventListener('change', () => { state.slice = sliceSelect.value; redraw(); });
  const refetch = () => guarded(async () => {
    state.region = regionSelect.value;
    state.contact = contactSelect.value;
    state.map = await summaryOf(state.direction);
    dropPayload();
    redraw();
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
  heatmap.on('plotly_hover', (event) => hover(event.points[0].customdata));
  heatmap.on('plotly_click', (event) => guarded(() => showCuboid(event.points[0].customdata)));
  performance.mark('map-interactive');
  const at = (name) => performance.getEntriesByName(name).at(-1).startTime;
  root.dataset.summaryMs = String(at('map-summary'));
  root.dataset.plotlyMs = String(at('map-plotly'));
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
