// The side panel of the selected object: what it is, how sure the map is that it exists
// (likelihood and its hit/miss window), its size, when and by whom it was seen, and its
// point cloud in 3D. It follows the object's changes while it stays selected.

import { getObject } from './api.js';
import { colorForLabel } from './class_colors.js';
import { CloudView, decodeCloud } from './cloud_view.js';
import {
  el, frameTime, metres, percent,
} from './format.js';

// The point cloud is refetched after the object changes, at most this often: a busy object
// changes with every frame, and clouds are the largest answers the server gives.
const CLOUD_REFRESH_MS = 2000;

function plural(count, singular, pluralForm = `${singular}s`) {
  return `${count} ${Number(count) === 1 ? singular : pluralForm}`;
}

export class DetailPanel {
  #container;
  #store;
  #getMapName;
  #onClose;
  #placeholderHtml;
  #selectedId = null;
  #cloudView = null;
  #cloudElements = null;
  #cloudVersion = null;
  #cloudTimer = null;
  #lastCloudFetch = 0;

  /** onClose() runs when the user closes the panel. */
  constructor({ container, store, getMapName, onClose }) {
    this.#container = container;
    this.#store = store;
    this.#getMapName = getMapName;
    this.#onClose = onClose;
    this.#placeholderHtml = container.innerHTML;
    store.addEventListener('change', (event) => {
      if (event.detail.id === this.#selectedId) this.#onObjectChanged(event.detail);
    });
    store.addEventListener('reset', () => {
      if (this.#selectedId !== null) this.#onObjectChanged({ kind: 'RESET', id: this.#selectedId });
    });
  }

  /** Shows an object by id, or the placeholder for null. */
  show(id) {
    clearTimeout(this.#cloudTimer);
    this.#selectedId = id === null ? null : String(id);
    this.#cloudVersion = null;
    this.#container.classList.remove('removed');
    if (this.#selectedId === null) {
      this.#container.innerHTML = this.#placeholderHtml;
      return;
    }
    const object = this.#store.get(this.#selectedId);
    if (!object) {
      this.#renderMissing();
      return;
    }
    this.#render(object);
    this.#cloudView.setPoints(new Float32Array(0));
    this.#cloudElements.status.textContent = 'Loading the point cloud…';
    this.#fetchCloud();
  }

  #onObjectChanged({ kind }) {
    const object = this.#store.get(this.#selectedId);
    if (!object) {
      if (kind === 'REMOVED' || this.#store.wasRemoved(this.#selectedId)) this.#markRemoved();
      else this.#renderMissing();
      return;
    }
    this.#render(object);
    this.#scheduleCloudRefresh();
  }

  #renderMissing() {
    this.#container.replaceChildren(
      this.#header({ label: `Object ${this.#selectedId}`, id: this.#selectedId }),
      el('p', { class: 'muted' }, 'This object is not in the map (it may have been removed).'),
    );
  }

  #markRemoved() {
    this.#container.classList.add('removed');
    const notice = this.#container.querySelector('.removed-notice');
    if (notice) notice.hidden = false;
    clearTimeout(this.#cloudTimer);
  }

  // ---- layout ----

  #render(object) {
    const sections = [
      this.#header({
        label: object.label, id: String(object.id), color: colorForLabel(object.label), version: object.version,
      }),
      el('p', { class: 'removed-notice', hidden: true },
        'Removed from the map (merged into another object, or too unlikely to exist). Shown as last known.'),
      this.#likelihoodSection(object),
      this.#cloudSection(),
      this.#sizeSection(object),
      this.#sightingsSection(object),
    ];
    this.#container.replaceChildren(...sections);
  }

  #header({
    label, id, color = 'transparent', version,
  }) {
    return el('header', { class: 'detail-header' },
      el('span', { class: 'swatch large', style: `background:${color}` }),
      el('div', { class: 'detail-title' },
        el('h2', { class: 'detail-label', 'data-field': 'label' }, label),
        el('div', { class: 'muted' },
          'id ', el('span', { class: 'detail-id', 'data-field': 'id' }, id),
          version ? ` · version ${version}` : '')),
      el('button', {
        type: 'button', class: 'button icon close', title: 'Close (or click the map background)', onclick: () => this.#onClose(),
      }, '×'));
  }

  #likelihoodSection(object) {
    const likelihood = object.likelihood ?? { value: 0, hits: 0, misses: 0, window: [] };
    const window = likelihood.window ?? [];
    return el('section', { class: 'detail-section' },
      el('h3', { title: 'How sure the map is that the object exists: L = hits / (1/(hits+misses) + hits + misses) over the last observations' },
        'Existence likelihood'),
      el('div', { class: 'likelihood-row' },
        el('div', { class: 'likelihood-bar', title: percent(likelihood.value) },
          el('div', { style: `width:${(likelihood.value * 100).toFixed(1)}%` })),
        el('strong', { class: 'likelihood-value' }, likelihood.value.toFixed(2))),
      el('p', { class: 'muted' },
        `${plural(likelihood.hits, 'hit')}, ${plural(likelihood.misses, 'miss', 'misses')} ` +
        `in the last ${plural(window.length, 'time')} it should have been seen`),
      window.length
        ? el('div', { class: 'window-strip', title: 'Oldest on the left; green = seen (hit), red = in view but not detected (miss)' },
          window.map((hit, i) => el('span', {
            class: hit ? 'hit' : 'miss',
            title: `observation ${i + 1} of ${window.length}: ${hit ? 'hit' : 'miss'}`,
          })))
        : el('p', { class: 'muted' }, 'No hit/miss history yet.'),
      window.length ? el('div', { class: 'strip-axis muted' }, el('span', {}, 'oldest'), el('span', {}, 'newest')) : null,
      el('p', { class: 'existence', title: 'The existence filter that confirms and deletes objects' },
        `${object.confirmed ? 'Confirmed' : 'Tentative (not yet confirmed)'} · ` +
        `existence ${percent(object.existence ?? 0)}`));
  }

  #sizeSection(object) {
    const { obb, z_range: zRange } = object;
    const rows = [
      ['Size (box)', obb && obb.length_m > 0
        ? `${metres(obb.length_m)} × ${metres(obb.width_m)}` : 'unknown',
      'Length × width of the oriented bounding box on the floor plane'],
      ['Height', zRange ? `${metres(zRange.min_m)} to ${metres(zRange.max_m)} (${metres(zRange.max_m - zRange.min_m)} tall)` : 'unknown',
        'Lowest and highest point above the floor'],
      ['Centre', object.centroid_2d ? `x ${metres(object.centroid_2d.x)}, y ${metres(object.centroid_2d.y)}` : 'unknown',
        'Area centroid of the footprint, map frame'],
      ['Points', String(object.point_count), 'Points its shapes were computed from'],
      ['Label scores', Object.entries(object.label_scores ?? {})
        .sort((a, b) => b[1] - a[1])
        .map(([label, score]) => `${label} ${score.toFixed(1)}`).join(', ') || 'none',
      'Detection scores accumulated per label; the highest names the object'],
    ];
    return el('section', { class: 'detail-section' },
      el('h3', {}, 'Shape'),
      el('dl', { class: 'facts' }, rows.flatMap(([name, value, tip]) => [
        el('dt', { title: tip }, name), el('dd', {}, value)])));
  }

  #sightingsSection(object) {
    const seenBy = object.seen_by ?? [];
    return el('section', { class: 'detail-section' },
      el('h3', { title: 'Frame timestamps are the robots\u2019 own clocks' }, 'Seen'),
      el('dl', { class: 'facts' },
        el('dt', {}, 'First'), el('dd', {}, frameTime(object.first_seen_s)),
        el('dt', {}, 'Last'), el('dd', {}, frameTime(object.last_seen_s)),
        el('dt', {}, 'Observations'), el('dd', {}, String(object.total_observations))),
      seenBy.length
        ? el('table', { class: 'seen-by' },
          el('thead', {}, el('tr', {},
            el('th', {}, 'Robot'), el('th', {}, 'First'), el('th', {}, 'Last'),
            el('th', { title: 'Frames of that robot that saw it' }, 'Obs.'))),
          el('tbody', {}, seenBy.map((sighting) => el('tr', {},
            el('td', {}, sighting.robot_id),
            el('td', {}, `${sighting.first_seen_s.toFixed(1)} s`),
            el('td', {}, `${sighting.last_seen_s.toFixed(1)} s`),
            el('td', {}, String(sighting.observations))))))
        : el('p', { class: 'muted' }, 'No robot sightings recorded.'));
  }

  // The canvas survives re-renders of the text, so an update does not reset the rotation.
  #cloudSection() {
    if (!this.#cloudElements) {
      const canvas = el('canvas', { class: 'cloud-canvas', title: 'Drag to rotate · wheel to zoom · double-click to reset' });
      const status = el('p', { class: 'muted cloud-status' }, 'Loading the point cloud…');
      this.#cloudElements = {
        section: el('section', { class: 'detail-section' }, el('h3', {}, 'Point cloud'), canvas, status),
        canvas,
        status,
      };
      this.#cloudView = new CloudView(canvas);
    }
    return this.#cloudElements.section;
  }

  #scheduleCloudRefresh() {
    clearTimeout(this.#cloudTimer);
    const wait = Math.max(0, this.#lastCloudFetch + CLOUD_REFRESH_MS - Date.now());
    this.#cloudTimer = setTimeout(() => this.#fetchCloud(), wait);
  }

  async #fetchCloud() {
    const id = this.#selectedId;
    const { status } = this.#cloudElements;
    this.#lastCloudFetch = Date.now();
    try {
      const object = await getObject(this.#getMapName(), id);
      if (id !== this.#selectedId || object.version === this.#cloudVersion) return;
      const xyz = decodeCloud(object.cloud);
      this.#cloudVersion = object.version;
      this.#cloudView.setPoints(xyz);
      status.textContent = `${xyz.length / 3} points (version ${object.version}), coloured by height. ` +
        'Drag to rotate, wheel to zoom, double-click to reset.';
    } catch (error) {
      if (id !== this.#selectedId) return;
      status.textContent = `Point cloud unavailable: ${error.message}`;
    }
  }
}
