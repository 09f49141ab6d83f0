// Keeps an ObjectStore current: loads the map's objects, then follows its change events
// over Server-Sent Events (GET /v1/maps/{map}/events).
//
// The browser's EventSource reconnects by itself after a dropped connection and sends the
// last event id (a map version the server sent completely), so nothing is lost or doubled.
// Two cases need us:
//   - the server sends `event: error` (its history no longer reaches back, the map was
//     deleted, it shuts down): show the message, reload every object, reconnect after the
//     version of that reload;
//   - the browser gives up (a non-stream answer, e.g. a 404): same, after a pause.
// Every object is reloaded rather than patched, since a lost history means lost events.

import { eventsUrl, listObjects } from './api.js';

const RETRY_DELAY_MS = 2000;
// After the server's `event: error` the reload starts almost at once (it is what the error
// asks for), yet not in a tight loop should the server keep refusing.
const RELOAD_DELAY_MS = 250;

/** Connection states reported to onState. */
export const StreamState = Object.freeze({
  LOADING: 'loading',
  CONNECTED: 'connected',
  RECONNECTING: 'reconnecting',
  DISCONNECTED: 'disconnected',
});

export class LiveEvents {
  #map;
  #store;
  #onState;
  #onNotice;
  #source = null;
  #retryTimer = null;
  #stopped = false;

  /**
   * onState(StreamState, detail text): the connection; onNotice(text): something the user
   * should read (why the objects were reloaded).
   */
  constructor({ map, store, onState, onNotice }) {
    this.#map = map;
    this.#store = store;
    this.#onState = onState;
    this.#onNotice = onNotice;
  }

  /** Loads the objects and starts following changes. */
  start() {
    this.#resynchronize();
  }

  stop() {
    this.#stopped = true;
    clearTimeout(this.#retryTimer);
    this.#source?.close();
    this.#source = null;
  }

  async #resynchronize() {
    this.#source?.close();
    this.#source = null;
    this.#onState(StreamState.LOADING, 'loading objects');
    try {
      const answer = await listObjects(this.#map, this.#store.includeTentative ? { include_tentative: 'true' } : {});
      if (this.#stopped) return;
      this.#store.reset(answer.objects, answer.map_version);
      this.#connect(answer.map_version);
    } catch (error) {
      if (this.#stopped) return;
      this.#onState(StreamState.DISCONNECTED, `cannot load map '${this.#map}': ${error.message}`);
      this.#retryLater(RETRY_DELAY_MS);
    }
  }

  #connect(afterVersion) {
    const source = new EventSource(eventsUrl(this.#map, afterVersion, this.#store.includeTentative));
    this.#source = source;
    source.addEventListener('open', () => {
      this.#onState(StreamState.CONNECTED, 'receiving changes live');
    });
    source.addEventListener('change', (message) => this.#onChange(message));
    // Both the server's `event: error` (a MessageEvent with data) and the browser's own
    // connection errors (a plain Event) arrive under the name 'error'.
    source.addEventListener('error', (event) => {
      if (source !== this.#source) return;
      if (event instanceof MessageEvent && event.data) {
        this.#onServerError(event.data);
      } else if (source.readyState === EventSource.CLOSED) {
        this.#onState(StreamState.DISCONNECTED, 'the event stream was refused; retrying');
        this.#retryLater(RETRY_DELAY_MS);
      } else {
        this.#onState(StreamState.RECONNECTING, 'connection lost, reconnecting');
      }
    });
  }

  #onChange(message) {
    const changeEvent = JSON.parse(message.data);
    this.#store.applyChange(changeEvent);
    if (message.lastEventId) {
      this.#store.markComplete(message.lastEventId);
    }
  }

  #onServerError(data) {
    let text = data;
    try {
      const body = JSON.parse(data);
      text = body.error ? `${body.error.status}: ${body.error.message}` : data;
    } catch {
      // Not JSON: show the raw text.
    }
    this.#onNotice(`The event stream ended (${text}); reloading every object.`);
    this.#onState(StreamState.RECONNECTING, 'reloading after a stream error');
    this.#retryLater(RELOAD_DELAY_MS);
  }

  #retryLater(delayMs) {
    this.#source?.close();
    this.#source = null;
    clearTimeout(this.#retryTimer);
    this.#retryTimer = setTimeout(() => {
      if (!this.#stopped) this.#resynchronize();
    }, delayMs);
  }
}
