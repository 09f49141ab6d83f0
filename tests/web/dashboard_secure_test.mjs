// The dashboard on a semmapd with access control and TLS, in headless Chromium.
// run_dashboard_test.sh starts that semmapd (tokens from a config file, HTTPS with
// certificates made for the run) and calls this script:
//
//   node dashboard_secure_test.mjs --url https://127.0.0.1:PORT/ --grpc 127.0.0.1:PORT \
//        --semmapctl PATH --sample DIR --ca CA.pem --read-token T --ingest-token T --out DIR
//
// What a user would see:
//   1. the page loads over HTTPS and, refused by the server, asks for a token, showing the
//      server's reason; a wrong token is refused and the page asks again;
//   2. with the read token the page connects (its event stream authenticates with the
//      stored token) and, while semmapctl replays the sample with the ingest token over
//      gRPC with TLS, shows exactly the API's objects;
//   3. the token is kept for the tab: a reload asks for nothing.
// Screenshot: OUT/secure.png.

import { spawn } from 'node:child_process';
import { readFileSync } from 'node:fs';
import https from 'node:https';
import path from 'node:path';
import { parseArgs } from 'node:util';
import { chromium } from 'playwright-core';

const CHROMIUM = '/usr/bin/chromium';
const PAGE_READY_MS = 60_000;  // generous: the machine may be busy with builds
const REPLAY_MS = 400_000;
const SETTLE_MS = 60_000;
const POLL_MS = 250;
const WRONG_TOKEN = 'not-a-token-of-this-server';

class TestFailure extends Error {}

function check(condition, message) {
  if (!condition) throw new TestFailure(message);
}

function log(message) {
  console.log(`dashboard_secure: ${message}`);
}

function parseOptions() {
  const names = ['url', 'grpc', 'semmapctl', 'sample', 'ca', 'read-token', 'ingest-token', 'out'];
  const { values } = parseArgs({ options: Object.fromEntries(names.map((n) => [n, { type: 'string' }])) });
  for (const name of names) check(values[name], `missing --${name} (see the top of dashboard_secure_test.mjs)`);
  return values;
}

// GET over HTTPS, trusting only the run's CA.
function apiGet(options, apiPath) {
  const url = new URL(apiPath, options.url);
  return new Promise((resolve, reject) => {
    const request = https.get(url, {
      ca: readFileSync(options.ca),
      headers: { Authorization: `Bearer ${options['read-token']}` },
    }, (response) => {
      let body = '';
      response.on('data', (chunk) => { body += chunk; });
      response.on('end', () => {
        if (response.statusCode !== 200) reject(new TestFailure(`GET ${url.pathname}: ${response.statusCode} ${body}`));
        else resolve(JSON.parse(body));
      });
    });
    request.on('error', reject);
  });
}

async function waitFor(description, timeoutMs, probe) {
  const deadline = Date.now() + timeoutMs;
  for (;;) {
    const last = await probe();
    if (last.ok) return last;
    if (Date.now() > deadline) throw new TestFailure(`timed out after ${timeoutMs / 1000} s waiting for ${description}: ${last.why}`);
    await new Promise((resolve) => setTimeout(resolve, POLL_MS));
  }
}

const shapeIds = (page) => page.$$eval('.object-shape', (shapes) => shapes.map((s) => s.dataset.id));

function replay(options) {
  // 20 frames are enough for objects to appear over the live stream.
  const args = ['--server', options.grpc, '--tls-ca', options.ca, 'replay', options.sample, '--max-frames', '20', '--quiet'];
  log(`replaying: SEMMAP_TOKEN=(ingest token) ${options.semmapctl} ${args.join(' ')}`);
  const child = spawn(options.semmapctl, args, {
    stdio: ['ignore', 'inherit', 'inherit'],
    env: { ...process.env, SEMMAP_TOKEN: options['ingest-token'] },
  });
  return new Promise((resolve) => {
    child.on('error', (error) => resolve({ code: -1, error }));
    child.on('exit', (code, signal) => resolve({ code, signal }));
  });
}

async function main() {
  const options = parseOptions();
  const browser = await chromium.launch({ executablePath: CHROMIUM, args: ['--headless', '--no-sandbox'] });
  try {
    // The run's CA is not in Chromium's store: the certificate itself is checked by the
    // C++ and Python TLS tests; here it is the page's behaviour over HTTPS.
    const context = await browser.newContext({ ignoreHTTPSErrors: true, viewport: { width: 1366, height: 768 } });
    const page = await context.newPage();
    const prompts = [];
    page.on('dialog', async (dialog) => {
      prompts.push(dialog.message());
      check(dialog.type() === 'prompt', `expected a token prompt, got a ${dialog.type()}: ${dialog.message()}`);
      await dialog.accept(prompts.length === 1 ? WRONG_TOKEN : options['read-token']);
    });

    await page.goto(options.url);
    check(page.url().startsWith('https://'), `the dashboard should be served over HTTPS, it is at ${page.url()}`);
    await page.locator('.connection[data-state="connected"]').waitFor({ timeout: PAGE_READY_MS })
      .catch(() => { throw new TestFailure(`the page never connected; prompts: ${JSON.stringify(prompts)}`); });
    check(prompts.length >= 2, `a wrong token should be refused and asked again, prompts: ${JSON.stringify(prompts)}`);
    check(/needs a token/.test(prompts[0]), `the first prompt should give the server's reason: ${prompts[0]}`);
    check(prompts.slice(1).some((p) => /not one of this semmapd's tokens/.test(p)),
      `a prompt after the wrong token should say it is unknown: ${JSON.stringify(prompts)}`);
    log(`asked for a token ${prompts.length} times (the wrong one refused), then connected`);

    // The timer is cleared once the replay ends: a pending one keeps node alive
    // (the test used to sit for the whole REPLAY_MS after its PASS).
    let replayTimer;
    const replayed = await Promise.race([
      replay(options),
      new Promise((resolve) => { replayTimer = setTimeout(() => resolve({ code: 'timeout' }), REPLAY_MS); }),
    ]).finally(() => clearTimeout(replayTimer));
    check(replayed.code === 0, `semmapctl replay over TLS with the ingest token failed: ${JSON.stringify(replayed)}`);
    const outcome = await waitFor('the map to show exactly the API\'s objects', SETTLE_MS, async () => {
      const apiIds = (await apiGet(options, 'v1/maps/default/objects')).objects.map((o) => String(o.id)).sort();
      const drawn = (await shapeIds(page)).sort();
      return { ok: apiIds.length > 0 && JSON.stringify(apiIds) === JSON.stringify(drawn), count: apiIds.length,
        why: `API ${apiIds.length} objects, page ${drawn.length}` };
    });
    log(`live over the authenticated event stream: the page shows the API's ${outcome.count} objects`);
    await page.screenshot({ path: path.join(options.out, 'secure.png') });

    const before = prompts.length;
    await page.reload();
    await page.locator('.connection[data-state="connected"]').waitFor({ timeout: PAGE_READY_MS });
    await waitFor('the reloaded page to draw the objects', SETTLE_MS, async () => {
      const drawn = (await shapeIds(page)).length;
      return { ok: drawn === outcome.count, why: `${drawn} drawn` };
    });
    check(prompts.length === before, `after a reload the tab's token should be used, but it asked again: ${prompts.slice(before)}`);
    log('reloaded: the token kept for the tab, no prompt');
  } finally {
    await browser.close();
  }
}

main().then(() => log('PASS'), (error) => {
  console.error(`dashboard_secure: FAIL: ${error instanceof TestFailure ? error.message : error.stack}`);
  process.exit(1);
});
