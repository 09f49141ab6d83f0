// End-to-end test of the web dashboard in headless Chromium, against a running semmapd.
// run_dashboard_test.sh starts semmapd and calls this script:
//
//   node dashboard_test.mjs --url http://127.0.0.1:PORT/ --grpc 127.0.0.1:PORT \
//        --semmapctl PATH --sample DIR --out DIR
//
// What a user would see is checked against what the HTTP API answers:
//   1. the page opens on the empty map and says how to fill it;
//   2. `semmapctl replay` streams the sample while the page is open: objects appear live
//      (no reload), and in the end the map shows exactly the API's objects, and the robot;
//   3. a query typed into the query bar highlights exactly the API's answer;
//   4. clicking an object opens its details (id, label, likelihood window, point cloud);
//   5. "Tentative" adds the objects not yet confirmed, faded, and takes them away again;
//   6. "Follow" on the near question before the replay makes it a subscription: in the end it
//      highlights exactly the API's near answer and its panel logs the ENTER events.
// Screenshots: OUT/dashboard.png, OUT/query.png, OUT/detail.png.

import { spawn } from 'node:child_process';
import { mkdirSync } from 'node:fs';
import path from 'node:path';
import { parseArgs } from 'node:util';
import { chromium } from 'playwright-core';

const CHROMIUM = '/usr/bin/chromium';
const VIEWPORT = { width: 1366, height: 768 };
// Generous: the machine running the tests may be busy with builds.
const PAGE_READY_MS = 30_000;
const REPLAY_MS = 400_000;
const SETTLE_MS = 60_000;
const POLL_MS = 250;
// The sample has mugs next to the box on the table (README: "Mug 16 near Box 18").
const NEAR_QUERY = { text: 'cup near box within 0.5', params: { label: 'cup', to: 'box', within: '0.5' } };
const LABEL_QUERY = { text: 'chair', params: { label: 'chair' } };
const SUBSCRIPTION = 'dashboard.cup-near-box-within-0.5';

class TestFailure extends Error {}

function check(condition, message) {
  if (!condition) throw new TestFailure(message);
}

function log(message) {
  console.log(`dashboard_e2e: ${message}`);
}

const sameIds = (a, b) => JSON.stringify([...a].sort()) === JSON.stringify([...b].sort());
const idList = (ids) => `[${[...ids].sort((x, y) => Number(x) - Number(y)).join(', ')}]`;

function parseOptions() {
  const { values } = parseArgs({
    options: {
      url: { type: 'string' },
      grpc: { type: 'string' },
      semmapctl: { type: 'string' },
      sample: { type: 'string' },
      out: { type: 'string' },
    },
  });
  for (const name of ['url', 'grpc', 'semmapctl', 'sample', 'out']) {
    check(values[name], `missing --${name} (see the comment at the top of dashboard_test.mjs)`);
  }
  return values;
}

async function apiGet(baseUrl, apiPath, params = {}) {
  const url = new URL(apiPath, baseUrl);
  for (const [name, value] of Object.entries(params)) url.searchParams.set(name, value);
  const response = await fetch(url);
  const body = await response.json();
  check(response.ok, `GET ${url.pathname}${url.search} answered ${response.status}: ${JSON.stringify(body)}`);
  return body;
}

async function waitFor(description, timeoutMs, probe) {
  const deadline = Date.now() + timeoutMs;
  let last;
  for (;;) {
    last = await probe();
    if (last.ok) return last;
    if (Date.now() > deadline) {
      throw new TestFailure(`timed out after ${timeoutMs / 1000} s waiting for ${description}: ${last.why}`);
    }
    await new Promise((resolve) => setTimeout(resolve, POLL_MS));
  }
}

const shapeIds = (page) => page.$$eval('.object-shape', (shapes) => shapes.map((s) => s.dataset.id));
const highlightedIds = (page) => page.$$eval('.object-shape.highlighted', (shapes) => shapes.map((s) => s.dataset.id));

function startReplay(options) {
  const args = ['--server', options.grpc, 'replay', options.sample, '--quiet'];
  log(`replaying: ${options.semmapctl} ${args.join(' ')}`);
  const child = spawn(options.semmapctl, args, { stdio: ['ignore', 'inherit', 'inherit'] });
  const finished = new Promise((resolve) => {
    child.on('error', (error) => resolve({ code: -1, error }));
    child.on('exit', (code, signal) => resolve({ code, signal }));
  });
  return { child, finished };
}

// Follows the near question as a subscription while the map is still empty.
async function followNearQuery(page) {
  const input = page.locator('#query-input');
  await input.fill(NEAR_QUERY.text);
  await page.click('#query-follow');
  await page.locator('#subscription-status').filter({ hasText: 'following since map version' })
    .waitFor({ timeout: PAGE_READY_MS })
    .catch(async () => {
      const shown = await page.locator('#subscriptions').innerText().catch(() => '(no panel)');
      throw new TestFailure(`"Follow" did not start following "${NEAR_QUERY.text}"; the panel shows: ${JSON.stringify(shown)}`);
    });
  log(`following "${NEAR_QUERY.text}" as subscription ${SUBSCRIPTION}`);
}

// After the replay: what the subscription highlights is the near query's answer, and each
// match entered in the log.
async function checkFollowedSubscription(page, baseUrl) {
  const answer = await apiGet(baseUrl, 'v1/maps/default/near', NEAR_QUERY.params);
  const expected = [...new Set(answer.pairs.map((pair) => String(pair.subject.id)))];
  check(expected.length > 0, `the API answers "${NEAR_QUERY.text}" with nothing on the sample`);
  await waitFor('the subscription to highlight the near answer', SETTLE_MS, async () => {
    const highlighted = await highlightedIds(page);
    return { ok: sameIds(highlighted, expected), why: `highlighted ${idList(highlighted)}, the API's ${idList(expected)}` };
  });
  const listed = await apiGet(baseUrl, 'v1/maps/default/subscriptions');
  check(listed.subscriptions.some((s) => s.name === SUBSCRIPTION && s.match_count === answer.pairs.length),
    `the API should list ${SUBSCRIPTION} with ${answer.pairs.length} matches: ${JSON.stringify(listed)}`);
  const enters = await page.locator('#subscription-log li[data-kind="enter"]').count();
  check(enters >= answer.pairs.length, `the log shows ${enters} ENTER events for ${answer.pairs.length} matches`);
  log(`the subscription highlights ${idList(expected)} = the API's near answer, ${enters} ENTER events logged`);
}

async function checkEmptyMapPage(page) {
  await page.locator('.connection[data-state="connected"]').waitFor({ timeout: PAGE_READY_MS })
    .catch(() => { throw new TestFailure('the status line never said "connected" (is the event stream up?)'); });
  const emptyText = await page.locator('#empty-state').innerText();
  check(/No objects yet/.test(emptyText) && /semmapctl/.test(emptyText),
    `an empty map should say how to fill it, the page says: ${JSON.stringify(emptyText)}`);
  check((await shapeIds(page)).length === 0, 'the map is empty but the page draws objects');
  log('empty map: "No objects yet" shown, status connected');
}

// While the replay runs, the page must fill itself from the event stream: objects appear
// before the replay ends, and the page is never reloaded (a marker on window survives).
async function replayWhileWatching(page, options) {
  await page.evaluate(() => { window.dashboardTestMarker = 'not reloaded'; });
  const replay = startReplay(options);
  let seenWhileReplaying = 0;
  let result = null;
  replay.finished.then((r) => { result = r; });
  const deadline = Date.now() + REPLAY_MS;
  while (result === null) {
    check(Date.now() < deadline, `the replay took longer than ${REPLAY_MS / 1000} s`);
    seenWhileReplaying = Math.max(seenWhileReplaying, (await shapeIds(page)).length);
    await new Promise((resolve) => setTimeout(resolve, POLL_MS));
  }
  check(result.code === 0, `semmapctl replay failed (exit ${result.code}${result.signal ? `, ${result.signal}` : ''}${result.error ? `, ${result.error.message}` : ''})`);
  check(seenWhileReplaying > 0, 'no object appeared on the page while the replay was running: the live path is broken');
  check(await page.evaluate(() => window.dashboardTestMarker) === 'not reloaded', 'the page reloaded during the replay');
  log(`replay done; up to ${seenWhileReplaying} objects were drawn live while it ran`);
}

async function checkMapMatchesApi(page, baseUrl) {
  const start = Date.now();
  const outcome = await waitFor('the map to show exactly the API\'s objects', SETTLE_MS, async () => {
    const api = await apiGet(baseUrl, 'v1/maps/default/objects');
    const apiIds = api.objects.map((object) => String(object.id));
    const drawn = await shapeIds(page);
    return {
      ok: apiIds.length > 0 && drawn.length === apiIds.length && sameIds(drawn, apiIds),
      why: `API has ${apiIds.length} objects ${idList(apiIds)}, the page draws ${drawn.length} ${idList(drawn)}`,
      count: apiIds.length,
      mapVersion: api.map_version,
    };
  });
  const statusText = await page.locator('#status-bar').innerText();
  check(statusText.includes(`${outcome.count} objects`) && statusText.includes(`map version ${outcome.mapVersion}`),
    `the status line should say "${outcome.count} objects" and "map version ${outcome.mapVersion}", it says: ${JSON.stringify(statusText)}`);
  await page.locator('.robot[data-robot="replay"]').waitFor({ timeout: 10_000 })
    .catch(() => { throw new TestFailure('the robot "replay" (its camera and view cone) is not drawn'); });
  log(`map shows the API's ${outcome.count} objects at map version ${outcome.mapVersion} ` +
    `(${((Date.now() - start) / 1000).toFixed(1)} s after the replay ended), and the robot's camera`);
}

async function runQueryInUi(page, text) {
  const input = page.locator('#query-input');
  await input.fill('');
  await input.pressSequentially(text);
  await input.press('Enter');
  await page.locator('#results[data-state="answered"]').waitFor({ timeout: 10_000 })
    .catch(async () => {
      const shown = await page.locator('#results').innerText().catch(() => '(no result panel)');
      throw new TestFailure(`the query "${text}" got no answer in the UI; it shows: ${JSON.stringify(shown)}`);
    });
}

async function checkQuery(page, baseUrl, { text, params }, endpoint, subjectIdsOf, { mustMatchSomething }) {
  const answer = await apiGet(baseUrl, `v1/maps/default/${endpoint}`, params);
  const expected = [...new Set(subjectIdsOf(answer))];
  if (mustMatchSomething) {
    check(expected.length > 0, `the API answers "${text}" with nothing on the sample, so the test would prove nothing`);
  }
  await runQueryInUi(page, text);
  const highlighted = await highlightedIds(page);
  check(sameIds(highlighted, expected),
    `"${text}": the API's subjects are ${idList(expected)} but the page highlights ${idList(highlighted)}`);
  const rows = await page.locator('#results-list .result-row').count();
  const expectedRows = answer.pairs ? answer.pairs.length : answer.objects.length;
  check(rows === expectedRows, `"${text}": the result list has ${rows} rows, the API answered ${expectedRows}`);
  log(`query "${text}": highlighted ${idList(highlighted)} = the API's answer, ${rows} rows listed`);
  return expected;
}

// A point of the object's shape that is on top there, so a real click reaches it.
async function clickablePointOf(page, id) {
  return page.$eval(`.object-shape[data-id="${id}"]`, (shape) => {
    const box = shape.getBoundingClientRect();
    const steps = 8;
    const candidates = [[0.5, 0.5]];
    for (let i = 1; i < steps; i += 1) for (let j = 1; j < steps; j += 1) candidates.push([i / steps, j / steps]);
    for (const [fx, fy] of candidates) {
      const x = box.left + fx * box.width;
      const y = box.top + fy * box.height;
      if (document.elementFromPoint(x, y) === shape) return { x, y };
    }
    return null;
  });
}

// Waits until the object's shape stops moving: the map refits whenever the
// page's layout changes (Clear folds the result list away), and a point
// computed while it moves can be on another shape by the time of the click
// (once, on a loaded machine, the click selected the table under the cup).
async function waitForSteadyShape(page, id) {
  let last = null;
  await waitFor(`object ${id} to stop moving on the map`, 10_000, async () => {
    const box = await page.$eval(`.object-shape[data-id="${id}"]`, (shape) => {
      const r = shape.getBoundingClientRect();
      return [r.left, r.top, r.width, r.height];
    });
    const steady = last !== null && box.every((v, i) => Math.abs(v - last[i]) < 0.5);
    last = box;
    return { ok: steady, why: `its box still moves: ${JSON.stringify(box)}` };
  });
}

async function checkDetailPanel(page, baseUrl, id) {
  await waitForSteadyShape(page, id);
  const point = await clickablePointOf(page, id);
  check(point, `object ${id} is entirely covered by other shapes: nothing to click`);
  await page.mouse.click(point.x, point.y);
  const object = await apiGet(baseUrl, `v1/maps/default/objects/${id}`, {
    representations: 'polygon,obb,centroids,z_range,likelihood,point_cloud',
  });
  const panel = page.locator('#detail');
  await waitFor(`the detail panel of object ${id}`, 10_000, async () => {
    const shownId = await panel.locator('[data-field="id"]').innerText().catch(() => null);
    const shownLabel = await panel.locator('[data-field="label"]').innerText().catch(() => null);
    return {
      ok: shownId === String(object.id) && shownLabel === object.label,
      why: `it shows id ${JSON.stringify(shownId)}, label ${JSON.stringify(shownLabel)}; expected ${object.id} ${object.label}`,
    };
  });
  const strip = await panel.locator('.window-strip span').count();
  check(strip === object.likelihood.window.length,
    `the hit/miss strip has ${strip} cells, the object's likelihood window ${object.likelihood.window.length}`);
  const seenBy = await panel.locator('.seen-by tbody tr').count();
  check(seenBy === object.seen_by.length, `"seen by" lists ${seenBy} robots, the object has ${object.seen_by.length}`);
  await waitFor('the point cloud to be drawn', 10_000, async () => {
    const status = await panel.locator('.cloud-status').innerText();
    return { ok: status.startsWith(`${object.cloud.point_count} points`), why: `it says ${JSON.stringify(status)}, the object has ${object.cloud.point_count} points` };
  });
  log(`clicked object ${id}: the panel shows ${object.label} ${id}, ${strip} window cells, ${seenBy} robot(s), ${object.cloud.point_count} cloud points`);
}

// "Tentative" adds the objects the existence filter has not confirmed, faded;
// unticked, the map is the confirmed objects again.
async function checkTentativeToggle(page, baseUrl) {
  const api = await apiGet(baseUrl, 'v1/maps/default/objects', { include_tentative: 'true' });
  const tentative = api.objects.filter((o) => !o.confirmed).map((o) => String(o.id));
  check(tentative.length > 0, 'the sample should leave some objects tentative');
  await page.check('#show-tentative');
  await waitFor('the map to add the tentative objects, faded', SETTLE_MS, async () => {
    const drawn = await shapeIds(page);
    const faded = await page.$$eval('.object-shape.tentative', (shapes) => shapes.map((s) => s.dataset.id));
    return {
      ok: sameIds(drawn, api.objects.map((o) => String(o.id))) && sameIds(faded, tentative),
      why: `the page draws ${idList(drawn)} (faded ${idList(faded)}); tentative: ${idList(tentative)}`,
    };
  });
  await page.uncheck('#show-tentative');
  await waitFor('the map to drop them again', SETTLE_MS, async () => {
    const faded = await page.$$eval('.object-shape.tentative', (shapes) => shapes.length);
    return { ok: faded === 0, why: `${faded} faded shapes left` };
  });
  log(`"Tentative" shows the ${tentative.length} tentative objects faded, and hides them again`);
}

async function main() {
  const options = parseOptions();
  mkdirSync(options.out, { recursive: true });
  const screenshot = (page, name) => page.screenshot({ path: path.join(options.out, name) });

  const browser = await chromium.launch({ executablePath: CHROMIUM, args: ['--headless', '--no-sandbox'] });
  const pageErrors = [];
  try {
    const page = await browser.newPage({ viewport: VIEWPORT });
    page.on('pageerror', (error) => pageErrors.push(error.message));
    const response = await page.goto(options.url);
    check(response?.ok(), `GET ${options.url} answered ${response?.status()}: semmapd does not serve the dashboard`);

    await checkEmptyMapPage(page);
    await followNearQuery(page);
    await replayWhileWatching(page, options);
    await checkMapMatchesApi(page, options.url);
    await checkFollowedSubscription(page, options.url);
    await screenshot(page, 'dashboard.png');

    await checkQuery(page, options.url, LABEL_QUERY, 'objects',
      (answer) => answer.objects.map((o) => String(o.id)), { mustMatchSomething: true });
    const nearSubjects = await checkQuery(page, options.url, NEAR_QUERY, 'near',
      (answer) => answer.pairs.map((pair) => String(pair.subject.id)), { mustMatchSomething: true });
    await screenshot(page, 'query.png');

    await page.click('#query-clear');
    check((await highlightedIds(page)).length === 0, 'Clear left objects highlighted');
    log('Clear removed the highlight');

    await checkDetailPanel(page, options.url, nearSubjects[0]);
    await screenshot(page, 'detail.png');
    await checkTentativeToggle(page, options.url);

    check(pageErrors.length === 0, `the page threw: ${pageErrors.join(' | ')}`);
  } finally {
    await browser.close();
  }
  log(`PASS (screenshots in ${options.out})`);
}

main().catch((error) => {
  const message = error instanceof TestFailure ? error.message : error.stack;
  console.error(`dashboard_e2e: FAIL: ${message}`);
  process.exit(1);
});
