// semmapd's HTTP/JSON API (docs/HTTP.md). Bodies are protobuf's JSON mapping of the
// semmap.v1 messages: lower_snake_case fields, 64-bit integers as strings.
//
// Paths are relative to the page, so the dashboard also works behind a reverse proxy that
// serves semmapd under a prefix.

/** A failed call: the HTTP status (0 = no answer) and the server's own message. */
export class ApiError extends Error {
  constructor(httpStatus, message) {
    super(message);
    this.name = 'ApiError';
    this.httpStatus = httpStatus;
  }
}

/** Every representation, the point cloud included (the default leaves the cloud out). */
export const ALL_REPRESENTATIONS = [
  'polygon', 'obb', 'centroids', 'z_range', 'likelihood', 'point_cloud',
];

function buildUrl(path, params = {}) {
  const url = new URL(path, window.location.href);
  for (const [name, value] of Object.entries(params)) {
    if (value !== undefined && value !== null && value !== '') {
      url.searchParams.set(name, String(value));
    }
  }
  return url;
}

// A server with access control (docs/HTTP.md) wants a bearer token. It is
// asked for once when the server refuses a call, and kept for the browser tab.
const TOKEN_KEY = 'semmap.token';

function storedToken() {
  return window.sessionStorage.getItem(TOKEN_KEY) ?? '';
}

// One prompt at a time, shared by the calls refused meanwhile; resolves to
// whether a token was entered.
let tokenPrompt = null;
function askForToken(reason) {
  if (!tokenPrompt) {
    tokenPrompt = new Promise((resolve) => {
      const entered = (window.prompt(`${reason}\n\nThis semmapd needs an access token. Token:`) ?? '').trim();
      if (entered) window.sessionStorage.setItem(TOKEN_KEY, entered);
      resolve(Boolean(entered));
    }).finally(() => {
      tokenPrompt = null;
    });
  }
  return tokenPrompt;
}

async function getJson(path, params, mayAskForToken = true, body = undefined) {
  const url = buildUrl(path, params);
  const headers = { Accept: 'application/json' };
  const sentToken = storedToken();
  if (sentToken) headers.Authorization = `Bearer ${sentToken}`;
  const request = { headers };
  if (body !== undefined) {
    request.method = 'POST';
    request.body = JSON.stringify(body);
    headers['Content-Type'] = 'application/json';
  }
  let response;
  try {
    response = await fetch(url, request);
  } catch (networkError) {
    throw new ApiError(0, `semmapd does not answer (${networkError.message})`);
  }
  const answer = await response.json().catch(() => null);
  if (!response.ok) {
    // The server's error body: {"error": {"code", "status", "message"}}.
    const message = answer?.error?.message ?? `HTTP ${response.status} from ${url.pathname}`;
    // Calls sent before a token was entered come back refused too: they try
    // the new token rather than asking again.
    if (response.status === 401 && mayAskForToken &&
        (storedToken() !== sentToken || (await askForToken(message)))) {
      return getJson(path, params, false, body);
    }
    throw new ApiError(response.status, message);
  }
  if (answer === null) {
    throw new ApiError(response.status, `${url.pathname} did not answer JSON`);
  }
  return answer;
}

function mapPath(map) {
  return `v1/maps/${encodeURIComponent(map)}`;
}

/** ListMapsResponse: {maps: [MapInfo]}. */
export function listMaps() {
  return getJson('v1/maps');
}

/** MapInfo, with robots[] (each robot's last camera pose, field of view and range). */
export function getMap(map) {
  return getJson(mapPath(map));
}

/** ListObjectsResponse: {objects, map_version}. params: label, min_likelihood, ... */
export function listObjects(map, params = {}) {
  return getJson(`${mapPath(map)}/objects`, params);
}

/** One Object with the chosen representations. */
export function getObject(map, id, representations = ALL_REPRESENTATIONS) {
  return getJson(`${mapPath(map)}/objects/${encodeURIComponent(id)}`, {
    representations: representations.join(','),
  });
}

/** PairsResponse for "label near to within withinM". */
export function near(map, { label, to, withinM }) {
  return getJson(`${mapPath(map)}/near`, { label, to, within: withinM });
}

/** PairsResponse for "label on support" (support: a label or an object id). */
export function on(map, { label, support }) {
  return getJson(`${mapPath(map)}/on`, { label, support });
}

/**
 * The Server-Sent Events stream of the map's ChangeEvents after a map version: of the
 * confirmed map, or of every object with includeTentative.
 */
export function eventsUrl(map, afterVersion, includeTentative = false) {
  // EventSource cannot send headers: the token goes as a parameter.
  return buildUrl(`${mapPath(map)}/events`, {
    after_version: afterVersion,
    include_tentative: includeTentative ? 'true' : undefined,
    access_token: storedToken(),
  }).href;
}

/** ListSubscriptionsResponse: {subscriptions: [Subscription]} (the map's standing queries). */
export function listSubscriptions(map) {
  return getJson(`${mapPath(map)}/subscriptions`);
}

/**
 * Creates subscription `name` of `query` (a StandingQuery: {relation, subject, reference,
 * within_m}), or finds it if it exists with the same query. Answers the Subscription.
 */
export function createSubscription(map, name, query) {
  return getJson(`${mapPath(map)}/subscriptions`, {}, true, { name, query });
}

/**
 * The Server-Sent Events of a subscription (events inside, enter, exit, synced), starting
 * with what satisfies it now.
 */
export function subscriptionEventsUrl(map, name) {
  return buildUrl(`${mapPath(map)}/subscriptions/${encodeURIComponent(name)}/events`, {
    inside: 'true',
    access_token: storedToken(),
  }).href;
}
