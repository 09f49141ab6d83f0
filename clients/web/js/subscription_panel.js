// The map's standing queries (subscriptions, docs/HTTP.md): a list to pick one from and,
// for the one followed, what satisfies it highlighted on the map and its events in a log.
//
// The stream (GET .../subscriptions/{name}/events?inside=true) starts with an `inside` event
// per match, then `synced`, then `enter` / `exit` as frames change the map. The browser's
// EventSource resumes after the last complete map version by itself (no `inside` again), so
// the match set kept here stays exact across a dropped connection. The server's
// `event: error` (the subscription or the map was deleted, the server stops) ends following.

import { createSubscription, listSubscriptions, subscriptionEventsUrl } from './api.js';
import { el, objectName } from './format.js';

const LOG_LENGTH = 50;

const keyOf = (event) => `${event.subject?.id ?? ''}/${event.reference?.id ?? ''}`;

function relationText(subscription) {
  const q = subscription.query ?? {};
  const side = (filter) => {
    if (!filter) return 'anything';
    if (filter.labels?.length) return filter.labels.join(', ');
    if (filter.ids?.length) return `object ${filter.ids.join(', ')}`;
    return filter.region ? 'in a region' : 'anything';
  };
  switch (q.relation) {
    case 'ON': return `${side(q.subject)} on ${side(q.reference)}`;
    case 'NEAR': return `${side(q.subject)} near ${side(q.reference)} within ${q.within_m} m`;
    default: return side(q.subject);
  }
}

export class SubscriptionPanel {
  #container;
  #getMapName;
  #onMatches;
  #onSelect;
  #source = null;
  #name = null;
  #matches = new Map();  // "subject/reference" -> the INSIDE / ENTER event that added it
  #log = [];
  #subscriptions = [];
  #status = '';

  /**
   * onMatches(subjectIds, referenceIds): what the followed subscription matches now (empty
   * when none is followed); onSelect(id): an object in the log was clicked.
   */
  constructor({ container, getMapName, onMatches, onSelect }) {
    this.#container = container;
    this.#getMapName = getMapName;
    this.#onMatches = onMatches;
    this.#onSelect = onSelect;
    this.#render();
  }

  get following() {
    return this.#name;
  }

  /** Lists the map's subscriptions again (they are few; the list is small). */
  async refresh() {
    const map = this.#getMapName();
    try {
      const answer = await listSubscriptions(map);
      if (map !== this.#getMapName()) return;
      this.#subscriptions = answer.subscriptions ?? [];
    } catch {
      this.#subscriptions = [];
    }
    this.#render();
  }

  /** Creates (or finds) subscription `name` of `query`, then follows it. */
  async followQuery(name, query) {
    const map = this.#getMapName();
    await createSubscription(map, name, query);
    if (map !== this.#getMapName()) return;
    await this.refresh();
    this.follow(name);
  }

  follow(name) {
    this.stop();
    this.#name = name;
    this.#status = 'connecting';
    const source = new EventSource(subscriptionEventsUrl(this.#getMapName(), name));
    this.#source = source;
    const on = (kind, handle) => source.addEventListener(kind, (message) => {
      if (source === this.#source) handle(JSON.parse(message.data));
    });
    on('inside', (event) => this.#add(event));
    on('enter', (event) => this.#add(event, true));
    on('exit', (event) => this.#remove(event));
    on('synced', (event) => {
      this.#status = `following since map version ${event.map_version}`;
      this.#render();
    });
    source.addEventListener('error', (event) => {
      if (source !== this.#source) return;
      if (event instanceof MessageEvent && event.data) {
        let text = event.data;
        try {
          const body = JSON.parse(event.data);
          text = body.error ? `${body.error.status}: ${body.error.message}` : event.data;
        } catch {
          // Not JSON: show the raw text.
        }
        this.stop(`stopped: ${text}`);
      } else {
        this.#status = source.readyState === EventSource.CLOSED ? 'the stream was refused' : 'reconnecting';
        this.#render();
      }
    });
    this.#render();
  }

  /** Stops following (the subscription stays on the server). */
  stop(status = '') {
    this.#source?.close();
    this.#source = null;
    this.#name = null;
    this.#matches.clear();
    this.#log = [];
    this.#status = status;
    this.#publishMatches();
    this.#render();
  }

  #add(event, logIt = false) {
    this.#matches.set(keyOf(event), event);
    if (logIt) this.#record(event);
    this.#publishMatches();
    this.#render();
  }

  #remove(event) {
    this.#matches.delete(keyOf(event));
    this.#record(event);
    this.#publishMatches();
    this.#render();
  }

  #record(event) {
    this.#log.unshift(event);
    this.#log.length = Math.min(this.#log.length, LOG_LENGTH);
  }

  #publishMatches() {
    const events = [...this.#matches.values()];
    this.#onMatches(
      [...new Set(events.map((e) => String(e.subject.id)))],
      [...new Set(events.filter((e) => e.reference).map((e) => String(e.reference.id)))],
    );
  }

  #logRow(event) {
    return el('li', { dataset: { kind: event.kind.toLowerCase() } },
      el('span', { class: 'event-version' }, `v${event.map_version}`),
      el('span', { class: 'event-kind' }, event.kind),
      el('button', { type: 'button', class: 'link', onclick: () => this.#onSelect(String(event.subject.id)) },
        objectName(event.subject)),
      event.reference ? el('span', { class: 'muted' }, `· ${objectName(event.reference)}`) : null);
  }

  #render() {
    const rows = this.#subscriptions.map((s) => el('li', { class: 'subscription-row' },
      el('button', {
        type: 'button',
        class: `result-row${s.name === this.#name ? ' selected' : ''}`,
        dataset: { subscription: s.name },
        title: s.name === this.#name ? 'Stop following it' : 'Highlight what it matches and log its events',
        onclick: () => (s.name === this.#name ? this.stop() : this.follow(s.name)),
      }, el('span', {}, s.name), el('span', { class: 'muted' }, relationText(s)))));
    const parts = [el('header', { class: 'panel-header' }, el('h2', {}, 'Subscriptions'))];
    if (!rows.length) {
      parts.push(el('p', { class: 'muted' },
        'None on this map. Ask an "on" or "near" question and press Follow, or create one with ',
        el('code', {}, 'semmapctl watch --on table --label mug'), '.'));
    } else {
      parts.push(el('ol', { class: 'results-list subscription-list' }, ...rows));
    }
    if (this.#name) {
      const count = this.#matches.size;
      parts.push(el('p', { class: 'muted', id: 'subscription-status' },
        `${this.#name}: ${count} match${count === 1 ? '' : 'es'} highlighted; ${this.#status}`));
      parts.push(el('ol', { class: 'event-log', id: 'subscription-log' }, ...this.#log.map((e) => this.#logRow(e))));
    } else if (this.#status) {
      parts.push(el('p', { class: 'muted' }, this.#status));
    }
    this.#container.replaceChildren(...parts);
  }
}
