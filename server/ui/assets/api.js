// The console's one door to the API: same origin, bearer token from sessionStorage (never in a
// URL, never in localStorage or a cookie), JSON in and out, errors in the API's one shape.

const TOKEN_KEY = 'safetune.token';

export const token = {
  get: () => sessionStorage.getItem(TOKEN_KEY),
  set: value => sessionStorage.setItem(TOKEN_KEY, value),
  clear: () => sessionStorage.removeItem(TOKEN_KEY),
};

// An error answer: {status, code, message, field, details, requestId}.
export class ApiError extends Error {
  constructor(status, body) {
    const e = (body && typeof body === 'object' && body.error) || {};
    super(e.message || (typeof body === 'string' && body) || `HTTP ${status}`);
    this.status = status;
    this.code = e.code || 'http_' + status;
    this.field = e.field || '';
    this.details = e.details || null;
    this.requestId = e.request_id || '';
  }
}

// Called when the API answers 401 (expired, revoked or wrong token): app.js signs out.
let onUnauthorized = () => {};
export function setUnauthorizedHandler(fn) { onUnauthorized = fn; }

// request('POST', '/v1/sessions', {json: {...}}) -> parsed JSON (or text for text/plain).
// Options: json (a body sent as application/json), csv (a text/csv body), headers.
export async function request(method, path, {json, csv, headers = {}, tokenOverride} = {}) {
  const bearer = tokenOverride ?? token.get();
  const h = {'Accept': 'application/json', ...headers};
  if (bearer) h['Authorization'] = `Bearer ${bearer}`;
  let body;
  if (json !== undefined) {
    h['Content-Type'] = 'application/json';
    body = JSON.stringify(json);
  } else if (csv !== undefined) {
    h['Content-Type'] = 'text/csv';
    body = csv;
  }
  let response;
  try {
    response = await fetch(path, {method, headers: h, body, cache: 'no-store',
                                  credentials: 'omit', redirect: 'error'});
  } catch (e) {
    throw new ApiError(0, {error: {code: 'network', message: `the server cannot be reached (${e.message})`}});
  }
  const type = response.headers.get('Content-Type') || '';
  const data = type.startsWith('application/json') ? await response.json() : await response.text();
  if (!response.ok) {
    const err = new ApiError(response.status, data);
    if (response.status === 401 && tokenOverride === undefined) onUnauthorized(err);
    throw err;
  }
  return data;
}

// Every item of a paginated list (at most `limit` items).
export async function listAll(path, limit = 2000) {
  const items = [];
  let pageToken = null;
  do {
    const sep = path.includes('?') ? '&' : '?';
    const url = `${path}${sep}page_size=200` + (pageToken ? `&page_token=${encodeURIComponent(pageToken)}` : '');
    const page = await request('GET', url);
    items.push(...page.items);
    pageToken = page.next_page_token;
  } while (pageToken && items.length < limit);
  return items;
}

// A fresh Idempotency-Key (128 random bits, hex): one per form, so a double click or a retry
// of the same form records once. crypto.getRandomValues works on plain-HTTP origins too.
export function idempotencyKey() {
  const bytes = new Uint8Array(16);
  crypto.getRandomValues(bytes);
  return 'ui-' + Array.from(bytes, b => b.toString(16).padStart(2, '0')).join('');
}

export const sessionPath = id => `/v1/sessions/${encodeURIComponent(id)}`;
