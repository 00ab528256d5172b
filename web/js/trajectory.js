// The trajectory page (#/trajectory): a waypoint CSV in the CLI's format, checked with
// CheckTrajectory. "Before" is the check of the given timing; "after" the check of its retimed
// waypoints, or the time-optimal timing's grid with its bounds (grid_bounds). The result downloads
// as the CSV that `check-trajectory --out` writes, made here from the reply.
import { bodyRegions, call } from './api.js';
import {
  append, clear, clearError, el, guarded, num, numbers, plotly, table, warningList,
} from './dom.js';
import { parsePoints, shapeFields } from './payload.js';

// ---- the CLI's formats ---------------------------------------------------------------------

const DECIMAL = /^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/;

function parseCell(text, where) {
  const value = Number(text);
  if (!DECIMAL.test(text) || !Number.isFinite(value)) throw new Error(`${where}: '${text}' is not a number`);
  return value;
}

const trimCell = (s) => s.replace(/^[ \t\r]+|[ \t\r]+$/g, '');

/**
 * Waypoints from the text of a trajectory CSV (header t,q1,...,qn, optionally ,qd1,...,qdn; blank
 * and '#' lines skipped), as `check-trajectory --trajectory` reads it; errors name the line and
 * column as the CLI's do.
 */
export function parseTrajectoryCsv(text, fileName, dof) {
  const waypoints = [];
  let n = 0;
  let given = false;
  const lines = text.split('\n');
  if (lines.length && lines[lines.length - 1] === '') lines.pop();
  lines.forEach((line, index) => {
    if (!/[^ \t\r]/.test(line) || line[0] === '#') return;
    const where = `${fileName} line ${index + 1}`;
    const cells = line.split(',').map(trimCell);
    if (n === 0) {
      if (cells[0] !== 't') throw new Error(`${where}: the header must start with t (then q1,...,qn)`);
      while (1 + n < cells.length && cells[1 + n] === `q${n + 1}`) ++n;
      if (n === 0) throw new Error(`${where}: the header needs q1,...,qn after t`);
      const rest = cells.length - 1 - n;
      for (let i = 0; rest > 0 && i < n; ++i) {
        const c = 1 + n + i;
        if (rest !== n || cells[c] !== `qd${i + 1}`) {
          throw new Error(`${where}: column ${c + 1} is '${cells[c] ?? ''}'; after t,q1,...,q${n} ` +
            `only qd1,...,qd${n} may follow`);
        }
      }
      given = rest > 0;
      if (dof > 0 && n !== dof) {
        throw new Error(`${where}: the header has q1,...,q${n} but the robot has ${dof} joints`);
      }
      return;
    }
    const columns = 1 + (given ? 2 * n : n);
    if (cells.length !== columns) {
      throw new Error(`${where}: ${cells.length} values, the header has ${columns} columns`);
    }
    const waypoint = {
      tS: parseCell(cells[0], `${where}, column t`),
      jointPositionsRad: cells.slice(1, 1 + n).map((c, i) => parseCell(c, `${where}, column q${i + 1}`)),
    };
    if (given) {
      waypoint.jointVelocitiesRadps =
        cells.slice(1 + n).map((c, i) => parseCell(c, `${where}, column qd${i + 1}`));
    }
    waypoints.push(waypoint);
  });
  if (n === 0) throw new Error(`${fileName}: no header t,q1,...,qn`);
  return waypoints;
}

// A number as the CLI writes it (format_number): the fewest significant digits, in %g style,
// that read back as exactly the value.
function general(v, precision) {
  if (v === 0) return Object.is(v, -0) ? '-0' : '0';
  const exponential = v.toExponential(precision - 1);
  const exponent = Number(exponential.slice(exponential.indexOf('e') + 1));
  const strip = (s) => (s.includes('.') ? s.replace(/\.?0+$/, '') : s);
  if (exponent < -4 || exponent >= precision) {
    const [mantissa] = exponential.split('e');
    const digits = String(Math.abs(exponent)).padStart(2, '0');
    return `${strip(mantissa)}e${exponent < 0 ? '-' : '+'}${digits}`;
  }
  return strip(v.toFixed(precision - 1 - exponent));
}

export function formatNumber(value) {
  const v = Number(value);
  if (Number.isNaN(v)) return 'nan';
  if (!Number.isFinite(v)) return v > 0 ? 'inf' : '-inf';
  for (let precision = 1; precision < 17; ++precision) {
    const shorter = general(v, precision);
    if (Number(shorter) === v) return shorter;
  }
  return general(v, 17);
}

const columns = (prefix, n) => Array.from({ length: n }, (_, i) => `${prefix}${i + 1}`);
const csvLine = (cells) => `${cells.map(formatNumber).join(',')}\n`;

/** The retimed waypoints as `check-trajectory --out` writes them (the input's columns). */
export function retimedCsv(retimed) {
  const n = retimed.waypoints[0].jointPositionsRad.length;
  const given = retimed.waypoints[0].jointVelocitiesRadps.length > 0;
  let text = `${['t', ...columns('q', n), ...(given ? columns('qd', n) : [])].join(',')}\n`;
  for (const w of retimed.waypoints) text += csvLine([w.tS, ...w.jointPositionsRad, ...w.jointVelocitiesRadps]);
  return text;
}

/** The time-optimal samples as `check-trajectory --time-optimal --out` writes them. */
export function timedCsv(timed) {
  const n = timed.samples.length ? timed.samples[0].jointPositionsRad.length : 0;
  let text = `${['t', ...columns('q', n), ...columns('qd', n), ...columns('qdd', n)].join(',')}\n`;
  for (const s of timed.samples) {
    text += csvLine([s.tS, ...s.jointPositionsRad, ...s.jointVelocitiesRadps, ...s.jointAccelerationsRadps2]);
  }
  return text;
}

// ---- the charts ----------------------------------------------------------------------------

const COLOURS = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#8c564b', '#e377c2'];

// Plotly reads a few tags in its labels: a name goes in with its markup characters as entities,
// so that it is shown as the text it is.
const plotText = (s) => String(s).replace(/&/g, '&amp;').replace(/</g, '&lt;').replace(/>/g, '&gt;');

const finite = (v) => (v === undefined || v === null || !Number.isFinite(Number(v)) ? null : Number(v));

// The checked points after the request's own (the tip, its points of interest and the leading
// point) are the links' (LINK:POINT): their link, else null.
const linkOf = (reply, k, own) => (k >= own ? reply.points[k].name.slice(0, reply.points[k].name.indexOf(':')) : null);

// speed / permitted speed (0 where the point does not move).
function ratioOf(speed, permitted) {
  if (permitted === null || !(speed > 0)) return 0;
  return permitted > 0 ? speed / permitted : Infinity;
}

/**
 * One series per point of the request's own, then one per link: at each sample its point with
 * the largest ratio (the first on a tie), so that a whole arm's hundreds of points read as one
 * curve per link.
 */
function grouped(reply, own, t, speedAt, permittedAt) {
  const series = [];
  const links = new Map();  // link -> its points' indices
  reply.points.forEach((p, k) => {
    const link = linkOf(reply, k, own);
    if (link === null) {
      series.push({ name: p.name, regions: p.regions, t, speed: t.map((_, i) => speedAt(i, k)),
        permitted: t.map((_, i) => permittedAt(i, k)) });
    } else {
      if (!links.has(link)) links.set(link, []);
      links.get(link).push(k);
    }
  });
  for (const [link, members] of links) {
    const best = t.map((_, i) => members.reduce((a, k) =>
      (ratioOf(speedAt(i, k), permittedAt(i, k)) > ratioOf(speedAt(i, a), permittedAt(i, a)) ? k : a)));
    series.push({ name: `link ${link}`, regions: reply.points[members[0]].regions, t,
      speed: best.map((k, i) => speedAt(i, k)), permitted: best.map((k, i) => permittedAt(i, k)) });
  }
  return series;
}

/** Speeds of the linear check's samples: one speed and one permitted series per point. */
function sampleSeries(reply, own) {
  return grouped(reply, own, reply.samples.map((s) => s.tS), (i, k) => reply.samples[i].points[k].speedMps,
    (i, k) => finite(reply.samples[i].points[k].permittedMps));
}

/** Speeds along the time-optimal grid: s-dot times the speed at s-dot = 1. */
function gridSeries(reply, own) {
  const grid = reply.timeOptimal.grid;
  return grouped(reply, own, grid.map((g) => g.tS), (i, k) => grid[i].sdot * grid[i].points[k].speedPerSdotMps,
    (i, k) => finite(grid[i].points[k].permittedMps));
}

async function drawSpeeds(chart, title, series) {
  const Plotly = await plotly();
  const traces = series.flatMap((s, k) => [
    { type: 'scatter', mode: 'lines', name: `${plotText(s.name)} speed`, x: s.t, y: s.speed,
      line: { color: COLOURS[k % COLOURS.length], width: 2 } },
    { type: 'scatter', mode: 'lines', name: `${plotText(s.name)} permitted (${plotText(s.regions.join(', '))})`,
      x: s.t, y: s.permitted, connectgaps: false,
      line: { color: COLOURS[k % COLOURS.length], width: 2, dash: 'dash' } },
  ]);
  await Plotly.react(chart, traces, {
    title: { text: plotText(title) },
    xaxis: { title: { text: 't (s)' } }, yaxis: { title: { text: 'speed (m/s)' }, rangemode: 'tozero' },
    margin: { t: 40, l: 60, r: 20, b: 50 }, legend: { orientation: 'h', y: -0.18 },
  }, { displaylogo: false, displayModeBar: false });
}

// ---- the page ------------------------------------------------------------------------------

// A figure for people: 4 significant digits (the exact ones are in the charts and data-value).
const fig = (v) => (Number.isFinite(Number(v)) ? String(Number(Number(v).toPrecision(4))) : String(v));

const bindingWord = (b) => (b === 'BINDING_LIMIT_PRESSURE' ? 'pressure' : 'force');

function limitName(stretch) {
  if (stretch.limit === 'TIME_OPTIMAL_LIMIT_JOINT_VELOCITY') return `joint velocity of ${stretch.joint}`;
  if (stretch.limit === 'TIME_OPTIMAL_LIMIT_JOINT_ACCELERATION') return `joint acceleration of ${stretch.joint}`;
  return `${stretch.point} on ${stretch.region}`;
}

/**
 * Which link limits the speed (a link point named LINK:POINT, after the request's own points):
 * the link, the point, the region, the binding limit and the ratio, as text.
 */
function limitingLink(reply, own, id) {
  const l = reply.limiting;
  const k = l ? reply.points.findIndex((p) => p.name === l.point) : -1;
  if (reply.points.length <= own) return null;  // the robot has no link shapes
  if (k < own) {
    return el('p', { id, 'data-link': '' }, `no link limits the speed: ${l ? l.point : 'nothing moves'}` +
      `${l ? ` does, on ${l.region}` : ''}; ${reply.points.length - own} link points checked`);
  }
  const link = linkOf(reply, k, own);
  const point = l.point.slice(link.length + 1);
  return el('p', { id, 'data-link': link, 'data-point': point, 'data-region': l.region,
    'data-binding': bindingWord(l.binding), 'data-ratio': String(reply.maxRatio) },
  `limiting link ${link}, point ${point}, region ${l.region}, ${bindingWord(l.binding)} limit, ratio ` +
    `${fig(reply.maxRatio)} at t = ${fig(l.tS)} s`);
}

/** What limits the given timing: the ISO/TS 15066 location and the joint velocity one. */
function linearLimits(reply) {
  const l = reply.limiting;
  const j = reply.jointLimiting;
  return el('ul', { id: 'tr-limiting-before' },
    el('li', {}, l ? `limited by ${l.point} on ${l.region} at t = ${fig(l.tS)} s: ${fig(l.speedMps)} m/s against ` +
      `${fig(l.permittedMps)} m/s (${bindingWord(l.binding)} limit); ISO/TS 15066 velocity scaling ${fig(reply.isoScaling)}`
      : 'nothing moves'),
    el('li', {}, `joint velocity scaling ${fig(reply.jointScaling)} (${j ? j.joint : ''}, ` +
      `${fig(j ? j.ratio : 0)} of its limit)`));
}

let downloadUrl = null;  // the last download's object URL, released at the next one

function download(name, text) {
  if (downloadUrl) URL.revokeObjectURL(downloadUrl);
  downloadUrl = URL.createObjectURL(new Blob([text], { type: 'text/csv' }));
  const link = el('a', { href: downloadUrl, download: name });
  document.body.appendChild(link);
  link.click();
  link.remove();
}

/** Acceleration limits per joint, prefilled with the robot's stored ones, and one for all. */
function accelerationFields(robot) {
  const inputs = robot.joints.map((j, i) => el('input', {
    id: `tr-accel-${i + 1}`, type: 'number', step: 'any', min: 0, 'data-joint': j.name,
    value: j.accelerationLimitRadps2 > 0 ? j.accelerationLimitRadps2 : undefined, placeholder: 'none',
  }));
  return {
    elements: inputs.map((input, i) => el('label', {}, `${robot.joints[i].name} `, input)),
    read() {
      const limits = [];
      inputs.forEach((input, i) => {
        if (input.value.trim() === '') return;
        const value = Number(input.value);
        if (!Number.isFinite(value)) throw new Error(`acceleration limit of ${robot.joints[i].name}: '${input.value}' is not a number`);
        limits.push({ joint: robot.joints[i].name, limitRadps2: value });
      });
      return limits;
    },
  };
}

export async function showTrajectory(root) {
  clear(root);
  delete root.dataset.state;
  plotly().catch(() => {});  // the charts' library, compiled while the page waits for its data
  const [{ robots }, regionNames] = await Promise.all([call('ListRobots', {}), bodyRegions()]);
  const robot = el('select', { id: 'tr-robot' }, robots.map((r) => el('option', { value: r.name }, r.name)));
  const file = el('input', { id: 'tr-file', type: 'file', accept: '.csv,text/csv' });
  const resolution = el('input', { id: 'tr-resolution', type: 'number', value: 10, min: 0 });
  const regions = el('select', { id: 'tr-regions', multiple: true, size: 4 },
    regionNames.map((r) => el('option', { value: r, selected: r === 'chest' }, r)));
  const contact = el('select', { id: 'tr-contact' },
    el('option', { value: 'CONTACT_TYPE_TRANSIENT' }, 'transient'),
    el('option', { value: 'CONTACT_TYPE_QUASI_STATIC' }, 'quasi-static'));
  const mass = el('input', { id: 'tr-mass', type: 'number', step: 'any', placeholder: 'none' });
  const com = el('input', { id: 'tr-com', value: '0,0,0' });
  const inertia = el('input', { id: 'tr-inertia', value: '0,0,0,0,0,0', size: 24 });
  const shape = shapeFields('tr');
  const pois = el('textarea', { id: 'tr-points', rows: 2, placeholder: 'name x y z [location area_cm2]' });
  const timing = el('select', { id: 'tr-timing' },
    el('option', { value: 'retime' }, 'retime segments'),
    el('option', { value: 'optimal' }, 'time-optimal'));
  const grid = el('input', { id: 'tr-grid', type: 'number', value: 1000, min: 2 });
  const period = el('input', { id: 'tr-period', type: 'number', value: 0.001, step: 'any', min: 0 });
  const accelAll = el('input', { id: 'tr-accel-all', type: 'number', step: 'any', min: 0, placeholder: 'none' });
  const accelBox = el('span', { id: 'tr-accel-joints' });
  const optimalBox = el('fieldset', { id: 'tr-optimal', hidden: true }, el('legend', {}, 'Time-optimal timing'),
    el('label', {}, 'grid intervals ', grid), el('label', {}, 'output period (s) ', period),
    el('div', {}, 'acceleration limits (rad/s^2 or m/s^2; empty: none): ', accelBox),
    el('label', {}, 'every joint without its own ', accelAll));
  const out = el('div', { id: 'tr-out' });
  let accel = null;
  const pickRobot = () => {
    accel = accelerationFields(robots.find((r) => r.name === robot.value));
    append(clear(accelBox), accel.elements);
  };
  robot.addEventListener('change', pickRobot);
  timing.addEventListener('change', () => { optimalBox.hidden = timing.value !== 'optimal'; });
  if (robots.length) pickRobot();
  const form = el('form', { id: 'trajectory' }, el('h2', {}, 'Check a trajectory'),
    el('label', {}, 'Robot ', robot),
    el('label', {}, 'Trajectory CSV (t,q1..qn[,qd1..qdn]) ', file),
    el('label', {}, 'samples between waypoints ', resolution),
    el('label', {}, 'Body regions ', regions), el('label', {}, 'Contact ', contact),
    el('fieldset', {}, el('legend', {}, 'Payload (optional, tip axes)'), el('label', {}, 'mass (kg) ', mass),
      el('label', {}, 'centre of mass (m) ', com),
      el('label', {}, 'inertia ixx,iyy,izz,ixy,ixz,iyz (kg m^2) ', inertia), ...shape.elements),
    el('label', {}, 'points of interest, one "name x y z [location area_cm2]" a line ', pois),
    el('label', {}, 'Timing ', timing), optimalBox,
    el('button', { type: 'submit', id: 'tr-run' }, 'Check'), out);
  append(root, form);

  form.addEventListener('submit', async (event) => {
    event.preventDefault();
    clear(out);
    clearError();
    root.dataset.state = 'running';
    await guarded(async () => {
      const chosen = robots.find((r) => r.name === robot.value);
      if (!file.files[0]) throw new Error('trajectory CSV: no file chosen');
      const waypoints = parseTrajectoryCsv(await file.files[0].text(), file.files[0].name, chosen.dof);
      const base = {
        robot: robot.value, regions: [...regions.selectedOptions].map((o) => o.value),
        contact: contact.value, points: parsePoints(pois.value).map((point) => ({ point })),
      };
      if (mass.value !== '') {
        const c = numbers(com.value, 3, 'centre of mass');
        const i = numbers(inertia.value, 6, 'inertia');
        base.payload = { massKg: Number(mass.value), comM: { x: c[0], y: c[1], z: c[2] },
          inertiaKgm2: { ixx: i[0], iyy: i[1], izz: i[2], ixy: i[3], ixz: i[4], iyz: i[5] }, ...shape.read() };
      }
      const own = 1 + base.points.length + (base.payload && base.payload.shape ? 1 : 0);
      const linear = { ...base, resolution: Number(resolution.value), detail: 'TRAJECTORY_DETAIL_EVERY_SAMPLE' };
      const before = await call('CheckTrajectory', { ...linear, waypoints });
      const beforeS = waypoints[waypoints.length - 1].tS - waypoints[0].tS;
      let after;
      let afterS;
      let csv;
      let limits;
      if (timing.value === 'optimal') {
        const request = { ...base, waypoints, timing: 'TRAJECTORY_TIMING_TIME_OPTIMAL',
          gridPoints: Number(grid.value), outputPeriodS: Number(period.value), gridBounds: true,
          accelerationLimits: accel.read() };
        if (accelAll.value !== '') request.accelerationLimitAllRadps2 = Number(accelAll.value);
        const reply = await call('CheckTrajectory', request);
        const t = reply.timeOptimal;
        after = { reply, series: gridSeries(reply, own), title: 'After: the time-optimal timing (grid points)' };
        afterS = t.durationS;
        csv = { name: 'time-optimal.csv', text: timedCsv(t) };
        limits = el('div', {},
          el('p', { id: 'tr-verified' }, `${t.grid.length - 1} grid intervals, ${t.passes} solves` +
            `${t.converged ? '' : ', NOT within every limit'}; verified at 8x the grid: ISO/TS 15066 ratio ` +
            `${t.verifiedMaxRatio}, joint velocity ratio ${t.verifiedJointVelocityRatio}, joint acceleration ` +
            `ratio ${t.verifiedJointAccelerationRatio}`),
          table(['t begin (s)', 't end (s)', 's begin (s)', 's end (s)', 'limited by'],
            t.limiting.map((l) => [num(l.tBeginS), num(l.tEndS), num(l.sBegin), num(l.sEnd), limitName(l)]),
            { id: 'tr-limiting-after' }));
      } else {
        const retimed = before.retimed;
        if (!retimed) {
          throw new Error('no retimed trajectory: a point moves against a region that permits no contact, ' +
            'which no retiming helps');
        }
        const reply = await call('CheckTrajectory', { ...linear, waypoints: retimed.waypoints });
        after = { reply, series: sampleSeries(reply, own), title: 'After: the retimed waypoints, checked' };
        afterS = retimed.waypoints[retimed.waypoints.length - 1].tS - retimed.waypoints[0].tS;
        csv = { name: 'retimed.csv', text: retimedCsv(retimed) };
        limits = el('div', {},
          el('p', { id: 'tr-verified' }, `retimed: ${fig(retimed.addedTimeS)} s added, largest ratio ${retimed.maxRatio}` +
            `${retimed.converged ? '' : ' (NOT within every limit)'}; re-checked between samples: ISO/TS 15066 ` +
            `ratio ${retimed.verifiedMaxRatio}, joint velocity ratio ${retimed.verifiedJointVelocityRatio}` +
            `${retimed.holdsBetweenSamples ? '' : ' (NOT within every limit between samples)'}`),
          el('div', { id: 'tr-limiting-after' }, linearLimits(reply)),
          limitingLink(reply, own, 'tr-link-after'));
      }
      const beforeChart = el('div', { id: 'tr-chart-before', class: 'chart' });
      const afterChart = el('div', { id: 'tr-chart-after', class: 'chart' });
      const save = el('button', { type: 'button', id: 'tr-download' }, `Download ${csv.name}`);
      save.addEventListener('click', () => download(csv.name, csv.text));
      append(out,
        el('p', { id: 'tr-points-checked' }, 'checked points: ',
          before.points.map((p) => `${p.name} (${p.regions.join(', ')})`).join('; ')),
        el('p', {}, 'duration before ', el('span', { id: 'tr-duration-before', 'data-value': String(beforeS) },
          `${Number(beforeS.toPrecision(6))} s`), ', after ',
        el('span', { id: 'tr-duration-after', 'data-value': String(afterS) }, `${Number(afterS.toPrecision(6))} s`)),
        el('div', { class: 'row' },
          el('div', { class: 'panel' }, el('h3', {}, 'Before: the given timing'), linearLimits(before),
            limitingLink(before, own, 'tr-link-before'),
            warningList(before.warnings, { id: 'tr-warnings-before' })),
          el('div', { class: 'panel' }, el('h3', {}, 'After'), limits,
            warningList(after.reply.warnings, { id: 'tr-warnings-after' }))),
        el('div', { class: 'row' }, beforeChart, afterChart), save);
      await drawSpeeds(beforeChart, 'Before: the given timing (checked samples)', sampleSeries(before, own));
      await drawSpeeds(afterChart, after.title, after.series);
      root.dataset.state = 'done';
    });
    if (root.dataset.state !== 'done') root.dataset.state = 'failed';
  });
}
