// Time to an interactive map view in headless Debian Chromium (the dashboard's own
// data-interactive-ms, Performance API) for the maps of an SQLite file, with a fresh safetymapd
// per run, RUNS times. Logs with the machine's load, and where the time went: the page's own
// phases (#view's data-*-ms) and when each script and the view's reply had arrived (Resource
// Timing). Asserts nothing (docs/api.md and docs/dashboard.md quote it).
//   node scripts/measure-map-views-browser.mjs BUILD_DIR DB MAP_ID[,MAP_ID...] [RUNS] [WEB_DIR,...]
// With WEB_DIRs (say web/ and another version's web/), each run measures the pages of each in
// turn (safetymapd --http-root), so that two versions are compared under the same load.
import { spawn } from 'node:child_process';
import { readFileSync } from 'node:fs';
import path from 'node:path';

const [buildDir, db, ids, runsText, webDirsText] = process.argv.slice(2);
if (!buildDir || !db || !ids) {
  console.error('usage: measure-map-views-browser.mjs BUILD_DIR DB MAP_ID[,MAP_ID...] [RUNS] [WEB_DIR,...]');
  process.exit(2);
}
const runs = Number(runsText ?? 3);
const webDirs = webDirsText ? webDirsText.split(',').map((d) => path.resolve(d)) : [null];
const { chromium } = await import(path.join(path.resolve(buildDir), 'node_modules', 'playwright-core', 'index.mjs'));
const load = () => readFileSync('/proc/loadavg', 'utf8').split(' ').slice(0, 3).join(' ');

// A fresh daemon on free ports; resolves with its HTTP address once it logs it.
function startDaemon(webDir) {
  const root = webDir ? ['--http-root', webDir] : [];
  const daemon = spawn(path.join(buildDir, 'server', 'safetymapd'),
    ['--db', db, '--listen', '127.0.0.1:0', '--http-listen', '127.0.0.1:0', ...root],
    { stdio: ['ignore', 'pipe', 'pipe'] });
  return new Promise((resolve, reject) => {
    let log = '';
    const onData = (chunk) => {
      log += chunk;
      const m = log.match(/http[^\n]*?127\.0\.0\.1:(\d+)/i);
      if (m && Number(m[1]) > 0) resolve({ daemon, url: `http://127.0.0.1:${m[1]}` });
    };
    daemon.stdout.on('data', onData);
    daemon.stderr.on('data', onData);
    daemon.on('exit', (code) => reject(new Error(`safetymapd exited ${code}: ${log}`)));
  });
}

async function interactiveMs(page, url, id) {
  await page.goto('about:blank');
  await page.goto(`${url}/#/map/${id}`);
  await page.waitForSelector('#view[data-interactive-ms]', { timeout: 60_000 });
  return Number(await page.getAttribute('#view', 'data-interactive-ms'));
}

// "summary 310, drawn 420, interactive 430; scripts: app.js 120, ...": the page's phases and
// the time each script had arrived (ms from navigation start).
async function phases(page) {
  return page.evaluate(() => {
    const view = document.getElementById('view');
    const own = Object.entries(view.dataset).filter(([k]) => k.endsWith('Ms'))
      .map(([k, v]) => `${k.slice(0, -2)} ${Number(v).toFixed(0)}`);
    const scripts = performance.getEntriesByType('resource').filter((r) => r.initiatorType === 'script' ||
      r.name.endsWith('.js')).map((r) => `${r.name.split('/').pop()} ${r.responseEnd.toFixed(0)}` +
      (r.transferSize === 0 ? ' (cached)' : ''));
    const nav = performance.getEntriesByType('navigation')[0];
    return `${own.join(', ')}; DOMContentLoaded ${nav.domContentLoadedEventEnd.toFixed(0)}; ` +
      `scripts arrived: ${scripts.join(', ')}`;
  });
}

// Each run: one fresh daemon and one browser context. The maps are viewed in turn (the order
// alternates between runs), then each again: the first map's first view also loads the page's
// scripts (a cold browser), every later map's first view reads that map from the store with the
// scripts in the browser's cache, and "again" is a map in the server's cache.
const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', headless: true });
try {
  for (let run = 1; run <= runs; ++run) for (const webDir of webDirs) {
    const order = run % 2 ? ids.split(',') : ids.split(',').reverse();
    const { daemon, url } = await startDaemon(webDir);
    const pages = webDir ? ` pages ${webDir}:` : '';
    try {
      const context = await browser.newContext({ viewport: { width: 1280, height: 1000 } });
      const page = await context.newPage();
      const sizes = {};
      for (const [k, id] of order.entries()) {
        const ms = await interactiveMs(page, url, id);
        sizes[id] = await page.textContent('#mv-size');
        const what = k === 0 ? 'first view, cold browser and fresh daemon' : 'first view, read from the store';
        console.log(`run ${run} load ${load()}:${pages} map ${id}: ${what}: ${ms.toFixed(0)} ms; ${sizes[id]}`);
        console.log(`  phases (ms): ${await phases(page)}`);
      }
      for (const id of order) {
        const ms = await interactiveMs(page, url, id);
        console.log(`run ${run} load ${load()}:${pages} map ${id}: again, cached: ${ms.toFixed(0)} ms; ${sizes[id]}`);
        console.log(`  phases (ms): ${await phases(page)}`);
      }
      await context.close();
    } finally {
      daemon.kill('SIGTERM');
      await new Promise((r) => daemon.once('exit', r));
    }
  }
} finally {
  await browser.close();
}
