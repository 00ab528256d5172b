// The payload's description as the API takes it (proto3 JSON), shared by the query page and the
// map view's what-if: points of interest with their contacts, the shape and the leading point's
// contact (docs/api.md, "Contacts and payload shapes").
import { el, numbers } from './dom.js';

/** Points of interest, one "name x y z [location area_cm2]" a line. */
export function parsePoints(text) {
  return text.split('\n').map((l) => l.trim()).filter((l) => l).map((line) => {
    const [name, ...rest] = line.split(/\s+/);
    const [x, y, z] = numbers(rest.slice(0, 3).join(','), 3, `point '${name}'`);
    const point = { name, positionM: { x, y, z } };
    if (rest.length > 3) point.contact = contact(rest.slice(3).join(' '), `point '${name}' contact`);
    return point;
  });
}

/** "location area_cm2", e.g. "sternum 0.5". */
function contact(text, what) {
  const [location, area, ...extra] = text.trim().split(/\s+/);
  const areaCm2 = Number(area);
  if (!location || !Number.isFinite(areaCm2) || extra.length) {
    throw new Error(`${what}: '${text}' must be a body location and an area in cm^2, e.g. 'sternum 0.5'`);
  }
  return { location, areaCm2 };
}

const SHAPES = {
  none: { hint: '' },
  box: { hint: 'cx,cy,cz,hx,hy,hz[,roll,pitch,yaw]', read: (v) => {
    if (v.length !== 6 && v.length !== 9) throw new Error('box: 6 or 9 numbers');
    return { box: { centreM: xyz(v, 0), halfExtentsM: xyz(v, 3), rpyRad: v.length === 9 ? xyz(v, 6) : xyz([0, 0, 0], 0) } };
  } },
  cylinder: { hint: 'cx,cy,cz,ax,ay,az,radius,half_length', read: (v) => {
    if (v.length !== 8) throw new Error('cylinder: 8 numbers');
    return { cylinder: { centreM: xyz(v, 0), axis: xyz(v, 3), radiusM: v[6], halfLengthM: v[7] } };
  } },
  sphere: { hint: 'cx,cy,cz,radius', read: (v) => {
    if (v.length !== 4) throw new Error('sphere: 4 numbers');
    return { sphere: { centreM: xyz(v, 0), radiusM: v[3] } };
  } },
  hull: { hint: 'x1,y1,z1,x2,y2,z2,...', read: (v) => {
    if (!v.length || v.length % 3) throw new Error('hull: x,y,z triples');
    return { hull: { pointsM: Array.from({ length: v.length / 3 }, (_, k) => xyz(v, 3 * k)) } };
  } },
};

function xyz(v, at) {
  return { x: v[at], y: v[at + 1], z: v[at + 2] };
}

/** The shape and leading-contact inputs; read() gives { shape, leadingContact } or {}. */
export function shapeFields(prefix) {
  const kind = el('select', { id: `${prefix}-shape` },
    Object.keys(SHAPES).map((k) => el('option', { value: k }, k)));
  const values = el('input', { id: `${prefix}-shape-values`, size: 30 });
  const leading = el('input', { id: `${prefix}-leading-contact`, placeholder: 'e.g. sternum 0.5' });
  const hint = () => { values.placeholder = SHAPES[kind.value].hint; };
  kind.addEventListener('change', hint);
  hint();
  return {
    elements: [el('label', {}, 'shape ', kind), el('label', {}, 'sizes (m, tip axes) ', values),
      el('label', {}, 'leading point contact ', leading)],
    read() {
      const out = {};
      if (kind.value !== 'none') {
        const v = values.value.split(',').map((s) => Number(s.trim()));
        if (v.some((x) => !Number.isFinite(x))) throw new Error(`shape: '${values.value}' is not a list of numbers`);
        out.shape = SHAPES[kind.value].read(v);
      }
      if (leading.value.trim()) out.leadingContact = contact(leading.value, 'leading point contact');
      return out;
    },
  };
}

/** "force" or "pressure" from a BindingLimit. */
export function bindingName(binding) {
  return binding === 'BINDING_LIMIT_PRESSURE' ? 'pressure' : 'force';
}
