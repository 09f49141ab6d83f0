// The top-down map: one SVG element per object (class `object-shape`, `data-id`), robots'
// cameras with their view cones, a metric grid; pan by dragging, zoom with the wheel.
//
// Shapes live in a "world" group whose transform maps metres (map frame, y up) to pixels,
// so panning and zooming change one attribute. Labels live in screen space (text must not
// be mirrored or scaled) and are moved when the view changes.

import { colorForLabel } from './class_colors.js';
import {
  boundsOf, cameraFootprint, labelAnchor, objectOutline, polygonArea,
} from './geometry.js';
import { objectName, percent } from './format.js';

const SVG_NS = 'http://www.w3.org/2000/svg';

const MIN_SCALE_PX_PER_M = 2;
const MAX_SCALE_PX_PER_M = 5000;
const DEFAULT_SCALE_PX_PER_M = 120;
const FIT_MARGIN_PX = 48;
// A fitted view of a single small object would be absurdly zoomed in.
const MIN_FIT_EXTENT_M = 1;
const ZOOM_STEP = 1.4;
// A press that moves less than this is a click (select), not a drag (pan).
const CLICK_SLOP_PX = 5;
const GRID_MIN_SPACING_PX = 48;
// Labels of objects smaller than this on screen are left out unless selected or
// highlighted, so that a zoomed-out map stays readable.
const MIN_LABELLED_AREA_PX2 = 40;
// Label boxes for the overlap test, for the 11 px font of style.css.
const LABEL_CHAR_WIDTH_PX = 6.2;
const LABEL_LINE_HEIGHT_PX = 14;
// A robot whose last frame is older than this is drawn faded.
const ROBOT_STALE_S = 10;
const ROBOT_COLORS = ['#1d3557', '#6a040f', '#3a5a40', '#5a189a', '#7f5539'];

// Fill and outline opacity grow with the likelihood: doubtful objects look faint.
const FILL_OPACITY = { min: 0.08, span: 0.5 };
const STROKE_OPACITY = { min: 0.3, span: 0.7 };

function svgElement(tag, attributes = {}) {
  const element = document.createElementNS(SVG_NS, tag);
  for (const [name, value] of Object.entries(attributes)) element.setAttribute(name, value);
  return element;
}

function pointsAttribute(points) {
  return points.map((p) => `${p.x.toFixed(4)},${p.y.toFixed(4)}`).join(' ');
}

/** 1, 2 or 5 times a power of ten, at least `minimum`. */
function niceStep(minimum) {
  const power = 10 ** Math.floor(Math.log10(minimum));
  return [1, 2, 5, 10].map((m) => m * power).find((step) => step >= minimum);
}

export class MapView {
  #svg;
  #store;
  #onSelect;
  #scaleBar;
  #layers;
  #view = { centerX: 0, centerY: 0, scale: DEFAULT_SCALE_PX_PER_M };
  // Until the user pans or zooms, the view keeps every object in sight as the map grows.
  #followsContent = true;
  #shapeMode = 'footprint';
  #showLabels = true;
  #drawnById = new Map();
  #dirtyIds = new Set();
  #needsFullRedraw = false;
  #frameRequested = false;
  #robots = [];
  #robotLabels = [];
  #highlightedIds = new Set();
  #referenceIds = new Set();
  #selectedId = null;
  // Kept from the ResizeObserver: measuring the SVG for every label would force a layout each.
  #viewportSize = { width: 0, height: 0 };

  /** onSelect(id or null) is called when the user clicks an object or the background. */
  constructor({ svg, store, scaleBar, onSelect }) {
    this.#svg = svg;
    this.#store = store;
    this.#scaleBar = scaleBar;
    this.#onSelect = onSelect;
    this.#layers = this.#createLayers();
    store.addEventListener('reset', () => this.#scheduleFullRedraw());
    store.addEventListener('change', (event) => this.#scheduleRedraw(event.detail.id));
    this.#listenForPanAndZoom();
    const rect = svg.getBoundingClientRect();
    this.#viewportSize = { width: rect.width, height: rect.height };
    new ResizeObserver(([entry]) => {
      this.#viewportSize = { width: entry.contentRect.width, height: entry.contentRect.height };
      this.#onResize();
    }).observe(svg);
  }

  setShapeMode(mode) {
    this.#shapeMode = mode;
    this.#scheduleFullRedraw();
  }

  setLabelsVisible(visible) {
    this.#showLabels = visible;
    this.#layers.labels.toggleAttribute('hidden', !visible);
    this.#placeLabels();
  }

  /**
   * Ids of the objects a query matched (class `highlighted`) and of the objects they were
   * matched against, e.g. the box of "cup near box" (class `reference`, outlined only).
   * Empty sets remove the highlight.
   */
  setHighlighted(ids, referenceIds = []) {
    this.#highlightedIds = new Set([...ids].map(String));
    this.#referenceIds = new Set([...referenceIds].map(String).filter((id) => !this.#highlightedIds.has(id)));
    this.#svg.classList.toggle('has-highlight', this.#highlightedIds.size > 0);
    for (const [id, drawn] of this.#drawnById) this.#applyStateClasses(id, drawn);
    this.#placeLabels();
  }

  setSelected(id) {
    this.#selectedId = id === null ? null : String(id);
    for (const [drawnId, drawn] of this.#drawnById) this.#applyStateClasses(drawnId, drawn);
    this.#placeLabels();
  }

  /** RobotStats of the map (GET /v1/maps/{map} → robots). */
  setRobots(robots) {
    this.#robots = robots;
    this.#drawRobots();
    if (this.#followsContent) this.fit();
  }

  zoomIn() {
    this.#zoomAt(ZOOM_STEP, this.#screenCenter());
  }

  zoomOut() {
    this.#zoomAt(1 / ZOOM_STEP, this.#screenCenter());
  }

  /** Shows every object and robot, and follows the map again as it grows. */
  fit() {
    const points = [];
    for (const drawn of this.#drawnById.values()) points.push(...drawn.outline);
    for (const robot of this.#robots) {
      const camera = cameraFootprint(robot);
      if (camera) points.push(camera.position);
    }
    const bounds = boundsOf(points);
    const { width, height } = this.#size();
    if (bounds && width > 0 && height > 0) {
      const extentX = Math.max(bounds.maxX - bounds.minX, MIN_FIT_EXTENT_M);
      const extentY = Math.max(bounds.maxY - bounds.minY, MIN_FIT_EXTENT_M);
      this.#view.centerX = (bounds.minX + bounds.maxX) / 2;
      this.#view.centerY = (bounds.minY + bounds.maxY) / 2;
      this.#view.scale = this.#clampScale(Math.min(
        (width - 2 * FIT_MARGIN_PX) / extentX, (height - 2 * FIT_MARGIN_PX) / extentY));
    }
    this.#followsContent = true;
    this.#applyView();
  }

  // ---- layers and drawing ----

  #createLayers() {
    const world = svgElement('g', { class: 'world' });
    const layers = {
      world,
      grid: svgElement('g', { class: 'grid' }),
      objects: svgElement('g', { class: 'objects' }),
      robots: svgElement('g', { class: 'robots' }),
      labels: svgElement('g', { class: 'labels' }),
    };
    world.append(layers.grid, this.#createOriginMarker(), layers.objects, layers.robots);
    this.#svg.append(world, layers.labels);
    return layers;
  }

  #createOriginMarker() {
    const origin = svgElement('g', { class: 'origin' });
    const xAxis = svgElement('line', { class: 'axis-x', x1: 0, y1: 0, x2: 0.5, y2: 0 });
    const yAxis = svgElement('line', { class: 'axis-y', x1: 0, y1: 0, x2: 0, y2: 0.5 });
    const title = svgElement('title');
    title.textContent = 'Map origin: x axis red, y axis green (0.5 m each)';
    origin.append(title, xAxis, yAxis);
    return origin;
  }

  #scheduleRedraw(id) {
    this.#dirtyIds.add(id);
    this.#requestFrame();
  }

  #scheduleFullRedraw() {
    this.#needsFullRedraw = true;
    this.#requestFrame();
  }

  // Changes arrive in bursts (one frame changes many objects): draw once per animation frame.
  #requestFrame() {
    if (this.#frameRequested) return;
    this.#frameRequested = true;
    requestAnimationFrame(() => {
      this.#frameRequested = false;
      this.#flush();
    });
  }

  #flush() {
    if (this.#needsFullRedraw) {
      this.#needsFullRedraw = false;
      this.#dirtyIds = new Set([...this.#drawnById.keys(), ...this.#store.objects.map((o) => String(o.id))]);
    }
    if (this.#dirtyIds.size === 0) return;
    for (const id of this.#dirtyIds) {
      const object = this.#store.get(id);
      if (object) this.#drawObject(id, object);
      else this.#eraseObject(id);
    }
    this.#dirtyIds.clear();
    this.#orderBySize();
    if (this.#followsContent) this.fit();
    else this.#placeLabels();
  }

  #drawObject(id, object) {
    let drawn = this.#drawnById.get(id);
    if (!drawn) {
      const shape = svgElement('polygon', { class: 'object-shape', 'data-id': id });
      shape.append(svgElement('title'));
      const label = svgElement('text', { class: 'object-label', 'data-id': id });
      this.#layers.objects.append(shape);
      this.#layers.labels.append(label);
      drawn = { shape, label };
      this.#drawnById.set(id, drawn);
    }
    const outline = objectOutline(object, this.#shapeMode);
    const likelihood = object.likelihood?.value ?? 1;
    const color = colorForLabel(object.label);
    drawn.outline = outline;
    drawn.area = polygonArea(outline);
    drawn.anchor = labelAnchor(object, outline);
    drawn.shape.setAttribute('points', pointsAttribute(outline));
    drawn.shape.setAttribute('fill', color);
    drawn.shape.setAttribute('stroke', color);
    drawn.shape.setAttribute('fill-opacity', (FILL_OPACITY.min + FILL_OPACITY.span * likelihood).toFixed(3));
    drawn.shape.setAttribute('stroke-opacity', (STROKE_OPACITY.min + STROKE_OPACITY.span * likelihood).toFixed(3));
    drawn.shape.dataset.label = object.label;
    drawn.shape.classList.toggle('no-geometry', outline.length === 0);
    drawn.shape.classList.toggle('tentative', !object.confirmed);
    drawn.shape.firstChild.textContent =
      `${objectName(object)} · likelihood ${percent(likelihood)} · click for details`;
    drawn.label.textContent = objectName(object);
    this.#applyStateClasses(id, drawn);
  }

  #eraseObject(id) {
    const drawn = this.#drawnById.get(id);
    if (!drawn) return;
    drawn.shape.remove();
    drawn.label.remove();
    this.#drawnById.delete(id);
  }

  #applyStateClasses(id, drawn) {
    const highlighted = this.#highlightedIds.has(id);
    const reference = this.#referenceIds.has(id);
    const selected = this.#selectedId === id;
    for (const element of [drawn.shape, drawn.label]) {
      element.classList.toggle('highlighted', highlighted);
      element.classList.toggle('reference', reference);
      element.classList.toggle('selected', selected);
    }
  }

  // Large objects first, so a table never covers (and swallows clicks on) the cups on it.
  #orderBySize() {
    const byAreaDescending = [...this.#drawnById.values()].sort((a, b) => b.area - a.area);
    const current = [...this.#layers.objects.children];
    if (byAreaDescending.every((drawn, i) => current[i] === drawn.shape)) return;
    for (const drawn of byAreaDescending) this.#layers.objects.append(drawn.shape);
  }

  #drawRobots() {
    const layer = this.#layers.robots;
    layer.replaceChildren();
    for (const { label } of this.#robotLabels) label.remove();
    this.#robotLabels = [];
    const now = Date.now() / 1000;
    this.#robots.forEach((robot, index) => {
      const camera = cameraFootprint(robot);
      if (!camera) return;
      const color = ROBOT_COLORS[index % ROBOT_COLORS.length];
      const stale = now - robot.last_frame_unix_s > ROBOT_STALE_S;
      const group = svgElement('g', { class: `robot${stale ? ' stale' : ''}`, 'data-robot': robot.robot_id });
      const title = svgElement('title');
      title.textContent = `robot ${robot.robot_id}: camera of its last frame, looking along the cone ` +
        `(${robot.view_range_m} m range)`;
      group.append(
        title,
        svgElement('polygon', { class: 'view-cone', points: pointsAttribute(camera.cone), fill: color, stroke: color }),
        svgElement('line', {
          class: 'heading', stroke: color,
          x1: camera.position.x, y1: camera.position.y, x2: camera.heading.x, y2: camera.heading.y,
        }),
        svgElement('circle', { class: 'camera', cx: camera.position.x, cy: camera.position.y, r: 0.06, fill: color }),
      );
      layer.append(group);
      const label = svgElement('text', { class: 'robot-label', fill: color });
      label.textContent = robot.robot_id;
      this.#layers.labels.append(label);
      this.#robotLabels.push({ label, position: camera.position });
    });
    this.#placeLabels();
  }

  // ---- view transform ----

  #size() {
    return this.#viewportSize;
  }

  #screenCenter() {
    const { width, height } = this.#size();
    return { x: width / 2, y: height / 2 };
  }

  #clampScale(scale) {
    return Math.min(MAX_SCALE_PX_PER_M, Math.max(MIN_SCALE_PX_PER_M, scale));
  }

  #toScreen(point) {
    const { width, height } = this.#size();
    return {
      x: (point.x - this.#view.centerX) * this.#view.scale + width / 2,
      y: (this.#view.centerY - point.y) * this.#view.scale + height / 2,
    };
  }

  #toWorld(screenPoint) {
    const { width, height } = this.#size();
    return {
      x: (screenPoint.x - width / 2) / this.#view.scale + this.#view.centerX,
      y: this.#view.centerY - (screenPoint.y - height / 2) / this.#view.scale,
    };
  }

  #applyView() {
    const { width, height } = this.#size();
    const { centerX, centerY, scale } = this.#view;
    this.#layers.world.setAttribute('transform',
      `matrix(${scale} 0 0 ${-scale} ${width / 2 - centerX * scale} ${height / 2 + centerY * scale})`);
    this.#drawGrid();
    this.#placeLabels();
    this.#updateScaleBar();
  }

  #drawGrid() {
    const { width, height } = this.#size();
    const step = niceStep(GRID_MIN_SPACING_PX / this.#view.scale);
    const topLeft = this.#toWorld({ x: 0, y: 0 });
    const bottomRight = this.#toWorld({ x: width, y: height });
    const lines = [];
    for (let x = Math.ceil(topLeft.x / step) * step; x <= bottomRight.x; x += step) {
      lines.push(svgElement('line', {
        class: Math.abs(x) < step / 2 ? 'grid-zero' : '', x1: x, y1: bottomRight.y, x2: x, y2: topLeft.y,
      }));
    }
    for (let y = Math.ceil(bottomRight.y / step) * step; y <= topLeft.y; y += step) {
      lines.push(svgElement('line', {
        class: Math.abs(y) < step / 2 ? 'grid-zero' : '', x1: topLeft.x, y1: y, x2: bottomRight.x, y2: y,
      }));
    }
    this.#layers.grid.replaceChildren(...lines);
  }

  // Labels that would overlap are moved a line up or down, else left out (the shape's
  // tooltip still names it). Labels of highlighted or selected objects always show and are
  // placed first, then small objects, whose label has nowhere else to go.
  #placeLabels() {
    if (!this.#showLabels) return;
    const areaScale = this.#view.scale ** 2;
    const isImportant = (id) => this.#highlightedIds.has(id) || this.#referenceIds.has(id) || this.#selectedId === id;
    const candidates = [...this.#drawnById]
      .map(([id, drawn]) => ({ drawn, important: isImportant(id) }))
      .sort((a, b) => (b.important - a.important) || (a.drawn.area - b.drawn.area));
    const taken = [];
    for (const { drawn, important } of candidates) {
      const bigEnough = drawn.area * areaScale >= MIN_LABELLED_AREA_PX2;
      const spot = drawn.anchor && (important || bigEnough) ? this.#freeLabelSpot(drawn, taken, important) : null;
      drawn.label.toggleAttribute('hidden', !spot);
      if (!spot) continue;
      taken.push(spot);
      drawn.label.setAttribute('x', spot.x.toFixed(1));
      drawn.label.setAttribute('y', spot.y.toFixed(1));
    }
    for (const { label, position } of this.#robotLabels) {
      const screen = this.#toScreen(position);
      label.setAttribute('x', (screen.x + 10).toFixed(1));
      label.setAttribute('y', (screen.y - 10).toFixed(1));
    }
  }

  #freeLabelSpot(drawn, taken, important) {
    const anchor = this.#toScreen(drawn.anchor);
    const halfWidth = (drawn.label.textContent.length * LABEL_CHAR_WIDTH_PX) / 2;
    const halfHeight = LABEL_LINE_HEIGHT_PX / 2;
    const overlaps = (spot) => taken.some((other) => Math.abs(other.x - spot.x) < other.halfWidth + spot.halfWidth
      && Math.abs(other.y - spot.y) < other.halfHeight + spot.halfHeight);
    const spots = [0, -LABEL_LINE_HEIGHT_PX, LABEL_LINE_HEIGHT_PX].map((dy) => ({
      x: anchor.x, y: anchor.y + dy, halfWidth, halfHeight,
    }));
    return spots.find((spot) => !overlaps(spot)) ?? (important ? spots[0] : null);
  }

  #updateScaleBar() {
    if (!this.#scaleBar) return;
    const metres = niceStep(80 / this.#view.scale);
    this.#scaleBar.style.width = `${metres * this.#view.scale}px`;
    this.#scaleBar.firstElementChild.textContent = metres >= 1 ? `${metres} m` : `${Math.round(metres * 100)} cm`;
  }

  #onResize() {
    if (this.#followsContent) this.fit();
    else this.#applyView();
  }

  #zoomAt(factor, screenPoint) {
    const anchor = this.#toWorld(screenPoint);
    this.#view.scale = this.#clampScale(this.#view.scale * factor);
    // Keep the world point under the cursor where it was.
    const moved = this.#toWorld(screenPoint);
    this.#view.centerX += anchor.x - moved.x;
    this.#view.centerY += anchor.y - moved.y;
    this.#followsContent = false;
    this.#applyView();
  }

  // ---- pointer input ----

  #listenForPanAndZoom() {
    let press = null;
    this.#svg.addEventListener('pointerdown', (event) => {
      if (event.button !== 0) return;
      press = { x: event.clientX, y: event.clientY, dragging: false, target: event.target };
      this.#svg.setPointerCapture(event.pointerId);
    });
    this.#svg.addEventListener('pointermove', (event) => {
      if (!press) return;
      const dx = event.clientX - press.x;
      const dy = event.clientY - press.y;
      if (!press.dragging && Math.hypot(dx, dy) < CLICK_SLOP_PX) return;
      press.dragging = true;
      this.#svg.classList.add('panning');
      this.#view.centerX -= dx / this.#view.scale;
      this.#view.centerY += dy / this.#view.scale;
      press.x = event.clientX;
      press.y = event.clientY;
      this.#followsContent = false;
      this.#applyView();
    });
    const release = (event) => {
      if (!press) return;
      const wasClick = !press.dragging && event.type === 'pointerup';
      const shape = press.target.closest?.('.object-shape');
      press = null;
      this.#svg.classList.remove('panning');
      if (wasClick) this.#onSelect(shape ? shape.dataset.id : null);
    };
    this.#svg.addEventListener('pointerup', release);
    this.#svg.addEventListener('pointercancel', release);
    this.#svg.addEventListener('wheel', (event) => {
      event.preventDefault();
      const rect = this.#svg.getBoundingClientRect();
      // deltaY is about 100 per notch of a mouse wheel; touchpads send many small ones.
      const factor = Math.exp(-event.deltaY * 0.002);
      this.#zoomAt(factor, { x: event.clientX - rect.left, y: event.clientY - rect.top });
    }, { passive: false });
  }
}
