// The dashboard: wires the object store, the live event stream, the map, the side panels
// and the status line together, and owns the choice of map (kept in the URL hash, #map=NAME).

import { getMap, listMaps } from './api.js';
import { assignColors } from './class_colors.js';
import { DetailPanel } from './detail_panel.js';
import { el } from './format.js';
import { Legend } from './legend.js';
import { LiveEvents, StreamState } from './live_events.js';
import { MapView } from './map_view.js';
import { ObjectStore, parseVersion } from './object_store.js';
import {
  describeQuery, parseQuery, QuerySyntaxError, runQuery,
} from './query.js';
import { StatusBar } from './status_bar.js';
import { SubscriptionPanel } from './subscription_panel.js';

// Robots move continuously; the issue asks for their pose about once a second.
const MAP_INFO_POLL_MS = 1000;
// New maps are rare; a slower poll is enough for the selector.
const MAP_LIST_POLL_MS = 5000;
const DEFAULT_MAP = 'default';

const byId = (id) => document.getElementById(id);

function mapFromHash() {
  return new URLSearchParams(window.location.hash.slice(1)).get('map');
}

class Dashboard {
  #store = new ObjectStore();
  #mapName = null;
  #live = null;
  #pollTimer = null;
  // Bumped whenever another map is opened, so that answers for the previous one are dropped.
  #mapGeneration = 0;
  #streamState = StreamState.LOADING;
  #streamDetail = '';
  #lastQuery = null;
  #lastAnswer = null;
  #selectedId = null;
  #mapView;
  #detail;
  #status;
  #subscriptions;

  constructor() {
    this.#status = new StatusBar(byId('status-bar'));
    this.#mapView = new MapView({
      svg: byId('map'),
      store: this.#store,
      scaleBar: byId('scale-bar'),
      onSelect: (id) => this.#select(id),
    });
    this.#detail = new DetailPanel({
      container: byId('detail'),
      store: this.#store,
      getMapName: () => this.#mapName,
      onClose: () => this.#select(null),
    });
    this.#subscriptions = new SubscriptionPanel({
      container: byId('subscriptions'),
      getMapName: () => this.#mapName,
      onMatches: (ids, referenceIds) => {
        if (this.#subscriptions?.following) this.#mapView.setHighlighted(ids, referenceIds);
      },
      onSelect: (id) => this.#select(id),
    });
    new Legend({
      container: byId('legend'),
      store: this.#store,
      onPick: (label) => this.#runQueryText(label),
    });
    this.#listenToStore();
    this.#listenToControls();
  }

  start() {
    window.addEventListener('hashchange', () => {
      const wanted = mapFromHash();
      if (wanted && wanted !== this.#mapName) this.#openMap(wanted);
    });
    this.#openMap(mapFromHash() ?? DEFAULT_MAP);
    this.#refreshMapList();
    setInterval(() => {
      this.#refreshMapList();
      this.#subscriptions.refresh();
    }, MAP_LIST_POLL_MS);
  }

  // ---- the map being shown ----

  #openMap(name) {
    this.#live?.stop();
    clearTimeout(this.#pollTimer);
    this.#mapGeneration += 1;
    this.#mapName = name;
    byId('map-name').textContent = name;
    byId('map-select').value = name;
    document.title = `semmap · ${name}`;
    this.#clearQuery();
    this.#subscriptions.refresh();
    this.#select(null);
    this.#store.reset([], '0');
    this.#mapView.setRobots([]);
    this.#status.forgetMap();
    this.#live = new LiveEvents({
      map: name,
      store: this.#store,
      onState: (state, detail) => this.#onStreamState(state, detail),
      onNotice: (text) => this.#status.showNotice(text),
    });
    this.#live.start();
    this.#pollMapInfo(name, this.#mapGeneration);
  }

  #chooseMap(name) {
    // The hash is the source of truth, so the choice survives a reload and can be linked.
    window.location.hash = new URLSearchParams({ map: name }).toString();
  }

  async #pollMapInfo(name, generation) {
    try {
      const info = await getMap(name);
      if (generation !== this.#mapGeneration) return;
      this.#status.setMapInfo(info);
      this.#mapView.setRobots(info.robots);
    } catch (error) {
      if (generation !== this.#mapGeneration) return;
      this.#status.setMapInfoError(error.message);
    }
    // Chained rather than setInterval, so a slow server never gets overlapping polls.
    this.#pollTimer = setTimeout(() => this.#pollMapInfo(name, generation), MAP_INFO_POLL_MS);
  }

  async #refreshMapList() {
    let maps;
    try {
      maps = (await listMaps()).maps;
    } catch {
      return;  // the map-info poll reports the server as unreachable
    }
    const names = maps.map((info) => info.name);
    const select = byId('map-select');
    const options = names.includes(this.#mapName) ? names : [...names, this.#mapName];
    if ([...select.options].map((o) => o.value).join('\n') !== options.join('\n')) {
      select.replaceChildren(...options.map((name) => el('option', { value: name }, name)));
      select.value = this.#mapName;
    }
    // Only a choice between several maps needs a selector; one map is just named.
    const several = options.length > 1;
    select.hidden = !several;
    byId('map-name').hidden = several;
    byId('map-picker').title = several
      ? `This server has ${names.length} maps; pick the one to show`
      : 'The map shown (the server has no other)';
  }

  #onStreamState(state, detail) {
    this.#streamState = state;
    this.#streamDetail = detail;
    this.#status.setStream(state, detail);
    this.#updateEmptyState();
  }

  // ---- store → views ----

  #listenToStore() {
    let frameRequested = false;
    const refresh = () => {
      if (frameRequested) return;
      frameRequested = true;
      requestAnimationFrame(() => {
        frameRequested = false;
        this.#status.setObjects(this.#store.size, this.#store.completeVersion);
        this.#updateEmptyState();
        this.#updateSuggestions();
        this.#updateResultsFreshness();
      });
    };
    this.#store.addEventListener('reset', () => {
      assignColors(this.#store.labels());
      refresh();
    });
    this.#store.addEventListener('change', refresh);
  }

  #updateEmptyState() {
    const box = byId('empty-state');
    box.hidden = this.#store.size > 0;
    if (box.hidden) return;
    const [title, detail] = this.#emptyStateText();
    box.querySelector('.empty-title').textContent = title;
    box.querySelector('.empty-detail').replaceChildren(...detail);
  }

  #emptyStateText() {
    if (this.#streamState === StreamState.LOADING) return ['Loading the map…', []];
    if (this.#streamState === StreamState.DISCONNECTED) {
      return ['Cannot reach the map', [this.#streamDetail, '. Retrying every few seconds.']];
    }
    const mapFlag = this.#mapName === DEFAULT_MAP ? '' : ` --map ${this.#mapName}`;
    return ['No objects yet — stream frames with semmapctl replay', [
      'For example: ',
      el('code', {}, `semmapctl --server HOST:GRPC_PORT${mapFlag} replay tests/data/redkitchen-sample`),
      '. Objects appear here as the frames are applied.',
    ]];
  }

  #updateSuggestions() {
    const labels = this.#store.labels();
    const options = labels.flatMap((label) => [label, `on ${label}`]);
    byId('query-suggestions').replaceChildren(...options.map((value) => el('option', { value })));
  }

  // ---- selection ----

  #select(id) {
    this.#selectedId = id === null ? null : String(id);
    this.#mapView.setSelected(this.#selectedId);
    this.#detail.show(this.#selectedId);
    for (const row of byId('results-list').querySelectorAll('[data-id]')) {
      row.classList.toggle('selected', row.dataset.id === this.#selectedId);
    }
  }

  // ---- query bar and results ----

  #listenToControls() {
    byId('query-form').addEventListener('submit', (event) => {
      event.preventDefault();
      this.#runQueryText(byId('query-input').value);
    });
    byId('query-clear').addEventListener('click', () => {
      byId('query-input').value = '';
      this.#clearQuery();
    });
    byId('query-follow').addEventListener('click', () => this.#followQueryText(byId('query-input').value));
    byId('map-select').addEventListener('change', (event) => this.#chooseMap(event.target.value));
    for (const radio of document.querySelectorAll('input[name="shape-mode"]')) {
      radio.addEventListener('change', () => this.#mapView.setShapeMode(radio.value));
    }
    byId('show-labels').addEventListener('change', (event) => this.#mapView.setLabelsVisible(event.target.checked));
    byId('show-tentative').addEventListener('change', (event) => {
      this.#store.includeTentative = event.target.checked;
      if (this.#mapName) this.#openMap(this.#mapName);  // reload with or without them
    });
    byId('zoom-in').addEventListener('click', () => this.#mapView.zoomIn());
    byId('zoom-out').addEventListener('click', () => this.#mapView.zoomOut());
    byId('zoom-fit').addEventListener('click', () => this.#mapView.fit());
    document.addEventListener('keydown', (event) => {
      if (event.key === 'Escape' && document.activeElement?.id !== 'query-input') this.#select(null);
    });
  }

  // The query bar's question as a stored subscription, followed in its panel.
  async #followQueryText(text) {
    let query;
    try {
      query = parseQuery(text);
    } catch (error) {
      if (!(error instanceof QuerySyntaxError)) throw error;
      this.#showResultsMessage('Cannot read the query', error.message);
      return;
    }
    this.#clearQuery();
    try {
      await this.#subscriptions.followQuery(subscriptionName(text), standingQuery(query));
    } catch (error) {
      this.#showResultsMessage(`Cannot follow: ${describeQuery(query)}`, error.message);
    }
  }

  async #runQueryText(text) {
    this.#subscriptions.stop();
    byId('query-input').value = text;
    let query;
    try {
      query = parseQuery(text);
    } catch (error) {
      if (!(error instanceof QuerySyntaxError)) throw error;
      this.#lastQuery = null;
      this.#mapView.setHighlighted([]);
      this.#showResultsMessage('Cannot read the query', error.message);
      return;
    }
    this.#lastQuery = query;
    const generation = this.#mapGeneration;
    this.#showResultsMessage(`Asking: ${describeQuery(query)}`, '');
    try {
      const answer = await runQuery(this.#mapName, query);
      if (generation !== this.#mapGeneration || query !== this.#lastQuery) return;
      this.#showAnswer(query, answer, text);
    } catch (error) {
      if (query !== this.#lastQuery) return;
      this.#mapView.setHighlighted([]);
      this.#showResultsMessage(`No answer for: ${describeQuery(query)}`, error.message);
    }
  }

  #showAnswer(query, answer, text) {
    this.#lastAnswer = { ...answer, text };
    this.#mapView.setHighlighted(answer.subjectIds, answer.referenceIds);
    const results = byId('results');
    results.hidden = false;
    results.dataset.state = 'answered';
    byId('results-title').textContent = describeQuery(query);
    const count = answer.subjectIds.length;
    const labels = this.#store.labels();
    const references = answer.referenceIds.length ? ' What they were matched against has a dashed outline.' : '';
    byId('results-summary').textContent = count
      ? `${count} object${count === 1 ? '' : 's'} highlighted on the map.${references}`
      : `Nothing matches.${labels.length ? ` Labels on this map: ${labels.join(', ')}.` : ''}`;
    byId('results-list').replaceChildren(...answer.rows.map((row) => el('li', {},
      el('button', {
        type: 'button',
        class: `result-row${row.id === this.#selectedId ? ' selected' : ''}`,
        dataset: { id: row.id },
        title: 'Show its details',
        onclick: () => this.#select(row.id),
      }, el('span', {}, row.text), el('span', { class: 'muted' }, row.detail)))));
    this.#updateResultsFreshness();
  }

  // An answer is a snapshot; say so once the map has moved on, and offer to ask again.
  #updateResultsFreshness() {
    const summary = byId('results-summary');
    summary.querySelector('.stale')?.remove();
    if (!this.#lastAnswer || byId('results').dataset.state !== 'answered') return;
    if (this.#store.completeVersion <= parseVersion(this.#lastAnswer.mapVersion)) return;
    summary.append(el('span', { class: 'stale' },
      ` Answered at map version ${this.#lastAnswer.mapVersion}; the map has changed since. `,
      el('button', {
        type: 'button', class: 'link', onclick: () => this.#runQueryText(this.#lastAnswer.text),
      }, 'Ask again')));
  }

  #showResultsMessage(title, message) {
    const results = byId('results');
    results.hidden = false;
    results.dataset.state = 'message';
    byId('results-title').textContent = title;
    byId('results-summary').textContent = message;
    byId('results-list').replaceChildren();
  }

  #clearQuery() {
    this.#subscriptions.stop();
    this.#lastQuery = null;
    this.#lastAnswer = null;
    this.#mapView.setHighlighted([]);
    byId('results').hidden = true;
    byId('results-list').replaceChildren();
  }
}

// "cup near box within 0.5" -> "dashboard.cup-near-box-within-0.5": the same question is
// the same subscription (case kept: "Cup" and "cup" are different definitions).
function subscriptionName(text) {
  const slug = text.trim().replace(/[^A-Za-z0-9_.]+/g, '-').replace(/^-+|-+$/g, '');
  return `dashboard.${slug}`.slice(0, 64);
}

function standingQuery(query) {
  const labels = (text) => (text ? { labels: [text] } : {});
  const support = (text) => (/^\d+$/.test(text) ? { ids: [text] } : { labels: [text] });
  switch (query.kind) {
    case 'near':
      return { relation: 'NEAR', subject: labels(query.label), reference: labels(query.to), within_m: query.withinM };
    case 'on':
      return { relation: 'ON', subject: labels(query.label), reference: support(query.support) };
    default:
      return { relation: 'MATCHES', subject: labels(query.label) };
  }
}

new Dashboard().start();
