// A session's audit trail (GET /v1/sessions/{id}/audit): who did what, when, under which
// request id, newest first. Every value is text (dom.js); nothing is parsed as HTML. Reads of
// the session's data are in the trail too (each view of this page adds some), so "Changes
// only" (changes_only=true, the default) leaves them out.
import {listAll, sessionPath} from './api.js';
import {el, replace, table, fmtTime, fmtAmp, announce} from './dom.js';
import {auditActionWords, isReadAction} from './labels.js';

const PAGE_SIZE = 50;
const MAX_ROWS = 2000;
const auditGenerations = new WeakMap();

function changeWords(before, after) {
  const keys = [...new Set([...Object.keys(before || {}), ...Object.keys(after || {})])];
  const changed = keys.filter(k => JSON.stringify((before || {})[k]) !== JSON.stringify((after || {})[k]));
  if (!changed.length) return 'no change';
  return changed.map(k => `${k} ${JSON.stringify((before || {})[k] ?? null)} → ${JSON.stringify((after || {})[k] ?? null)}`).join('; ');
}

function settingWords(setting) {
  if (!setting || typeof setting !== 'object') return '';
  if (setting.amplitude !== undefined) return `${fmtAmp(setting.amplitude)} V`;
  if (Array.isArray(setting.steps)) return `${setting.steps.length} held actions`;
  return JSON.stringify(setting);
}

// The row's detail in words (the stored JSON for anything else).
export function detailWords(row) {
  const d = row.detail;
  if (d === null || d === undefined) return '—';
  switch (row.action) {
    case 'session.create':
      return `model type ${d.model_type}, subject ${d.subject_id}`;
    case 'session.patch':
      return changeWords(d.before, d.after);
    case 'observation.create':
      return `#${d.seq}, ${d.status}`;
    case 'suggestion.create':
      return [`#${d.seq}`, settingWords(d.setting), d.policy ? `policy ${d.policy}` : ''].filter(Boolean).join(', ');
    default:
      if (d.query) return Object.entries(d.query).map(([k, v]) => `${k}=${v}`).join(' ');
      return JSON.stringify(d);
  }
}

// Renders the trail into `slot`, newest first, PAGE_SIZE rows a page (`pageIndex` 0: the
// newest). "Changes only" (the default) asks the server for the rows that changed something
// (changes_only=true); otherwise every read is listed too (the first MAX_ROWS).
export async function renderAuditTrail(slot, sessionId, {pageIndex = 0, changesOnly = true} = {}) {
  // A later render (the page refreshed meanwhile) wins over an earlier one still loading.
  const generation = (auditGenerations.get(slot) || 0) + 1;
  auditGenerations.set(slot, generation);
  let rows;
  try {
    rows = await listAll(`${sessionPath(sessionId)}/audit` + (changesOnly ? '?changes_only=true' : ''), MAX_ROWS);
  } catch (e) {
    if (auditGenerations.get(slot) === generation) {
      replace(slot, el('p', {class: 'error', role: 'alert'}, `The audit trail cannot be read: ${e.message}`));
    }
    return;
  }
  if (auditGenerations.get(slot) !== generation) return;
  rows.reverse();
  const pages = Math.max(1, Math.ceil(rows.length / PAGE_SIZE));
  const index = Math.min(pageIndex, pages - 1);
  const shown = rows.slice(index * PAGE_SIZE, (index + 1) * PAGE_SIZE);
  const cells = shown.map(r => [
    String(r.id), fmtTime(r.at), r.principal ? (r.principal.name ?? `principal ${r.principal.id}`) : '—',
    el('span', {class: 'audit-action', dataset: {action: r.action}}, auditActionWords(r.action), ' ',
       el('code', {}, r.action)),
    r.resource ?? '—', detailWords(r), el('code', {}, r.request_id ?? '—')]);
  const toggle = el('input', {type: 'checkbox', id: `audit-changes-${sessionId}`, name: 'changes_only', checked: changesOnly});
  toggle.addEventListener('change', () => renderAuditTrail(slot, sessionId, {changesOnly: toggle.checked}));
  const go = i => renderAuditTrail(slot, sessionId, {pageIndex: i, changesOnly});
  const newer = el('button', {type: 'button', class: 'secondary', disabled: index === 0,
                              on: {click: () => go(index - 1)}}, 'Newer audit rows');
  const older = el('button', {type: 'button', class: 'secondary', disabled: index >= pages - 1,
                              on: {click: () => go(index + 1)}}, 'Older audit rows');
  replace(slot,
    el('p', {class: 'hint'}, 'The append-only log of everything done to this session: who, when, and the request id ' +
      '(X-Request-Id) to find it in the server log. Every read of its data is logged too (this view\'s included).'),
    el('label', {class: 'check', for: toggle.id}, toggle, ' Changes only (leave the reads out)'),
    cells.length
      ? table({caption: `${rows.length} audit rows${rows.length >= MAX_ROWS ? ` (the first ${MAX_ROWS} written; later ones exist)` : ''}, newest first` +
                        (pages > 1 ? ` · page ${index + 1} of ${pages}` : ''),
               className: 'audit-table', columns: ['#', 'When', 'Who', 'Action', 'Resource', 'Detail', 'Request id'],
               rows: cells, numeric: [0]})
      : el('p', {class: 'muted'}, 'Nothing in the audit trail yet.'),
    pages > 1 ? el('div', {class: 'pager'}, newer, el('span', {class: 'muted'}, `Page ${index + 1} of ${pages}`), older) : null);
  if (pageIndex) announce(`Audit page ${index + 1} of ${pages}`);
}
