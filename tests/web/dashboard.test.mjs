// The dashboard in a real browser: headless Debian Chromium driven by playwright-core, against
// the real safetymapd that run-dashboard-test.sh started (with an admin and a reader token).
// Numbers on the page are compared exactly with the JSON API's and the CLI's answers; every
// page's screenshot goes to $ARTIFACTS.
import assert from 'node:assert/strict';
import { execFileSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { after, before, test } from 'node:test';

const { DASHBOARD_URL, GRPC_ADDRESS, ADMIN_TOKEN, READER_TOKEN, NODE_MODULES, CLI, ARTIFACTS } =
  process.env;
const { chromium } = await import(path.join(NODE_MODULES, 'playwright-core', 'index.mjs'));

const REPO = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const WAIT_MS = 60_000;  // liveness bound of each wait, not a performance threshold
let browser;

before(async () => {
  browser = await chromium.launch({ executablePath: '/usr/bin/chromium', headless: true });
});
after(async () => {
  await browser?.close();
});

// The JSON API from the test itself (the reference numbers).
async function api(method, request, token = ADMIN_TOKEN) {
  const response = await fetch(`${DASHBOARD_URL}/v1/${method}`, {
    method: 'POST', body: JSON.stringify(request),
    headers: { 'Content-Type': 'application/json', Authorization: `Bearer ${token}` },
  });
  const text = await response.text();
  if (!response.ok) throw new Error(`${method}: HTTP ${response.status} ${text}`);
  if (method === 'BuildMap') {
    const result = text.split('\n\n').find((e) => e.startsWith('event: result'));
    return JSON.parse(result.slice(result.indexOf('data: ') + 6)).result;
  }
  return JSON.parse(text);
}

// A page in a fresh context that records console errors, page errors and dialogs. Plotly's
// blocked inline styles (the policy allows none) are reported as console errors by Chromium;
// they are kept apart from the others.
async function open(token = ADMIN_TOKEN) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 1000 } });
  const page = await context.newPage();
  const seen = { errors: [], styleBlocks: 0, dialogs: [] };
  page.on('console', (m) => {
    if (m.type() !== 'error') return;
    if (m.text().includes('Applying inline style violates')) seen.styleBlocks++;
    else if (m.text().startsWith('Failed to load resource: the server responded')) seen.httpErrors = (seen.httpErrors || 0) + 1;
    else seen.errors.push(m.text());
  });
  page.on('pageerror', (e) => seen.errors.push(`pageerror: ${e.message}`));
  page.on('dialog', (d) => {
    seen.dialogs.push(d.message());
    d.dismiss();
  });
  page.token = token;
  page.seen = seen;
  return page;
}

// Navigates and answers the token prompt (the server answers 401 to the first call).
async function go(page, hash) {
  await page.goto('about:blank');  // a full navigation each time, not a change of fragment
  await page.goto(`${DASHBOARD_URL}/${hash}`);
  await page.waitForSelector('#token-form:not([hidden]), body[data-ready=true]', { timeout: WAIT_MS });
  if (await page.isVisible('#token-form')) {
    assert.match(await page.textContent('#token-reason'), /missing credentials/);
    await page.fill('#token-input', page.token);
    await page.click('#token-form button');
  }
  await page.waitForSelector('body[data-ready=true]', { timeout: WAIT_MS });
}

async function shot(page, name) {
  await page.screenshot({ path: path.join(ARTIFACTS, `${name}.png`), fullPage: true });
}

let mapId = null;  // the 100 000-sample map built through the page

// What the heatmap's canvas shows (web/js/heatmap.js): the grid as drawn (`drawn`: cell centres,
// values, cuboid ids) and, for each cell, the colour of the canvas's pixel at the cell's centre
// with the colour the chart gives its value.
function readHeatmap(page) {
  return page.evaluate(() => {
    const gd = document.getElementById('heatmap');
    const canvas = gd.querySelector('canvas');
    const box = canvas.getBoundingClientRect();
    const scale = canvas.width / box.width;
    const pixels = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height).data;
    const pixel = (j, i) => {
      const c = gd.cellCentre(j, i);
      const k = 4 * (Math.floor((c.y - box.top) * scale) * canvas.width + Math.floor((c.x - box.left) * scale));
      return [pixels[k], pixels[k + 1], pixels[k + 2]];
    };
    const d = gd.drawn;
    return { ...d, painted: d.z.map((row, j) => row.map((_, i) => pixel(j, i))),
      colours: d.z.map((row) => row.map((v) => gd.colourOf(v))),
      bytes: gd.dataset.viewBytes, ms: gd.dataset.viewMs };
  });
}

// The ends of the heatmap's colour scales (Viridis; RdYlGn for permitted speeds) and the colour
// of the plot where no value is.
const SCALE_ENDS = { viridis: [[68, 1, 84], [253, 231, 37]], rdylgn: [[165, 0, 38], [0, 104, 55]] };
const EMPTY_CELL = [238, 238, 238];

// Each cell is painted in its value's colour (the lowest and the highest value in the scale's
// end colours) and a cell without a value in the background's.
function checkPainted(shown, what) {
  const [low, high] = SCALE_ENDS[shown.scale];
  let ends = 0;
  for (let j = 0; j < shown.z.length; ++j) {
    for (let i = 0; i < shown.z[j].length; ++i) {
      const v = shown.z[j][i];
      const where = `${what}: the pixel of cell (${i}, ${j}) with value ${v}`;
      assert.deepEqual(shown.painted[j][i], v === null ? EMPTY_CELL : shown.colours[j][i], where);
      if (v !== null && v === shown.range.lo && shown.range.hi > v) assert.deepEqual(shown.painted[j][i], low, where);
      if (v !== null && v === shown.range.hi && shown.range.lo < v) assert.deepEqual(shown.painted[j][i], high, where);
      if (v !== null && (v === shown.range.lo || v === shown.range.hi)) ends++;
    }
  }
  assert.ok(ends >= 1, `${what}: no cell at the ends of the colour scale`);
}

// The heatmap after a change of view, against GetMap's full reply `reference` (every cuboid of
// the map, one region) reduced here: one z slice ('middle': the middle cuboid's) where each cell
// is one cuboid, or the extreme over z (the worst case: the lowest permitted speed or velocity
// minimum, else the highest; the first cuboid in id order on a tie). Logs the view's bytes and
// times (not asserted).
async function checkHeatmap(page, reference, figure, stat, pick, direction, slice) {
  const z = slice === 'middle' ? reference.cuboids[Math.floor(reference.cuboids.length / 2)].indexZ : null;
  const choice = [direction, figure, stat, z === null ? 'all' : z, 'hand_fingers', 'CONTACT_TYPE_TRANSIENT'].join('/');
  const start = Date.now();
  await page.selectOption('#mv-direction', String(direction));
  await page.selectOption('#mv-figure', figure);
  await page.selectOption('#mv-stat', stat);
  await page.selectOption('#mv-slice', z === null ? 'all' : String(z));
  await page.waitForSelector(`#heatmap[data-choice="${choice}"]`, { timeout: WAIT_MS });
  const changeMs = Date.now() - start;
  const shown = await readHeatmap(page);
  checkPainted(shown, choice);
  const low = figure === 'permitted' || (figure.startsWith('omega') && stat === 'min');
  const expected = new Map();  // "x,y" -> { id, value }
  for (const cuboid of reference.cuboids) {
    if (z !== null && cuboid.indexZ !== z) continue;
    const cell = cuboid.directions.find((d) => d.direction === direction);
    const value = Number(pick(cell, stat));
    if (Number.isNaN(value)) continue;
    const key = `${cuboid.indexX},${cuboid.indexY}`;
    const old = expected.get(key);
    if (!old || (low ? value < old.value : value > old.value)) expected.set(key, { id: cuboid.cuboidId, value });
  }
  const byId = new Map(reference.cuboids.map((c) => [c.cuboidId, c]));
  let compared = 0;
  for (let j = 0; j < shown.ids.length; ++j) {
    for (let i = 0; i < shown.ids[j].length; ++i) {
      const id = shown.ids[j][i];
      if (id === null) continue;
      const cuboid = byId.get(id);
      const want = expected.get(`${cuboid.indexX},${cuboid.indexY}`);
      assert.ok(want, `cuboid ${id} shown where no cuboid is expected`);
      assert.equal(id, want.id, `${choice}: the cuboid of cell (${cuboid.indexX}, ${cuboid.indexY})`);
      assert.equal(shown.z[j][i], Number.isFinite(want.value) ? want.value : null,
        `${choice}: ${figure} ${stat} of cuboid ${id}, direction ${direction}`);
      compared++;
    }
  }
  assert.equal(compared, expected.size, `${choice}: cells shown`);
  assert.ok(compared >= 5, `only ${compared} cells in ${choice}`);
  console.log(`measured: view ${choice} of map ${reference.map.mapId} (${reference.map.params.cuboidSideM} m): ` +
    `${shown.bytes} bytes of JSON, ${Number(shown.ms).toFixed(0)} ms to fetch, ${changeMs} ms from the choice ` +
    `to the drawn heatmap, ${compared} cells`);
}

// Hovers then clicks a cell of the heatmap at its place on the chart; checks the hover table and
// the cuboid's chart against GetMap (`byId`: its cuboids by id, direction 0 among them).
async function hoverAndClick(page, byId) {
  const target = await page.evaluate(() => {
    const gd = document.getElementById('heatmap');
    const { x, y, z, ids } = gd.drawn;
    const cells = [];
    for (let j = 0; j < ids.length; ++j) {
      for (let i = 0; i < ids[j].length; ++i) {
        if (ids[j][i] !== null) cells.push({ id: ids[j][i], xM: x[i], yM: y[j], z: z[j][i], ...gd.cellCentre(j, i) });
      }
    }
    // A cell in the middle of the list (not at an edge of the chart) and a few before it.
    const k = Math.floor(cells.length / 2);
    return cells.length ? { target: cells[k], others: cells.slice(Math.max(0, k - 11), k) } : null;
  });
  assert.ok(target);
  const { others } = target;
  Object.assign(target, target.target);
  // The pointer crosses other cells first: the hover panel ends on the cell it rests on.
  for (const other of others) await page.mouse.move(other.x, other.y);
  await page.mouse.move(target.x, target.y);
  await page.waitForSelector(`#hover-table[data-cuboid="${target.id}"]`, { timeout: WAIT_MS });
  // The chart's own line: the cell's place, value and cuboid, as text.
  assert.equal(await page.textContent('#heatmap .heatmap-hover'), `x ${target.xM.toFixed(3)} m, y ${target.yM.toFixed(3)} m: ` +
    `${target.z === null ? 'no value' : `${Number(target.z.toPrecision(4))} kg`}, cuboid ${target.id}`);
  const hoverMedian = await page.locator('#hover-table tbody tr').first().locator('td').nth(3).getAttribute('data-value');
  const cell = byId.get(target.id).directions.find((d) => d.direction === 0);
  assert.equal(Number(hoverMedian), cell.reflectedMassKg.median);
  await page.mouse.click(target.x, target.y);
  await page.waitForFunction((id) => /Safety Map of cuboid (\d+)/.exec(
    document.querySelector('#cuboid-chart .gtitle')?.textContent ?? '')?.[1] === String(id),
  target.id, { timeout: WAIT_MS });
  const samples = await page.evaluate(() => document.getElementById('cuboid-chart').data[0].x.length);
  assert.equal(samples, Number(byId.get(target.id).sampleCount));
  return target;
}

test('the page lists the shipped robots with their joints', async () => {
  const page = await open();
  await go(page, '#/robots');
  const robots = (await api('ListRobots', {})).robots;
  for (const name of ['puma560', 'panda', 'ur5e']) {
    const robot = robots.find((r) => r.name === name);
    const section = page.locator(`section[data-robot="${name}"]`);
    assert.equal(await section.locator('h3').textContent(), name);
    assert.equal(await section.locator('code.base').textContent(), robot.baseLink);
    assert.equal(await section.locator('code.tip').textContent(), robot.tipLink);
    assert.match(await section.textContent(), new RegExp(`${robot.dof} degrees of freedom`));
    assert.equal(await section.locator('table.joints tbody tr').count(), robot.joints.length);
    const first = section.locator('table.joints tbody tr').first();
    assert.equal(await first.locator('td').first().textContent(), robot.joints[0].name);
    // Counts read as words: "0 stored maps", never "1 maps".
    const text = await section.textContent();
    assert.match(text, robot.mapCount === 1 ? /, 1 stored map[^s]/ : new RegExp(`, ${robot.mapCount} stored maps`));
    // Each warning is an item; the inertia note is there once when an inertia is flagged.
    assert.equal(await section.locator('.warnings li').count(), robot.warnings.length);
    const flagged = robot.warnings.some((w) => w.includes('physically impossible'));
    assert.equal(await section.locator('.inertia-note').count(), flagged ? 1 : 0);
    if (name === 'puma560') {
      assert.ok(flagged, 'the shipped PUMA 560 is flagged by the loader');
      assert.match(await section.locator('.inertia-note').textContent(),
        /kept and used exactly as given.*PUMA 560.*Corke and Armstrong-Helouvry, ICRA 1994.*--strict/);
    }
  }
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'robots');
  await page.context().close();
});

test('a map is built with progress seen moving, and can be cancelled', async () => {
  const page = await open();
  await go(page, '#/maps');
  await page.selectOption('#build-robot', 'puma560');
  await page.fill('#build-samples', '100000');
  await page.fill('#build-seed', '11');
  // Every progress the page shows, as it changes.
  await page.evaluate(() => {
    window.progressSeen = [];
    const status = document.getElementById('build-status');
    new MutationObserver(() => {
      if (status.dataset.fraction) window.progressSeen.push(Number(status.dataset.fraction));
    }).observe(status, { attributes: true, childList: true, characterData: true, subtree: true });
  });
  await page.click('#build-start');
  await page.waitForSelector('#build-result', { timeout: WAIT_MS * 3 });
  const seen = await page.evaluate(() => window.progressSeen);
  const distinct = [...new Set(seen)];
  assert.ok(distinct.length >= 3, `progress values seen: ${JSON.stringify(distinct)}`);
  assert.ok(distinct.some((f) => f > 0 && f < 1), `no intermediate progress: ${distinct}`);
  const link = await page.getAttribute('#build-result', 'href');
  mapId = link.match(/#\/map\/(\d+)/)[1];
  const maps = (await api('ListMaps', {})).maps;
  assert.ok(maps.some((m) => m.mapId === mapId && m.sampleCount === '100000'));
  await shot(page, 'build');

  // A second build, cancelled from the page: the server stores nothing.
  await page.fill('#build-seed', '12');
  await page.fill('#build-samples', '500000');
  await page.click('#build-start');
  await page.waitForFunction(() => Number(document.getElementById('build-status').dataset.events || 0) > 0 &&
    !document.getElementById('build-cancel').disabled, null, { timeout: WAIT_MS });
  await page.click('#build-cancel');
  await page.waitForFunction(() => /cancelled/.test(document.getElementById('build-status').textContent),
    null, { timeout: WAIT_MS });
  const after = (await api('ListMaps', {})).maps;
  assert.equal(after.filter((m) => m.params.seed === '12').length, 0);
  assert.deepEqual(page.seen.errors, []);
  await page.context().close();
});

// The map view of the 100 000-sample map: time to interactive, the heatmap's numbers against
// GetMap, hover and click.
test('the heatmap shows GetMap\'s numbers; hover and click show a cuboid', async () => {
  assert.ok(mapId, 'the build test made the map');
  const page = await open();
  await go(page, `#/map/${mapId}`);
  await page.waitForSelector('#view[data-interactive-ms]', { timeout: WAIT_MS });
  const ms = Number(await page.getAttribute('#view', 'data-interactive-ms'));
  console.log(`measured: navigation to interactive map view (100 000 samples): ${ms.toFixed(0)} ms ` +
    '(Performance API, includes the token prompt)');
  // A fresh navigation with the token in the tab already: no prompt in the measurement.
  await go(page, `#/map/${mapId}`);
  await page.waitForSelector('#view[data-interactive-ms]', { timeout: WAIT_MS });
  const fresh = Number(await page.getAttribute('#view', 'data-interactive-ms'));
  const phase = async (name) => Number(await page.getAttribute('#view', `data-${name}-ms`)).toFixed(0);
  const nav = await page.evaluate(() => performance.getEntriesByType('navigation')[0].toJSON());
  console.log(`measured: navigation to interactive map view (100 000 samples): ${fresh.toFixed(0)} ms ` +
    `(DOMContentLoaded ${nav.domContentLoadedEventEnd.toFixed(0)} ms, summary received ` +
    `${await phase('summary')} ms); ` +
    `${await page.textContent('#mv-size')}; ${await page.textContent('#mv-transfer')}`);

  // A person's summary first; the transfer size only in the details.
  assert.match(await page.textContent('#mv-size'),
    /^100000 samples in \d+ cuboids of 0\.25 m, 6 directions of motion$/);
  assert.match(await page.textContent('#mv-transfer'), /^this view arrived as \d+ bytes of JSON \(\d+ x \d+ cells\) in \d+ ms$/);
  assert.equal(await page.isVisible('#mv-transfer'), false);

  const served = (await api('ListBodyRegions', {})).regions.map((r) => r.name);
  assert.deepEqual(await page.$$eval('#mv-region option', (os) => os.map((o) => o.value)), served);
  const reference = await api('GetMap', { map: { mapId }, regions: ['hand_fingers'] });
  const check = (figure, stat, pick, direction = 0, slice = 'middle') =>
    checkHeatmap(page, reference, figure, stat, pick, direction, slice);
  await check('mass', 'median', (c, s) => c.reflectedMassKg[s]);
  await check('omegaFree', 'max', (c, s) => c.omegaFreeMps[s]);
  await check('omegaZero', 'p05', (c, s) => c.omegaZeroMps[s]);
  await check('permitted', 'min', (c, s) => c.regions[0].safeVelocityMps[s]);
  await check('faster', 'median', (c) => c.regions[0].fractionFaster);
  await check('mass', 'max', (c, s) => c.reflectedMassKg[s], 3);
  await check('omegaFree', 'median', (c, s) => c.omegaFreeMps[s], 0);
  // The extreme over z: the worst case of each column of cuboids.
  await check('mass', 'p95', (c, s) => c.reflectedMassKg[s], 0, 'all');
  await check('permitted', 'median', (c, s) => c.regions[0].safeVelocityMps[s], 2, 'all');
  await check('omegaZero', 'min', (c, s) => c.omegaZeroMps[s], 0, 'all');
  await check('mass', 'median', (c, s) => c.reflectedMassKg[s]);
  const byId = new Map(reference.cuboids.map((c) => [c.cuboidId, c]));
  await page.selectOption('#mv-figure', 'mass');

  // Hover then click a cuboid of the slice, at its place on the chart.
  const target = await hoverAndClick(page, byId);
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'map-view');
  page.target = target;

  // The paper's payload (prefilled): the page shows UpdatePayload's figures for the cuboid.
  await page.click('#pl-apply');
  await page.waitForSelector('#payload-table', { timeout: WAIT_MS * 3 });
  const paper = {
    massKg: 2, comM: { x: 0.05, y: 0.01, z: 0.015 },
    inertiaKgm2: { ixx: 0.2, iyy: 0.3, izz: 0.4, ixy: 0, ixz: 0, iyz: 0 },
  };
  const reply = await api('UpdatePayload', {
    map: { mapId }, payload: paper, points: [{ name: 'poi', positionM: { x: 0, y: 0, z: 0.1 } }],
    cuboids: [target.id], directions: [0], regions: ['hand_fingers'],
  });
  const rows = await page.$$eval('#payload-table tbody tr', (trs) => trs.map((tr) =>
    [...tr.querySelectorAll('td')].map((td) => td.dataset.value ?? td.textContent)));
  const expected = [];
  for (const p of reply.cells[0].points) {
    expected.push([`${p.name}: reflected mass (kg)`, ...['min', 'p05', 'median', 'p95', 'max'].map((s) => String(p.reflectedMassKg[s]))]);
    for (const r of p.regions) {
      expected.push([`${p.name}: permitted, ${r.region} (m/s, force limit)`, ...['min', 'p05', 'median', 'p95', 'max'].map((s) => String(r.safeVelocityMps[s]))]);
    }
  }
  assert.deepEqual(rows, expected);
  assert.match(await page.textContent('#pl-details'), /mass matrix evaluations for this update: 0 /);
  // The heatmap now shows the tip's mass with the payload, cell by cell.
  const heat = await readHeatmap(page);
  checkPainted(heat, 'with the payload');
  const tip = reply.cells[0].points[0];
  const at = heat.ids.flatMap((row, j) => row.map((id, i) => [id, j, i])).find(([id]) => id === target.id);
  assert.equal(heat.z[at[1]][at[2]], tip.reflectedMassKg.median);
  await page.waitForFunction(() => document.getElementById('cuboid-chart').data.length === 4, null, { timeout: WAIT_MS });
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'payload');

  // A box payload whose leading point strikes the palm with 0.25 cm^2: the page shows
  // UpdatePayload's leading point, bound by the pressure limit.
  await page.selectOption('#pl-shape', 'box');
  await page.fill('#pl-shape-values', '0.02,0,0.08,0.04,0.03,0.06');
  await page.fill('#pl-leading-contact', 'palm_dominant 0.25');
  await page.click('#pl-apply');
  await page.waitForFunction(() => /leading: /.test(document.getElementById('payload-table')?.textContent ?? ''),
    null, { timeout: WAIT_MS * 3 });
  const shaped = await api('UpdatePayload', {
    map: { mapId },
    payload: { ...paper, shape: { box: { centreM: { x: 0.02, y: 0, z: 0.08 }, halfExtentsM: { x: 0.04, y: 0.03, z: 0.06 },
      rpyRad: { x: 0, y: 0, z: 0 } } }, leadingContact: { location: 'palm_dominant', areaCm2: 0.25 } },
    points: [{ name: 'poi', positionM: { x: 0, y: 0, z: 0.1 } }],
    cuboids: [target.id], directions: [0], regions: ['hand_fingers'],
  });
  const leading = shaped.cells[0].points.find((p) => p.name === 'leading');
  assert.equal(leading.regions[0].binding, 'BINDING_LIMIT_PRESSURE');
  const leadingRow = await page.$$eval('#payload-table tbody tr', (trs) => trs.map((tr) =>
    [...tr.querySelectorAll('td')].map((td) => td.dataset.value ?? td.textContent))
    .find((cells) => cells[0].startsWith('leading: permitted')));
  assert.deepEqual(leadingRow, ['leading: permitted, hand_fingers (m/s, pressure limit)',
    ...['min', 'p05', 'median', 'p95', 'max'].map((s) => String(leading.regions[0].safeVelocityMps[s]))]);
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'payload-shape');
  await page.context().close();
});

// A map at 5 cm (a small sample count keeps the test cheap): the heatmap's numbers against
// GetMap's, hover and click, the changes of view, and the bytes and times per view (logged).
test('a 5 cm map: the heatmap shows GetMap\'s numbers; hover and click show a cuboid', async () => {
  const built = await api('BuildMap', { robot: 'puma560', params: { cuboidSideM: 0.05, samples: '20000', seed: '21' } });
  const fineId = built.map.mapId;
  const page = await open();
  await go(page, `#/map/${fineId}`);
  await page.waitForSelector('#view[data-interactive-ms]', { timeout: WAIT_MS });
  await go(page, `#/map/${fineId}`);  // the token in the tab already: no prompt measured
  await page.waitForSelector('#view[data-interactive-ms]', { timeout: WAIT_MS });
  console.log(`measured: navigation to interactive map view (20 000 samples, 5 cm): ` +
    `${Number(await page.getAttribute('#view', 'data-interactive-ms')).toFixed(0)} ms; ` +
    `${await page.textContent('#mv-size')}; ${await page.textContent('#mv-transfer')}`);
  assert.match(await page.textContent('#mv-size'),
    /^20000 samples in \d+ cuboids of 0\.05 m, 6 directions of motion$/);
  const reference = await api('GetMap', { map: { mapId: fineId }, directions: [0], regions: ['hand_fingers'] });
  const check = (figure, stat, pick, slice) =>
    checkHeatmap(page, reference, figure, stat, pick, 0, slice);
  await check('omegaFree', 'max', (c, s) => c.omegaFreeMps[s], 'middle');
  await check('permitted', 'min', (c, s) => c.regions[0].safeVelocityMps[s], 'all');
  await check('faster', 'median', (c) => c.regions[0].fractionFaster, 'all');
  await check('mass', 'max', (c, s) => c.reflectedMassKg[s], 'all');
  await check('mass', 'median', (c, s) => c.reflectedMassKg[s], 'middle');
  const fineById = new Map(reference.cuboids.map((c) => [c.cuboidId, c]));
  await hoverAndClick(page, fineById);

  // The canvas says what it shows, and the keyboard reaches its cells: from the first cell, the
  // arrow keys move the cursor (its details as text), Enter opens the cuboid.
  assert.match(await page.getAttribute('#heatmap canvas', 'aria-label'),
    /^Heatmap of reflected mass \(kg\), median: \d+ by \d+ cells of 0\.05 m, x from -?[\d.]+ m, y from -?[\d.]+ m; values from [\d.e+-]+ to [\d.e+-]+ kg\./);
  const key = await page.evaluate(() => {
    const { ids } = document.getElementById('heatmap').drawn;
    let best = null;
    for (let j = 0; j < ids.length; ++j) {
      for (let i = 0; i < ids[j].length; ++i) {
        if (ids[j][i] !== null && (!best || i + j < best.i + best.j)) best = { j, i, id: ids[j][i] };
      }
    }
    return best;
  });
  await page.mouse.move(1, 1);  // off the chart: no cell under the pointer
  await page.focus('#heatmap canvas');
  await page.keyboard.press('ArrowRight');  // the cursor appears on the first cell
  for (let n = 0; n < key.i; ++n) await page.keyboard.press('ArrowRight');
  for (let n = 0; n < key.j; ++n) await page.keyboard.press('ArrowUp');
  assert.match(await page.textContent('#heatmap .heatmap-hover'), new RegExp(`, cuboid ${key.id}$`));
  await page.waitForSelector(`#hover-table[data-cuboid="${key.id}"]`, { timeout: WAIT_MS });
  await page.keyboard.press('Enter');
  await page.waitForFunction((id) => /Safety Map of cuboid (\d+)/.exec(
    document.querySelector('#cuboid-chart .gtitle')?.textContent ?? '')?.[1] === String(id),
  key.id, { timeout: WAIT_MS });
  assert.equal(await page.evaluate(() => document.getElementById('cuboid-chart').data[0].x.length),
    Number(fineById.get(key.id).sampleCount));
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'map-view-5cm');
  await page.context().close();
});

test('a query shows the same numbers as the CLI', async () => {
  const page = await open();
  await go(page, '#/query');
  // The page's body regions are the service's (ListBodyRegions), in its order.
  const served = (await api('ListBodyRegions', {})).regions.map((r) => r.name);
  assert.equal(served.length, 12);
  assert.deepEqual(await page.$$eval('#q-region option', (os) => os.map((o) => o.value)), served);
  await page.selectOption('#q-robot', 'puma560');
  await page.fill('#q-q', '0.3,0.8,-1.2,0.4,0.9,0.2');
  await page.fill('#q-u', '1,0,0');
  await page.selectOption('#q-region', 'hand_fingers');
  await page.click('#query button[type=submit]');
  await page.waitForSelector('#q-velocities', { timeout: WAIT_MS });
  const cli = JSON.parse(execFileSync(CLI, ['query', '--robot', 'puma560', '--q', '0.3,0.8,-1.2,0.4,0.9,0.2',
    '--u', '1,0,0', '--region', 'hand_fingers', '--json', '--server', GRPC_ADDRESS,
    '--token', ADMIN_TOKEN], { encoding: 'utf8' }));
  const shown = async (selector) => Number(await page.getAttribute(selector, 'data-value'));
  assert.equal(await shown('#q-mass-out'), cli.reflected_mass_kg);
  for (const [mode, key] of [['omegaZero', 'omega_zero'], ['omegaFree', 'omega_free'],
    ['pseudoInverse', 'pseudo_inverse'], ['worstCaseComponent', 'worst_case_component'],
    ['leverArm', 'lever_arm']]) {
    assert.equal(await shown(`#q-velocities td[data-mode=${mode}]`), cli.max_velocity_mps[key], mode);
  }
  const safe = cli.safe_velocity.find((s) => s.region === 'hand_fingers');
  assert.equal(await shown('#q-safe td[data-point=tip][data-region=hand_fingers]'), safe.v_max_mps);
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'query');

  // The payload's shape and a point's contact: the leading point and the binding limit are the
  // CLI's.
  await page.fill('#q-mass', '2');
  await page.selectOption('#q-shape', 'box');
  await page.fill('#q-shape-values', '0.02,0,0.08,0.04,0.03,0.06');
  await page.fill('#q-leading-contact', 'palm_dominant 0.25');
  await page.fill('#q-points', 'tool 0 0 0.1 palm_dominant 0.5');
  await page.click('#query button[type=submit]');
  await page.waitForSelector('#q-leading', { timeout: WAIT_MS });
  const shapedCli = JSON.parse(execFileSync(CLI, ['query', '--robot', 'puma560', '--q', '0.3,0.8,-1.2,0.4,0.9,0.2',
    '--u', '1,0,0', '--region', 'hand_fingers', '--payload-mass', '2',
    '--payload-box', '0.02,0,0.08,0.04,0.03,0.06', '--payload-contact', 'palm_dominant:0.25',
    '--poi', 'tool=0,0,0.1@palm_dominant:0.5', '--json', '--server', GRPC_ADDRESS,
    '--token', ADMIN_TOKEN], { encoding: 'utf8' }));
  for (const point of ['tip', 'tool', 'leading']) {
    const want = shapedCli.safe_velocity.find((s) => s.point === point && s.region === 'hand_fingers');
    assert.equal(await shown(`#q-safe td[data-point=${point}][data-region=hand_fingers]`), want.v_max_mps, point);
  }
  assert.equal(shapedCli.safe_velocity.find((s) => s.point === 'leading').binding, 'pressure');
  assert.match(await page.textContent('#q-safe'), /pressure \(130 N\)/);
  assert.match(await page.textContent('#q-leading'),
    new RegExp(`: ${shapedCli.leading.position_m.map(String).join(', ').replace(/\./g, '\\.')};`));
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'query-shape');
  await page.context().close();
});

test('a server error is shown visibly, with the server\'s message as text', async () => {
  const page = await open();
  await go(page, '#/map/987654');
  const expected = await fetch(`${DASHBOARD_URL}/v1/GetMap`, {
    method: 'POST', body: JSON.stringify({ map: { mapId: '987654' }, regions: ['hand_fingers'] }),
    headers: { 'Content-Type': 'application/json', Authorization: `Bearer ${ADMIN_TOKEN}` },
  }).then((r) => r.json());
  assert.equal(expected.status, 'NOT_FOUND');
  assert.ok(await page.isVisible('#error'));
  assert.equal(await page.textContent('#error'), `NOT_FOUND (HTTP 404): ${expected.message}`);
  await shot(page, 'server-error');
  await page.context().close();
});

test('a reader token cannot register a robot', async () => {
  const page = await open(READER_TOKEN);
  await go(page, '#/robots');
  await page.fill('#reg-name', 'reader_robot');
  await page.fill('#reg-urdf', '<robot name="r"><link name="a"/></robot>');
  await page.click('#register button[type=submit]');
  await page.waitForSelector('#error:not([hidden])', { timeout: WAIT_MS });
  assert.equal(await page.textContent('#error'),
    'PERMISSION_DENIED (HTTP 403): RegisterRobot needs the admin role; the token has the reader role');
  const robots = (await api('ListRobots', {})).robots;
  assert.ok(!robots.some((r) => r.name === 'reader_robot'));
  await shot(page, 'reader-register');
  await page.context().close();
});

test('names and messages with markup are shown as text', async () => {
  const markup = '<img src=x onerror=window.__xss=1>';
  const escaped = markup.replace(/</g, '&lt;').replace(/>/g, '&gt;');
  const urdf = `<robot name="m"><link name="${escaped}"/><joint name="${escaped.replace('x ', 'y ')}" ` +
    `type="revolute"><parent link="${escaped}"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-1" ` +
    'upper="1" effort="1" velocity="1"/></joint><link name="l1"><inertial><origin xyz="0.3 0 0"/>' +
    '<mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>' +
    '</link></robot>';
  await api('RegisterRobot', { name: 'markup_robot', urdf });
  const page = await open();
  await page.addInitScript(() => { window.__xss = undefined; });
  await go(page, '#/robots');
  const section = page.locator('section[data-robot="markup_robot"]');
  assert.equal(await section.locator('code.base').textContent(), markup);
  assert.equal(await section.locator('table.joints tbody td').first().textContent(), markup.replace('x ', 'y '));
  // A server message that repeats a name with markup.
  await go(page, '#/query');
  await page.evaluate(() => {
    const select = document.getElementById('q-robot');
    const option = document.createElement('option');
    option.value = '<img src=x onerror=window.__xss=2>';
    option.textContent = 'markup';
    select.appendChild(option);
    select.value = option.value;
  });
  await page.click('#query button[type=submit]');
  await page.waitForSelector('#error:not([hidden])', { timeout: WAIT_MS });
  assert.match(await page.textContent('#error'), /<img src=x onerror=window.__xss=2>/);
  assert.equal(await page.locator('img').count(), 0, 'an element was made from a name');
  assert.equal(await page.evaluate(() => window.__xss), undefined);
  assert.deepEqual(page.seen.dialogs, []);
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'markup');
  await page.context().close();
});

// The trajectory page: a small PUMA 560 path uploaded as CSV, both timings. Durations and plotted
// numbers against CheckTrajectory's own replies; the downloaded CSVs byte for byte against the
// CLI's --out (the retimed one from the remote CLI, the time-optimal one from the local CLI on
// the shipped URDF); a bad CSV's message; a point's name with markup shown as text.
test('the trajectory page shows speeds before and after and downloads the CLI\'s CSV', async () => {
  const dir = mkdtempSync(path.join(tmpdir(), 'trajectory-page-'));
  const qa = [0, 0.3, -0.5, 0, 0.4, 0];
  const qb = [0.8, 0.6, -0.9, 0.5, 0.1, 0.4];
  const waypoints = Array.from({ length: 11 }, (_, k) => {
    const w = 0.5 - 0.5 * Math.cos(Math.PI * k / 10);
    return { tS: k / 10, jointPositionsRad: qa.map((a, j) => a + (qb[j] - a) * w) };
  });
  const csv = path.join(dir, 'path.csv');
  writeFileSync(csv, `t,q1,q2,q3,q4,q5,q6\n${waypoints.map((w) => [w.tS, ...w.jointPositionsRad].join(',')).join('\n')}\n`);
  const base = { robot: 'puma560', regions: ['chest'], contact: 'CONTACT_TYPE_TRANSIENT',
    points: [{ point: { name: 'tool', positionM: { x: 0, y: 0, z: 0.1 } } }] };
  const linear = { ...base, resolution: 10, detail: 'TRAJECTORY_DETAIL_EVERY_SAMPLE' };
  const cliCommon = ['--trajectory', csv, '--region', 'chest', '--poi', 'tool=0,0,0.1'];
  const remote = ['--server', GRPC_ADDRESS, '--token', ADMIN_TOKEN];

  const page = await open();
  await go(page, '#/trajectory');
  const run = async () => {
    await page.click('#tr-run');
    await page.waitForSelector('#view[data-state=done], #view[data-state=failed]', { timeout: WAIT_MS });
    assert.equal(await page.getAttribute('#view', 'data-state'), 'done', await page.textContent('#error'));
  };
  const chart = (id) => page.evaluate((sel) => document.getElementById(sel).data.map((t) => ({ name: t.name, x: t.x, y: t.y })), id);
  const downloaded = async () => {
    const [file] = await Promise.all([page.waitForEvent('download', { timeout: WAIT_MS }), page.click('#tr-download')]);
    return readFileSync(await file.path(), 'utf8');
  };
  await page.selectOption('#tr-robot', 'puma560');
  await page.setInputFiles('#tr-file', csv);
  await page.selectOption('#tr-regions', ['chest']);
  await page.fill('#tr-points', 'tool 0 0 0.1');

  // Retimed segments: before is the given timing's check, after the retimed waypoints' check.
  await run();
  const before = await api('CheckTrajectory', { ...linear, waypoints });
  const retimed = before.retimed.waypoints;
  const after = await api('CheckTrajectory', { ...linear, waypoints: retimed });
  assert.equal(Number(await page.getAttribute('#tr-duration-before', 'data-value')), 1);
  assert.equal(Number(await page.getAttribute('#tr-duration-after', 'data-value')), retimed[retimed.length - 1].tS - retimed[0].tS);
  const speeds = (reply, k) => reply.samples.map((s) => s.points[k].speedMps);
  const permitted = (reply, k) => reply.samples.map((s) => s.points[k].permittedMps ?? null);
  const shownBefore = await chart('tr-chart-before');
  assert.deepEqual(shownBefore.map((t) => t.name), ['tip speed', 'tip permitted (chest)', 'tool speed', 'tool permitted (chest)']);
  assert.deepEqual(shownBefore[0].x, before.samples.map((s) => s.tS));
  assert.deepEqual(shownBefore[0].y, speeds(before, 0));
  assert.deepEqual(shownBefore[1].y, permitted(before, 0));
  assert.deepEqual(shownBefore[3].y, permitted(before, 1));
  const shownAfter = await chart('tr-chart-after');
  assert.deepEqual(shownAfter[0].x, after.samples.map((s) => s.tS));
  assert.deepEqual(shownAfter[2].y, speeds(after, 1));
  assert.match(await page.textContent('#tr-limiting-before'), /limited by (tip|tool) on chest at t = /);
  assert.match(await page.textContent('#tr-chart-before'), /t \(s\)/);
  assert.match(await page.textContent('#tr-chart-before'), /speed \(m\/s\)/);
  const retimedOut = path.join(dir, 'retimed.csv');
  execFileSync(CLI, ['check-trajectory', '--robot', 'puma560', ...cliCommon, '--out', retimedOut, ...remote],
    { stdio: ['ignore', 'ignore', 'ignore'] });
  assert.equal(await downloaded(), readFileSync(retimedOut, 'utf8'));
  await shot(page, 'trajectory-retimed');

  // Time-optimal on a small grid, one acceleration limit for every joint.
  await page.selectOption('#tr-timing', 'optimal');
  await page.fill('#tr-grid', '100');
  await page.fill('#tr-period', '0.01');
  await page.fill('#tr-accel-all', '4');
  await run();
  const optimal = await api('CheckTrajectory', { ...base, waypoints, timing: 'TRAJECTORY_TIMING_TIME_OPTIMAL',
    gridPoints: 100, outputPeriodS: 0.01, accelerationLimitAllRadps2: 4, gridBounds: true });
  const timed = optimal.timeOptimal;
  assert.equal(Number(await page.getAttribute('#tr-duration-after', 'data-value')), timed.durationS);
  const shownOptimal = await chart('tr-chart-after');
  assert.deepEqual(shownOptimal[0].x, timed.grid.map((g) => g.tS));
  assert.deepEqual(shownOptimal[2].y, timed.grid.map((g) => g.sdot * g.points[1].speedPerSdotMps));
  assert.deepEqual(shownOptimal[3].y, timed.grid.map((g) => g.points[1].permittedMps ?? null));
  assert.equal(await page.locator('#tr-limiting-after tbody tr').count(), timed.limiting.length);
  const timedOut = path.join(dir, 'timed.csv');
  execFileSync(CLI, ['local', 'check-trajectory', '--urdf', path.join(REPO, 'robots', 'puma560.urdf'), ...cliCommon,
    '--time-optimal', '--grid', '100', '--period', '0.01', '--acceleration-limits', '4,4,4,4,4,4', '--out', timedOut],
  { stdio: ['ignore', 'ignore', 'ignore'] });
  const timedCsv = await downloaded();
  assert.equal(timedCsv, readFileSync(timedOut, 'utf8'));
  assert.equal(timedCsv.split('\n')[0], `t,${['q', 'qd', 'qdd'].flatMap((c) => [1, 2, 3, 4, 5, 6].map((i) => `${c}${i}`)).join(',')}`);
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'trajectory-time-optimal');

  // A robot with stored acceleration limits: the page prefills them and the reply is the one
  // that uses the robot's limits.
  const stored = [3, 4, 4, 4, 4, 4];
  await api('RegisterRobot', { name: 'puma_accel', urdf: readFileSync(path.join(REPO, 'robots', 'puma560.urdf'), 'utf8'),
    overrides: stored.map((a, j) => ({ joint: `joint${j + 1}`, accelerationLimitRadps2: a })) });
  await go(page, '#/trajectory');
  await page.selectOption('#tr-robot', 'puma_accel');
  for (const [j, a] of stored.entries()) assert.equal(await page.inputValue(`#tr-accel-${j + 1}`), String(a));
  await page.setInputFiles('#tr-file', csv);
  await page.selectOption('#tr-regions', ['chest']);
  await page.fill('#tr-points', 'tool 0 0 0.1');
  await page.selectOption('#tr-timing', 'optimal');
  await page.fill('#tr-grid', '100');
  await page.fill('#tr-period', '0.01');
  // With the paper's payload as a box: its leading point is checked too.
  await page.fill('#tr-mass', '2');
  await page.fill('#tr-com', '0.05,0.01,0.015');
  await page.fill('#tr-inertia', '0.02,0.03,0.04,0,0,0');
  await page.selectOption('#tr-shape', 'box');
  await page.fill('#tr-shape-values', '0.02,0,0.08,0.04,0.03,0.06');
  await run();
  const robotLimits = await api('CheckTrajectory', { ...base, robot: 'puma_accel', waypoints,
    timing: 'TRAJECTORY_TIMING_TIME_OPTIMAL', gridPoints: 100, outputPeriodS: 0.01, gridBounds: true,
    payload: { massKg: 2, comM: { x: 0.05, y: 0.01, z: 0.015 },
      inertiaKgm2: { ixx: 0.02, iyy: 0.03, izz: 0.04, ixy: 0, ixz: 0, iyz: 0 },
      shape: { box: { centreM: { x: 0.02, y: 0, z: 0.08 }, halfExtentsM: { x: 0.04, y: 0.03, z: 0.06 },
        rpyRad: { x: 0, y: 0, z: 0 } } } } });
  assert.deepEqual(robotLimits.points.map((p) => p.name), ['tip', 'tool', 'leading']);
  assert.equal(Number(await page.getAttribute('#tr-duration-after', 'data-value')), robotLimits.timeOptimal.durationS);
  assert.notEqual(robotLimits.timeOptimal.durationS, timed.durationS);
  const shownLeading = (await chart('tr-chart-after'))[4];
  assert.equal(shownLeading.name, 'leading speed');
  assert.deepEqual(shownLeading.y, robotLimits.timeOptimal.grid.map((g) => g.sdot * g.points[2].speedPerSdotMps));
  assert.deepEqual(await page.$$eval('#tr-warnings-after li', (items) => items.map((li) => li.textContent)),
    robotLimits.warnings);
  await page.fill('#tr-mass', '');
  await page.selectOption('#tr-shape', 'none');

  // A bad CSV: the message names the file, the line and the column.
  const bad = path.join(dir, 'bad.csv');
  writeFileSync(bad, 't,q1,q2,q3,q4,q5,q6\n0,0,0.3,-0.5,0,0.4,0\n0.5,0,0.3,x1,0,0.4,0\n');
  await page.setInputFiles('#tr-file', bad);
  await page.click('#tr-run');
  await page.waitForSelector('#view[data-state=failed]', { timeout: WAIT_MS });
  // The local CLI's message for the same file (run in its directory, so it names 'bad.csv').
  const cliError = () => {
    try {
      execFileSync(CLI, ['local', 'check-trajectory', '--urdf', path.join(REPO, 'robots', 'puma560.urdf'),
        '--trajectory', 'bad.csv', '--region', 'chest'], { cwd: dir, encoding: 'utf8', stdio: ['ignore', 'ignore', 'pipe'] });
    } catch (error) {
      const prefix = 'safetymap local check-trajectory: ';
      return error.stderr.split('\n').find((l) => l.startsWith(prefix)).slice(prefix.length);
    }
    throw new Error('the CLI took bad.csv');
  };
  assert.equal(await page.textContent('#error'), "bad.csv line 3, column q3: 'x1' is not a number");
  assert.equal(await page.textContent('#error'), cliError());
  writeFileSync(bad, '# joint velocities misnamed\nt,q1,q2,q3,q4,q5,q6,qd1,qd3\n');
  await page.setInputFiles('#tr-file', bad);
  await page.click('#tr-run');
  await page.waitForSelector('#view[data-state=failed]', { timeout: WAIT_MS });
  assert.equal(await page.textContent('#error'),
    "bad.csv line 2: column 8 is 'qd1'; after t,q1,...,q6 only qd1,...,qd6 may follow");
  assert.equal(await page.textContent('#error'), cliError());

  // A point named with markup: shown as text in the page and in the charts' legends.
  const markup = '<img/src=x/onerror=window.__xss=3>';
  await page.evaluate(() => { window.__xss = undefined; });
  await page.setInputFiles('#tr-file', csv);
  await page.fill('#tr-points', `${markup} 0 0 0.1`);
  await run();
  assert.match(await page.textContent('#tr-points-checked'), new RegExp(`${markup.replace(/[/.]/g, '\\$&')} \\(chest\\)`));
  const legend = await page.$$eval('#tr-chart-after .legendtext', (nodes) => nodes.map((n) => n.textContent));
  assert.ok(legend.includes(`${markup} speed`), JSON.stringify(legend));
  assert.equal(await page.locator('img').count(), 0, 'an element was made from a name');
  assert.equal(await page.evaluate(() => window.__xss), undefined);
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'trajectory-markup');
  await page.context().close();
  rmSync(dir, { recursive: true, force: true });
});

// The whole arm: the iiwa 14 with its public collision cylinders and a capsule. The query page
// with joint velocities names the limiting link, point, region, binding and ratio (the CLI's),
// the trajectory page the limiting link of CheckTrajectory's reply, and its charts draw one
// curve per link (its point with the largest ratio at each sample); a link named with markup is
// shown as text.
test('the query and trajectory pages show which link limits the speed', async () => {
  const urdfPath = path.join(REPO, 'tests', 'fixtures', 'iiwa14_primitive_collision.urdf');
  const capsule = { link: 'iiwa_link_6', radiusM: 0.06, segmentM: [0, 0, 0, 0, 0.081, 0] };
  // Links 6 and 7 carry collision meshes that this request sends no hull of: capsules there.
  const flange = { link: 'iiwa_link_7', radiusM: 0.05 };
  await api('RegisterRobot', { name: 'iiwa_arm', urdf: readFileSync(urdfPath, 'utf8'), linkCapsules: [capsule, flange],
    linkRegions: [{ link: 'iiwa_link_2', regions: ['chest'] }] });
  const page = await open();
  await go(page, '#/query');
  await page.selectOption('#q-robot', 'iiwa_arm');
  const q = '0,0.4,0,-0.8,0,0.5,0';
  const qd = '0.5,-0.4,0.3,0.6,-0.2,0.4,0.1';
  await page.fill('#q-q', q);
  await page.fill('#q-u', '1,0,0');
  await page.fill('#q-qd', qd);
  await page.selectOption('#q-region', 'hand_fingers');
  await page.click('#query button[type=submit]');
  await page.waitForSelector('#q-limiting', { timeout: WAIT_MS });
  const cli = JSON.parse(execFileSync(CLI, ['query', '--robot', 'iiwa_arm', '--q', q, '--u', '1,0,0',
    '--region', 'hand_fingers', '--qd', qd, '--json', '--server', GRPC_ADDRESS, '--token', ADMIN_TOKEN],
  { encoding: 'utf8' }));
  const attribute = (name) => page.getAttribute('#q-limiting', `data-${name}`);
  for (const key of ['link', 'point', 'region', 'binding']) assert.equal(await attribute(key), cli.limiting[key], key);
  assert.equal(Number(await attribute('ratio')), cli.limiting.ratio);
  assert.match(await page.textContent('#q-limiting'),
    new RegExp(`^limited by link ${cli.limiting.link}, point ${cli.limiting.point.replace('.', '\\.')}: `));
  // One row per link with its largest ratio, the CLI's.
  const links = [...new Set(cli.links.map((p) => p.link))];
  assert.equal(await page.locator('#q-link-table tbody tr').count(), links.length);
  for (const link of links) {
    const largest = Math.max(...cli.links.filter((p) => p.link === link).map((p) => p.ratio ?? 0));
    assert.equal(Number(await page.getAttribute(`#q-link-table td[data-link="${link}"]`, 'data-value')), largest, link);
  }
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'query-links');

  // The trajectory page: the limiting link of the given timing and of the retimed one.
  const dir = mkdtempSync(path.join(tmpdir(), 'trajectory-links-'));
  const csv = path.join(dir, 'iiwa.csv');
  writeFileSync(csv, 't,q1,q2,q3,q4,q5,q6,q7\n0,0,0.3,0,-0.8,0,0.5,0\n0.5,0.6,0.6,0.3,-1.1,0.4,0.2,0.5\n' +
    '1,1.2,0.9,0.5,-1.4,0.8,-0.2,1\n');
  await go(page, '#/trajectory');
  await page.selectOption('#tr-robot', 'iiwa_arm');
  await page.setInputFiles('#tr-file', csv);
  await page.fill('#tr-resolution', '4');
  await page.selectOption('#tr-regions', ['hand_fingers']);
  await page.click('#tr-run');
  await page.waitForSelector('#view[data-state=done], #view[data-state=failed]', { timeout: WAIT_MS });
  assert.equal(await page.getAttribute('#view', 'data-state'), 'done', await page.textContent('#error'));
  const waypoints = [[0, 0, 0.3, 0, -0.8, 0, 0.5, 0], [0.5, 0.6, 0.6, 0.3, -1.1, 0.4, 0.2, 0.5],
    [1, 1.2, 0.9, 0.5, -1.4, 0.8, -0.2, 1]].map(([tS, ...jointPositionsRad]) => ({ tS, jointPositionsRad }));
  const before = await api('CheckTrajectory', { robot: 'iiwa_arm', regions: ['hand_fingers'],
    contact: 'CONTACT_TYPE_TRANSIENT', points: [], resolution: 4, detail: 'TRAJECTORY_DETAIL_EVERY_SAMPLE', waypoints });
  const limitingPoint = before.limiting.point;
  assert.ok(limitingPoint.includes(':'), `a link point limits this path: ${limitingPoint}`);
  const [link, point] = [limitingPoint.slice(0, limitingPoint.indexOf(':')), limitingPoint.slice(limitingPoint.indexOf(':') + 1)];
  const shownLink = (name) => page.getAttribute('#tr-link-before', `data-${name}`);
  assert.equal(await shownLink('link'), link);
  assert.equal(await shownLink('point'), point);
  assert.equal(await shownLink('region'), before.limiting.region);
  assert.equal(Number(await shownLink('ratio')), before.maxRatio);
  assert.match(await page.textContent('#tr-link-before'), new RegExp(`^limiting link ${link}, point `));
  assert.ok(await page.isVisible('#tr-link-after'));
  // The chart: the tip, then one curve per link with shapes; the limiting link's is its points'
  // largest ratio at each sample.
  const traces = await page.evaluate(() => document.getElementById('tr-chart-before').data.map((t) => ({ name: t.name, y: t.y })));
  const shapeLinks = [...new Set(before.points.slice(1).map((p) => p.name.slice(0, p.name.indexOf(':'))))];
  assert.deepEqual(traces.map((t) => t.name),
    ['tip speed', 'tip permitted (hand_fingers)', ...shapeLinks.flatMap((l) => {
      const regions = before.points.find((p) => p.name.startsWith(`${l}:`)).regions.join(', ');
      return [`link ${l} speed`, `link ${l} permitted (${regions})`];
    })]);
  const members = before.points.map((p, k) => (p.name.startsWith(`${link}:`) ? k : -1)).filter((k) => k >= 0);
  const ratio = (s, k) => (s.points[k].permittedMps === undefined || !(s.points[k].speedMps > 0) ? 0
    : s.points[k].speedMps / s.points[k].permittedMps);
  const expected = before.samples.map((s) => {
    const best = members.reduce((a, k) => (ratio(s, k) > ratio(s, a) ? k : a));
    return s.points[best].speedMps;
  });
  assert.deepEqual(traces.find((t) => t.name === `link ${link} speed`).y, expected);
  assert.deepEqual(page.seen.errors, []);
  await shot(page, 'trajectory-links');

  // A link named with markup: its name is shown as text, no element is made from it.
  const markup = '<img src=x onerror=window.__xss=4>';
  const escaped = markup.replace(/</g, '&lt;').replace(/>/g, '&gt;');
  await api('RegisterRobot', { name: 'markup_arm', linkCapsules: [{ link: markup, radiusM: 0.05,
    segmentM: [0, 0, 0, 0.3, 0, 0] }], urdf: '<robot name="m"><link name="base"/><joint name="j1" ' +
    `type="revolute"><parent link="base"/><child link="${escaped}"/><axis xyz="0 0 1"/><limit ` +
    `lower="-1" upper="1" effort="1" velocity="1"/></joint><link name="${escaped}"><inertial>` +
    '<origin xyz="0.3 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" ' +
    'izz="0.01"/></inertial></link></robot>' });
  await page.evaluate(() => { window.__xss = undefined; });
  await go(page, '#/query');
  await page.selectOption('#q-robot', 'markup_arm');
  await page.fill('#q-q', '0.3');
  await page.fill('#q-qd', '1');
  await page.click('#query button[type=submit]');
  await page.waitForSelector('#q-limiting', { timeout: WAIT_MS });
  assert.equal(await page.getAttribute('#q-limiting', 'data-link'), markup);
  assert.ok((await page.textContent('#q-limiting')).startsWith(`limited by link ${markup}, point capsule0.end`));
  assert.equal(await page.locator('img').count(), 0, 'an element was made from a link name');
  assert.equal(await page.evaluate(() => window.__xss), undefined);
  assert.deepEqual(page.seen.errors, []);
  await page.context().close();
  rmSync(dir, { recursive: true, force: true });
});
