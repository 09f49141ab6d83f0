// The dashboard's copy of one map's confirmed objects (and tentative ones when
// includeTentative): loaded whole, then kept current by change events. Views subscribe to its events instead of talking to the server themselves.
//
// Events dispatched:
//   'reset'   every object replaced (a new map, or a reload after a lost event history)
//   'change'  detail: {kind: 'CREATED'|'UPDATED'|'REMOVED', id, object}

/** Map versions are uint64 sent as strings; BigInt compares them without rounding. */
export function parseVersion(text) {
  return BigInt(text || '0');
}

export class ObjectStore extends EventTarget {
  /** Whether tentative objects are kept (shown faded) or left out, as ListObjects does by default. */
  includeTentative = false;
  #objectsById = new Map();
  #completeVersion = 0n;
  #removedIds = new Set();

  /** Every object, ascending by id (the server's order). */
  get objects() {
    return [...this.#objectsById.values()];
  }

  get size() {
    return this.#objectsById.size;
  }

  /** The newest map version whose changes have all been applied. */
  get completeVersion() {
    return this.#completeVersion;
  }

  get(id) {
    return this.#objectsById.get(String(id));
  }

  has(id) {
    return this.#objectsById.has(String(id));
  }

  /** Whether an object was here and a REMOVED event took it away. */
  wasRemoved(id) {
    return this.#removedIds.has(String(id));
  }

  /** Distinct labels of the current objects, sorted. */
  labels() {
    return [...new Set(this.objects.map((object) => object.label))].sort();
  }

  /** Replaces everything with a ListObjectsResponse. */
  reset(objects, mapVersion) {
    this.#objectsById = new Map(objects.map((object) => [String(object.id), object]));
    this.#removedIds = new Set();
    this.#completeVersion = parseVersion(mapVersion);
    this.dispatchEvent(new Event('reset'));
  }

  /**
   * Applies one ChangeEvent. Events of versions already complete are dropped: after a
   * reconnection the server may replay what was received before, and applying it again
   * would briefly bring back removed objects.
   */
  applyChange(changeEvent) {
    if (parseVersion(changeEvent.map_version) <= this.#completeVersion) {
      return false;
    }
    const id = String(changeEvent.object_id);
    // The stream was asked for the same objects as the load (include_tentative).
    const kind = changeEvent.kind;
    if (kind === 'REMOVED') {
      this.#objectsById.delete(id);
      this.#removedIds.add(id);
    } else {
      this.#objectsById.set(id, changeEvent.object);
    }
    this.dispatchEvent(new CustomEvent('change', {
      detail: { kind, id, object: changeEvent.object },
    }));
    return true;
  }

  /** The server names a version (the SSE id) once all of its events have been sent. */
  markComplete(mapVersion) {
    const version = parseVersion(mapVersion);
    if (version > this.#completeVersion) {
      this.#completeVersion = version;
    }
  }
}
