// The dashboard: robots, maps (list, build with live progress, cancel), the map view and the
// query form, each a view chosen by the URL's fragment (#/robots, #/maps, #/map/ID, #/query,
// #/trajectory).
import { bodyRegions, buildMap, call } from './api.js';
import {
  append, clear, clearError, count, el, guarded, num, numbers, showError, table,
  warningList,
} from './dom.js';
import { bindingName, parsePoints, shapeFields } from './payload.js';
import { showMap } from './mapview.js';
import { showTrajectory } from './trajectory.js';

const view = () => document.getElementById('view');

function fmtLimit(v) {
  return v === 'Infinity' || v === '-Infinity' || !Number.isFinite(Number(v)) ? String(v) : num(v);
}

// ---- robots ------------------------------------------------------------------------------

async function showRobots() {
  const root = clear(view());
  append(root, el('h2', {}, 'Robots'));
  const list = await call('ListRobots', {});
  for (const robot of list.robots) {
    const joints = robot.joints.map((j) => [
      j.name, j.prismatic ? 'prismatic' : j.continuous ? 'continuous' : 'revolute',
      fmtLimit(j.lowerLimitRad), fmtLimit(j.upperLimitRad), num(j.velocityLimitRadps),
      num(j.armatureKgm2),
    ]);
    append(root, el('section', { class: 'robot', 'data-robot': robot.name },
      el('h3', {}, robot.name),
      el('p', {}, `id ${robot.id}, ${count(robot.dof, 'degree of freedom', 'degrees of freedom')}, base `,
        el('code', { class: 'base' }, robot.baseLink), ', tip ',
        el('code', { class: 'tip' }, robot.tipLink), `, ${count(robot.mapCount, 'stored map')}`),
      warningList(robot.warnings),
      table(['joint', 'type', 'lower limit (rad or m)', 'upper limit (rad or m)', 'velocity limit (rad/s or m/s)',
        'armature (kg m^2 or kg)'], joints,
        { class: 'joints' })));
  }
  append(root, registerForm());
}

function registerForm() {
  const name = el('input', { id: 'reg-name', required: true });
  const base = el('input', { id: 'reg-base', placeholder: 'URDF root' });
  const tip = el('input', { id: 'reg-tip', placeholder: 'single leaf' });
  const urdf = el('textarea', { id: 'reg-urdf', required: true, placeholder: '<robot name="...">' });
  const file = el('input', { type: 'file', accept: '.urdf,.xml' });
  file.addEventListener('change', async () => {
    if (file.files[0]) urdf.value = await file.files[0].text();
  });
  const result = el('p', { id: 'reg-result' });
  const form = el('form', { id: 'register' },
    el('h3', {}, 'Register a URDF (admin role)'),
    el('label', {}, 'Name ', name), el('label', {}, 'Base link ', base),
    el('label', {}, 'Tip link ', tip), el('label', {}, 'File ', file), urdf,
    el('button', { type: 'submit' }, 'Register'), result);
  form.addEventListener('submit', async (event) => {
    event.preventDefault();
    result.textContent = '';
    const reply = await guarded(() => call('RegisterRobot', {
      name: name.value, urdf: urdf.value, baseLink: base.value, tipLink: tip.value,
    }));
    if (reply) {
      result.textContent = `Registered ${reply.robot.name} (id ${reply.robot.id}).`;
      await guarded(showRobots);
    }
  });
  return form;
}

// ---- maps --------------------------------------------------------------------------------

async function showMaps() {
  const root = clear(view());
  const [maps, robots] = await Promise.all([call('ListMaps', {}), call('ListRobots', {})]);
  const names = Object.fromEntries(robots.robots.map((r) => [r.id, r.name]));
  append(root, el('h2', {}, 'Maps'),
    table(['map', 'robot', 'samples', 'cuboids', 'cuboid side (m)', 'seed', 'created'],
      maps.maps.map((m) => [
        el('a', { href: `#/map/${m.mapId}` }, `map ${m.mapId}`), names[m.robotId] ?? m.robotId,
        num(m.sampleCount), num(m.cuboidCount), num(m.params.cuboidSideM), String(m.params.seed),
        new Date(Number(m.createdUnixMs)).toISOString(),
      ]), { id: 'maps' }),
    buildForm(robots.robots));
}

function buildForm(robots) {
  const robot = el('select', { id: 'build-robot' },
    robots.map((r) => el('option', { value: r.name }, r.name)));
  const samples = el('input', { id: 'build-samples', type: 'number', value: 10000, min: 1 });
  const seed = el('input', { id: 'build-seed', type: 'number', value: 1, min: 0 });
  const side = el('input', { id: 'build-side', type: 'number', value: 0.25, step: 0.01, min: 0.01 });
  const bar = el('progress', { id: 'build-progress', max: 1, value: 0 });
  const status = el('span', { id: 'build-status' });
  const cancel = el('button', { type: 'button', id: 'build-cancel', disabled: true }, 'Cancel');
  const start = el('button', { type: 'submit', id: 'build-start' }, 'Build');
  const form = el('form', { id: 'build' }, el('h3', {}, 'Build a map (admin role)'),
    el('label', {}, 'Robot ', robot), el('label', {}, 'Samples ', samples),
    el('label', {}, 'Seed ', seed), el('label', {}, 'Cuboid side (m) ', side),
    start, cancel, el('div', {}, bar, ' ', status));
  let controller = null;
  cancel.addEventListener('click', () => controller && controller.abort());
  form.addEventListener('submit', async (event) => {
    event.preventDefault();
    clearError();
    controller = new AbortController();
    start.disabled = true;
    cancel.disabled = false;
    status.textContent = 'starting';
    status.dataset.events = '0';
    delete status.dataset.fraction;
    try {
      const result = await buildMap({
        robot: robot.value,
        params: { samples: String(samples.value), seed: String(seed.value), cuboidSideM: Number(side.value) },
      }, (p) => {
        bar.value = p.fraction;
        const phase = p.phase === 'BUILD_PHASE_REFINING' ? 'refining' : 'sampling';
        status.textContent = `${phase} ${(100 * p.fraction).toFixed(0)} % (${p.elapsedS.toFixed(1)} s)`;
        status.dataset.fraction = String(p.fraction);
        status.dataset.events = String(Number(status.dataset.events || 0) + 1);
      }, controller.signal);
      bar.value = 1;
      status.textContent = '';
      append(status, result.fromCache ? 'stored already: ' : 'built: ',
        el('a', { href: `#/map/${result.map.mapId}`, id: 'build-result' }, `map ${result.map.mapId}`));
    } catch (error) {
      if (error.name === 'AbortError') {
        status.textContent = 'cancelled (nothing stored)';
      } else {
        status.textContent = 'failed';
        showError(error);
      }
    } finally {
      start.disabled = false;
      cancel.disabled = true;
    }
  });
  return form;
}

// ---- query -------------------------------------------------------------------------------

async function showQuery() {
  const root = clear(view());
  const [robots, regions] = await Promise.all([call('ListRobots', {}), bodyRegions()]);
  const robot = el('select', { id: 'q-robot' }, robots.robots.map((r) => el('option', { value: r.name }, r.name)));
  const q = el('input', { id: 'q-q', size: 40, value: '0.3,0.8,-1.2,0.4,0.9,0.2' });
  const u = el('input', { id: 'q-u', value: '1,0,0' });
  const qd = el('input', { id: 'q-qd', size: 40, placeholder: 'none' });
  const mass = el('input', { id: 'q-mass', type: 'number', step: 'any', placeholder: 'none' });
  const com = el('input', { id: 'q-com', value: '0,0,0' });
  const inertia = el('input', { id: 'q-inertia', value: '0,0,0,0,0,0', size: 24 });
  const pois = el('textarea', { id: 'q-points', rows: 2, placeholder: 'name x y z [location area_cm2]' });
  const shape = shapeFields('q');
  const region = el('select', { id: 'q-region' }, regions.map((r) => el('option', { value: r }, r)));
  const contact = el('select', { id: 'q-contact' },
    el('option', { value: 'CONTACT_TYPE_TRANSIENT' }, 'transient'),
    el('option', { value: 'CONTACT_TYPE_QUASI_STATIC' }, 'quasi-static'));
  region.value = 'hand_fingers';
  const out = el('div', { id: 'q-out' });
  const form = el('form', { id: 'query' }, el('h2', {}, 'Query a configuration'),
    el('label', {}, 'Robot ', robot), el('label', {}, 'q (rad) ', q), el('label', {}, 'u ', u),
    el('label', {}, 'qd (rad/s; optional: every link point along its own motion) ', qd),
    el('fieldset', {}, el('legend', {}, 'Payload (optional)'), el('label', {}, 'mass (kg) ', mass),
      el('label', {}, 'centre of mass (m) ', com),
      el('label', {}, 'inertia ixx,iyy,izz,ixy,ixz,iyz ', inertia), ...shape.elements),
    el('label', {}, 'points of interest, one "name x y z [location area_cm2]" a line ', pois),
    el('label', {}, 'Body region ', region), el('label', {}, 'Contact ', contact),
    el('button', { type: 'submit' }, 'Query'), out);
  append(root, form);
  form.addEventListener('submit', async (event) => {
    event.preventDefault();
    clear(out);
    clearError();
    await guarded(async () => {
      const [x, y, z] = numbers(u.value, 3, 'u');
      const request = {
        robot: robot.value, configurations: [{ jointPositionsRad: numbers(q.value, undefined, 'q') }],
        direction: { x, y, z }, regions: [region.value], contact: contact.value,
      };
      if (mass.value !== '') {
        const c = numbers(com.value, 3, 'centre of mass');
        const i = numbers(inertia.value, 6, 'inertia');
        request.payload = {
          massKg: Number(mass.value), comM: { x: c[0], y: c[1], z: c[2] },
          inertiaKgm2: { ixx: i[0], iyy: i[1], izz: i[2], ixy: i[3], ixz: i[4], iyz: i[5] },
          ...shape.read(),
        };
      }
      request.points = parsePoints(pois.value);
      if (qd.value.trim() !== '') request.jointVelocitiesRadps = numbers(qd.value, undefined, 'qd');
      const reply = await call('QueryPoint', request);
      append(out, queryResult(reply));
    });
  });
}

function queryResult(reply) {
  const result = reply.results[0];
  const tip = result.tip;
  const modes = ['omegaZero', 'omegaFree', 'omegaAxis', 'pseudoInverse', 'worstCaseComponent', 'leverArm'];
  const points = [tip, ...result.points, ...(result.leading ? [result.leading] : [])];
  return el('div', {},
    el('p', {}, 'Reflected mass at the tip (kg): ',
      el('span', { id: 'q-mass-out', 'data-value': String(tip.reflectedMass.massKg) },
        String(tip.reflectedMass.massKg))),
    table(['velocity mode', 'status', 'velocity (m/s)', 'saturated joints'],
      modes.filter((m) => tip.maxVelocity[m]).map((m) => [m, tip.maxVelocity[m].status,
        el('td', { class: 'num', 'data-mode': m, 'data-value': String(tip.maxVelocity[m].velocityMps) },
          String(tip.maxVelocity[m].velocityMps)),
        tip.maxVelocity[m].saturatedJoints.join(', ')]), { id: 'q-velocities' }),
    result.leading ? el('p', { id: 'q-leading' }, 'Leading point of the payload (m, tip axes): ',
      ['x', 'y', 'z'].map((k) => String(result.leading.positionM[k])).join(', '),
      '; reflected mass (kg): ', String(result.leading.reflectedMass.massKg)) : null,
    table(['point', 'region', 'permitted', 'safe velocity (m/s)', 'binding limit', 'allowed (m/s)', 'robot faster'],
      points.flatMap((p) => p.safeVelocity.map((s) => [p.name, s.region, String(s.permitted),
        el('td', { class: 'num', 'data-point': p.name, 'data-region': s.region, 'data-value': String(s.vMaxMps) },
          String(s.vMaxMps)),
        `${bindingName(s.binding)} (${s.forceLimitN} N)`,
        el('td', { class: 'num', 'data-value': String(s.allowedVelocityMps) }, String(s.allowedVelocityMps)),
        s.robotFaster ? el('td', { class: 'faster' }, 'yes') : 'no'])), { id: 'q-safe' }),
    result.links && result.links.length ? linkResult(result) : null,
    warningList(reply.warnings));
}

/**
 * Which link limits the speed at this state (QueryPoint with joint velocities): the limiting
 * point's link, point, region, binding limit and ratio, and each link's point with the largest
 * ratio. Every name goes in as text.
 */
function linkResult(result) {
  const l = result.limiting;
  const worst = new Map();  // link -> its point with the largest ratio (the first on a tie)
  for (const p of result.links) {
    const old = worst.get(p.link);
    if (!old || Number(p.ratio ?? 0) > Number(old.ratio ?? 0)) worst.set(p.link, p);
  }
  const limiting = l && l.link ? el('p', { id: 'q-limiting', 'data-link': l.link, 'data-point': l.point,
    'data-region': l.region, 'data-binding': bindingName(l.binding), 'data-ratio': String(l.ratio ?? 0) },
    `limited by link ${l.link}, point ${l.point}: ${num(l.speedMps).textContent} m/s against ` +
    `${num(l.permittedMps).textContent} m/s on ${l.region} (${bindingName(l.binding)} limit), ratio ` +
    `${num(l.ratio ?? 0).textContent}`)
    : el('p', { id: 'q-limiting' }, 'no link point moves');
  return el('div', { id: 'q-links' }, el('h3', {}, 'The whole arm: each link\'s point with the largest ratio'),
    limiting,
    table(['link', 'point', 'speed (m/s)', 'permitted (m/s)', 'region', 'binding limit', 'ratio'],
      [...worst.values()].map((p) => [p.link, p.point, num(p.speedMps),
        p.permittedMps === undefined ? 'not moving' : num(p.permittedMps), p.region,
        p.permittedMps === undefined ? '' : bindingName(p.binding),
        el('td', { class: l && p.link === l.link ? 'num faster' : 'num', 'data-link': p.link,
          'data-value': String(p.ratio ?? 0) }, num(p.ratio ?? 0).textContent)]),
    { id: 'q-link-table' }));
}

// ---- routing -----------------------------------------------------------------------------

async function route() {
  clearError();
  const hash = location.hash || '#/robots';
  const map = hash.match(/^#\/map\/(\d+)$/);
  document.body.dataset.ready = 'false';
  if (map) await guarded(() => showMap(view(), map[1]));
  else if (hash === '#/maps') await guarded(showMaps);
  else if (hash === '#/query') await guarded(showQuery);
  else if (hash === '#/trajectory') await guarded(() => showTrajectory(view()));
  else await guarded(showRobots);
  document.body.dataset.ready = 'true';
}

window.addEventListener('hashchange', route);
route();
