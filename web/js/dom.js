// Building the page from data: every string goes in as text (textContent, text nodes), never as
// markup, so names from a URDF and messages from the server cannot add elements or scripts.

/** An element with attributes (set as attributes or, for on*, as listeners) and children. */
export function el(tag, attributes = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attributes)) {
    if (value === undefined || value === null || value === false) continue;
    if (key.startsWith('on') && typeof value === 'function') {
      node.addEventListener(key.slice(2), value);
    } else if (key === 'text') {
      node.textContent = String(value);
    } else {
      node.setAttribute(key, value === true ? '' : String(value));
    }
  }
  append(node, ...children);
  return node;
}

/** Appends children: nodes as they are, anything else as a text node. */
export function append(node, ...children) {
  for (const child of children.flat()) {
    if (child === undefined || child === null || child === false) continue;
    node.appendChild(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return node;
}

export function clear(node) {
  while (node.firstChild) node.removeChild(node.firstChild);
  return node;
}

/** Comma-separated numbers; `count` of them when given. Throws naming `what` and the text. */
export function numbers(text, count, what) {
  const v = text.split(',').map((s) => s.trim()).filter((s) => s.length).map(Number);
  if (v.some((x) => !Number.isFinite(x)) || (count !== undefined && v.length !== count)) {
    throw new Error(`${what}: '${text}' must be ${count ?? 'a list of'} numbers separated by commas`);
  }
  return v;
}

/** A number for people (4 significant digits), the full value in data-value. */
export function num(value, digits = 4) {
  const v = Number(value);
  const shown = Number.isFinite(v) ? Number(v.toPrecision(digits)).toString() : String(value);
  return el('td', { class: 'num', 'data-value': String(value) }, shown);
}

/** "1 map", "2 maps": a count with its noun, singular or plural. */
export function count(n, singular, plural = `${singular}s`) {
  return `${n} ${Number(n) === 1 ? singular : plural}`;
}

/**
 * What the loader says about a model (`Robot.warnings`, a reply's warnings), as a list. Where
 * inertias are flagged as physically impossible, one note beside them says why that is expected
 * of published identified parameters and that they are used as given.
 */
export function warningList(warnings, attributes = {}) {
  if (!warnings.length) return null;
  const inertia = warnings.some((w) => w.includes('physically impossible'));
  return el('div', { class: 'warnings', ...attributes },
    el('p', { class: 'note' }, warnings.length === 1 ? 'Warning:' : 'Warnings:'),
    el('ul', {}, warnings.map((w) => el('li', {}, w))),
    inertia ? el('p', { class: 'note inertia-note' }, INERTIA_NOTE) : null);
}

/** Shown once beside inertia warnings (the same words as `safetymap local inspect` and the README). */
export const INERTIA_NOTE =
  'About the inertia warnings: these parameters are kept and used exactly as given. Inertial ' +
  'parameters identified from measured joint torques often break the triangle inequality, and ' +
  'the published PUMA 560 set shipped with the service (Corke and Armstrong-Helouvry, ICRA 1994, ' +
  'through the Robotics Toolbox model mdl_puma560) does so for two links, so these warnings are ' +
  'expected for it. Register with --strict to refuse such a model.';

/** A table from a header row and rows of cells (nodes or text). */
export function table(headers, rows, attributes = {}) {
  return el('table', attributes,
    el('thead', {}, el('tr', {}, headers.map((h) => el('th', {}, h)))),
    el('tbody', {}, rows.map((cells) => el('tr', {}, cells.map((c) =>
      c instanceof Node && c.tagName === 'TD' ? c : el('td', {}, c))))));
}

const errorBox = () => document.getElementById('error');

/** Shows an error visibly (its text as text). */
export function showError(error) {
  const box = errorBox();
  const status = error && error.status ? `${error.status} (HTTP ${error.code}): ` : '';
  box.textContent = status + (error && error.message ? error.message : String(error));
  box.hidden = false;
}

export function clearError() {
  const box = errorBox();
  box.textContent = '';
  box.hidden = true;
}

/** Runs an action, showing any error visibly; returns its value or undefined. */
export async function guarded(action) {
  try {
    return await action();
  } catch (error) {
    showError(error instanceof Error ? error : new Error(String(error)));
    return undefined;
  }
}

let plotlyLoading = null;

/**
 * The chart library, loaded when a view first needs it (served by safetymapd from the build
 * tree), so that the page's first calls run while the browser compiles it.
 */
export function plotly() {
  if (!plotlyLoading) {
    plotlyLoading = new Promise((resolve, reject) => {
      const script = document.createElement('script');
      script.src = '/vendor/plotly.min.js';
      script.addEventListener('load', () => resolve(window.Plotly));
      script.addEventListener('error', () => reject(new Error(
        'the chart library /vendor/plotly.min.js did not load (run scripts/install-deps.sh)')));
      document.head.appendChild(script);
    });
  }
  return plotlyLoading;
}
