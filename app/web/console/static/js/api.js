// The /v1 API from the page: the key lives in this tab's sessionStorage only and goes out as a Bearer header.
// No cookie is ever set, so no other site can make the browser send an authenticated request.

const KEY = "planetscope.api-key";

export const session = { info: null };

export function storedKey() {
  try {
    return window.sessionStorage.getItem(KEY);
  } catch (_) {
    return null;
  }
}

export function storeKey(key) {
  window.sessionStorage.setItem(KEY, key);
}

export function forgetKey() {
  window.sessionStorage.removeItem(KEY);
  session.info = null;
}

/** A failed answer: the HTTP status and the problem document (RFC 9457) when there is one. */
export class ApiError extends Error {
  constructor(status, problem) {
    super((problem && (problem.detail || problem.title)) || `HTTP ${status}`);
    this.status = status;
    this.problem = problem || {};
  }

  /** The {loc, msg} list of a validation problem (empty when it has none). */
  get errors() {
    return Array.isArray(this.problem.errors) ? this.problem.errors : [];
  }
}

function headers(extra) {
  const out = new Headers(extra || {});
  const key = storedKey();
  if (key) out.set("Authorization", `Bearer ${key}`);
  return out;
}

async function problemOf(response) {
  try {
    return await response.json();
  } catch (_) {
    return { detail: `${response.status} ${response.statusText}` };
  }
}

/** fetch a /v1 route; the parsed JSON, or an ApiError. ``body`` objects are sent as JSON. */
export async function api(path, { method = "GET", body, form, signal, accept = "application/json" } = {}) {
  const init = { method, headers: headers({ Accept: accept }), signal, credentials: "omit", cache: "no-store" };
  if (form) {
    init.body = form;                      // multipart; the browser sets the boundary
  } else if (body !== undefined) {
    init.headers.set("Content-Type", "application/json");
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (err) {
    if (err.name === "AbortError") throw err;
    throw new ApiError(0, { title: "No answer", detail: "the service did not answer; is it running?" });
  }
  if (!response.ok) throw new ApiError(response.status, await problemOf(response));
  if (response.status === 204) return null;
  const data = await response.json();
  Object.defineProperty(data, "_status", { value: response.status, enumerable: false });
  return data;
}

/** GET a file with the key and hand it to the browser as a download, under the name the service gives. */
export async function download(path, fallbackName) {
  const response = await fetch(path, { headers: headers(), credentials: "omit", cache: "no-store" });
  if (!response.ok) throw new ApiError(response.status, await problemOf(response));
  const blob = await response.blob();
  const name = filenameOf(response.headers.get("Content-Disposition")) || fallbackName;
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = name;
  a.hidden = true;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
  return name;
}

export function filenameOf(disposition) {
  if (!disposition) return null;
  const star = /filename\*\s*=\s*UTF-8''([^;]+)/i.exec(disposition);
  if (star) {
    try {
      return decodeURIComponent(star[1].trim());
    } catch (_) { /* fall through to the plain name */ }
  }
  const plain = /filename\s*=\s*"([^"]*)"/i.exec(disposition);
  return plain ? plain[1] : null;
}

export function hasScope(scope) {
  const scopes = (session.info && session.info.scopes) || [];
  return scopes.includes(scope) || scopes.includes("admin");
}

export function mayAsset(asset) {
  const assets = (session.info && session.info.assets) || [];
  return assets.includes("*") || assets.includes(asset);
}

export const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

/** Poll GET /v1/jobs/{id} until it ends; ``onProgress(job)`` after every answer. The last job. */
export async function followJob(jobId, onProgress, { intervalMs = 400, signal } = {}) {
  for (;;) {
    const job = await api(`/v1/jobs/${encodeURIComponent(jobId)}`, { signal });
    if (onProgress) onProgress(job);
    if (["done", "failed", "cancelled"].includes(job.status)) return job;
    await sleep(intervalMs);
  }
}

/** Every item of a cursor-paginated list route, up to ``max`` (for short lists, such as one asset's diagnoses;
 * the fleet is paged, sorted and counted by the service instead). */
export async function listAll(path, { max = 2000, signal } = {}) {
  const items = [];
  let cursor = null;
  do {
    const sep = path.includes("?") ? "&" : "?";
    const page = await api(cursor ? `${path}${sep}cursor=${encodeURIComponent(cursor)}` : path, { signal });
    items.push(...page.items);
    cursor = page.next_cursor;
  } while (cursor && items.length < max);
  return items;
}
