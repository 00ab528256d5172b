// The JSON API (POST /v1/<Method>, proto3 JSON; docs/api.md). The bearer token, when the server
// asks for one (401), is kept in this tab's session storage only: no cookies are used.
import { clearError } from './dom.js';

const TOKEN_KEY = 'safetymap.token';

export class ApiError extends Error {
  constructor(body) {
    super(body.message);
    this.code = body.code;
    this.status = body.status;
  }
}

/** Bytes of JSON received per method since the page loaded (docs/api.md, "Bytes per view"). */
export const received = { total: 0, byMethod: {} };

function headers() {
  const h = { 'Content-Type': 'application/json' };
  const token = sessionStorage.getItem(TOKEN_KEY);
  if (token) h.Authorization = `Bearer ${token}`;
  return h;
}

function errorOf(text, httpStatus) {
  try {
    const body = JSON.parse(text);
    if (body && typeof body.message === 'string') return body;
  } catch (_) { /* not JSON: a proxy or the network */ }
  return { code: httpStatus, status: 'UNKNOWN', message: text || `HTTP ${httpStatus}` };
}

// Shows the token form with the server's reason; resolves once a token is given.
function askForToken(reason) {
  const form = document.getElementById('token-form');
  const input = document.getElementById('token-input');
  document.getElementById('token-reason').textContent =
    `The server needs a token: ${reason}`;
  form.hidden = false;
  input.value = '';
  input.focus();
  return new Promise((resolve) => {
    form.addEventListener('submit', (event) => {
      event.preventDefault();
      sessionStorage.setItem(TOKEN_KEY, input.value.trim());
      form.hidden = true;
      clearError();
      resolve();
    }, { once: true });
  });
}

function count(method, bytes) {
  received.total += bytes;
  received.byMethod[method] = (received.byMethod[method] || 0) + bytes;
}

async function post(method, request, signal) {
  for (;;) {
    const response = await fetch(`/v1/${method}`, {
      method: 'POST', headers: headers(), body: JSON.stringify(request), signal,
      credentials: 'omit', cache: 'no-store',
    });
    if (response.status !== 401) return response;
    const body = errorOf(await response.text(), 401);
    await askForToken(body.message);
  }
}

/** One unary call; throws ApiError with the server's code, status and message. */
export async function call(method, request = {}, { signal } = {}) {
  const response = await post(method, request, signal);
  const text = await response.text();
  count(method, text.length);
  if (!response.ok) throw new ApiError(errorOf(text, response.status));
  return JSON.parse(text);
}

let regionsAsked = null;

/** The ISO/TS 15066 body region names the server takes (ListBodyRegions), asked once a page. */
export function bodyRegions() {
  if (!regionsAsked) {
    regionsAsked = call('ListBodyRegions', {}).then((reply) => reply.regions.map((r) => r.name));
    regionsAsked.catch(() => { regionsAsked = null; });  // a failure is asked again next time
  }
  return regionsAsked;
}

/**
 * BuildMap over Server-Sent Events: onProgress(progress) per event, resolves with the result.
 * Aborting `signal` closes the stream, which cancels the build on the server.
 */
export async function buildMap(request, onProgress, signal) {
  const response = await post('BuildMap', request, signal);
  if (!response.ok) throw new ApiError(errorOf(await response.text(), response.status));
  const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = '';
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buffer += value;
    count('BuildMap', value.length);
    let end;
    while ((end = buffer.indexOf('\n\n')) >= 0) {
      const block = buffer.slice(0, end);
      buffer = buffer.slice(end + 2);
      let name = '';
      let data = '';
      for (const line of block.split('\n')) {
        if (line.startsWith('event: ')) name = line.slice(7);
        if (line.startsWith('data: ')) data += line.slice(6);
      }
      if (name === 'progress') onProgress(JSON.parse(data).progress);
      if (name === 'result') return JSON.parse(data).result;
      if (name === 'error') throw new ApiError(JSON.parse(data));
    }
  }
  throw new ApiError({ code: 0, status: 'UNAVAILABLE', message: 'the build stream ended early' });
}
