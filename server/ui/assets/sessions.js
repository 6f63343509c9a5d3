// The sessions list (filter by subject, paginated) and the create form, generated from
// GET /v1/model-types (each model type's schema, defaults, units and policies), for every type
// the server lists (ADMETS, aircraft).
import {request} from './api.js';
import {el, field, replace, table, fmtTime, announce} from './dom.js';
import {clearErrors, showError, readValue, setPath} from './forms.js';
import {policyWords} from './labels.js';

const PAGE_SIZE = 20;
// Members of a model type's description that are not create-form fields.
const NOT_FIELDS = new Set(['name', 'description', 'outcome', 'setting', 'safe_seed_settings', 'ask_state',
                            'policies', 'default_policy']);

export function renderSessions(main, {subject}) {
  const listSlot = el('div', {'aria-live': 'polite'});
  const createSlot = el('div');
  const filter = field({label: 'Subject', name: 'subject', value: subject,
                        hint: 'Exact subject id; empty lists every session.'});
  const filterForm = el('form', {class: 'inline-form', role: 'search', 'aria-label': 'Filter sessions'},
    filter.wrap,
    el('button', {type: 'submit'}, 'Filter'),
    el('button', {type: 'button', class: 'secondary', on: {click: () => { location.hash = '#/sessions'; }}}, 'Show all'));
  filterForm.addEventListener('submit', ev => {
    ev.preventDefault();
    const s = filter.control.value.trim();
    const target = s ? `#/sessions?subject=${encodeURIComponent(s)}` : '#/sessions';
    if (location.hash === target) loadPage(listSlot, subject, []);
    else location.hash = target;
  });
  replace(main,
    el('h1', {}, 'Sessions'),
    el('section', {class: 'card', 'aria-labelledby': 'list-title'},
      el('h2', {id: 'list-title'}, subject ? ['Sessions of subject ', el('q', {}, subject)] : 'All sessions'),
      filterForm, listSlot),
    el('section', {class: 'card', 'aria-labelledby': 'create-title'},
      el('h2', {id: 'create-title'}, 'New session'), createSlot));
  loadPage(listSlot, subject, []);
  renderCreateForm(createSlot, subject);
}

// `tokens`: the page tokens of the pages before this one (the last is this page's).
async function loadPage(slot, subject, tokens) {
  replace(slot, el('p', {class: 'muted'}, 'Loading…'));
  const q = new URLSearchParams({page_size: String(PAGE_SIZE)});
  if (subject) q.set('subject', subject);
  if (tokens.length) q.set('page_token', tokens[tokens.length - 1]);
  let page;
  try {
    page = await request('GET', `/v1/sessions?${q}`);
  } catch (e) {
    replace(slot, el('p', {class: 'error', role: 'alert'}, e.message));
    return;
  }
  const rows = page.items.map(s => [
    el('a', {href: `#/sessions/${s.id}`, class: 'subject', dataset: {sessionId: s.id}}, s.subject_id),
    s.name ?? '—', s.model_type, s.policy, el('span', {class: `state state-${s.state}`}, s.state),
    String(s.observation_count), fmtTime(s.created_at)]);
  const pageNumber = tokens.length + 1;
  const prev = el('button', {type: 'button', class: 'secondary', disabled: tokens.length === 0,
                             on: {click: () => loadPage(slot, subject, tokens.slice(0, -1))}}, 'Previous page');
  const next = el('button', {type: 'button', class: 'secondary', disabled: !page.next_page_token,
                             on: {click: () => loadPage(slot, subject, [...tokens, page.next_page_token])}}, 'Next page');
  replace(slot,
    rows.length ? table({caption: `Page ${pageNumber}`, className: 'sessions',
                         columns: ['Subject', 'Name', 'Model type', 'Policy', 'State', 'Observations', 'Created'],
                         rows, numeric: [5]})
                : el('p', {class: 'muted'}, subject ? 'No session for this subject yet.' : 'No sessions yet.'),
    el('div', {class: 'pager'}, prev, el('span', {class: 'muted'}, `Page ${pageNumber}`), next));
  announce(`Sessions page ${pageNumber}: ${rows.length} shown`);
}

function humanize(path) {
  return path.split('.').pop().replace(/_/g, ' ');
}

function kindOf(schema) {
  const types = Array.isArray(schema.type) ? schema.type : [schema.type];
  if (types.includes('array')) return 'array';
  if (types.includes('integer')) return 'integer';
  if (types.includes('number')) return 'number';
  return 'string';
}

// The leaves of a model type's description: [{path, schema, unit}], a leaf being an object with
// a `type`. Descends into plain objects and JSON Schema `properties`; a `unit` applies below it.
export function schemaLeaves(node, prefix = '', unit = undefined) {
  const out = [];
  const children = node.properties && typeof node.properties === 'object' ? node.properties : node;
  for (const [key, value] of Object.entries(children)) {
    if (!prefix && NOT_FIELDS.has(key)) continue;
    if (!value || typeof value !== 'object' || Array.isArray(value)) continue;
    const path = prefix ? `${prefix}.${key}` : key;
    if (typeof value.type === 'string' || Array.isArray(value.type)) {
      out.push({path, schema: value, unit: value.unit ?? (value.items && value.items.unit) ?? unit});
    } else {
      out.push(...schemaLeaves(value, path, value.unit ?? unit));
    }
  }
  return out;
}

function hintFor(schema) {
  const parts = [];
  if (schema.description) parts.push(schema.description);
  const range = [];
  if (schema.minimum !== undefined) range.push(`≥ ${schema.minimum}`);
  if (schema.exclusiveMinimum !== undefined) range.push(`> ${schema.exclusiveMinimum}`);
  if (schema.maximum !== undefined) range.push(`≤ ${schema.maximum}`);
  if (range.length) parts.push(range.join(', '));
  if ('default' in schema) parts.push(`default ${JSON.stringify(schema.default)}`);
  if (kindOf(schema) === 'array') parts.push('comma-separated');
  return parts.join('; ');
}

async function renderCreateForm(slot, subject) {
  let types;
  try {
    types = (await request('GET', '/v1/model-types')).items;
  } catch (e) {
    replace(slot, el('p', {class: 'error', role: 'alert'}, e.message));
    return;
  }
  const typeField = field({label: 'Model type', name: 'model_type', field: 'model_type',
                           options: types.map(t => ({value: t.name})), value: types[0]?.name});
  const fieldsSlot = el('div');
  const form = el('form', {id: 'create-session', novalidate: true, 'aria-labelledby': 'create-title'},
    typeField.wrap, fieldsSlot, el('button', {type: 'submit'}, 'Create session'));
  let controls = [];
  const build = () => {
    const type = types.find(t => t.name === typeField.control.value);
    controls = [];
    const fixed = [
      {path: 'subject_id', label: 'Subject id', required: true, value: subject,
       hint: 'The patient, animal or airframe (1 to 128 characters).'},
      {path: 'name', label: 'Session name', hint: 'Optional, unique per user: creating the same name again returns that session.'},
    ];
    const groups = new Map();
    const add = (group, node) => {
      if (!groups.has(group)) groups.set(group, []);
      groups.get(group).push(node);
    };
    for (const f of fixed) {
      const w = field({label: f.label, name: f.path, field: f.path, required: f.required,
                       value: f.value, hint: f.hint, autocomplete: 'off'});
      controls.push({path: f.path, kind: 'string', control: w.control});
      add('', w.wrap);
    }
    for (const leaf of schemaLeaves(type || {})) {
      const kind = kindOf(leaf.schema);
      const def = leaf.schema.default;
      const label = humanize(leaf.path) + (leaf.unit ? ` (${leaf.unit})` : '');
      // A member with an enum is a choice (its default preselected; '' sends nothing).
      const w = Array.isArray(leaf.schema.enum)
        ? field({label, name: leaf.path, field: leaf.path, hint: hintFor(leaf.schema), value: '',
                 options: [{value: '', label: def === undefined ? '(default)' : `(default: ${def})`},
                           ...leaf.schema.enum.map(v => ({value: v}))]})
        : field({label, name: leaf.path, field: leaf.path, hint: hintFor(leaf.schema),
                 inputmode: kind === 'number' ? 'decimal' : kind === 'integer' ? 'numeric' : undefined,
                 placeholder: def === undefined ? '' : Array.isArray(def) ? def.join(', ') : String(def)});
      controls.push({path: leaf.path, kind, control: w.control});
      add(leaf.path.includes('.') ? leaf.path.split('.')[0] : '', w.wrap);
    }
    const policies = type && Array.isArray(type.policies) ? type.policies : [];
    if (policies.length && !controls.some(c => c.path === 'policy')) {
      // The type's policies as the API lists them (GET /v1/model-types), its default first chosen.
      const w = field({label: 'Policy', name: 'policy', field: 'policy',
                       options: policies.map(p => ({value: p, label: policyWords(p)})),
                       value: type.default_policy || policies[0],
                       hint: `The rule that chooses each suggestion; default ${type.default_policy || policies[0]}.`});
      controls.push({path: 'policy', kind: 'string', control: w.control});
      add('', w.wrap);
    }
    const seed = field({label: 'Seed', name: 'seed', field: 'seed', inputmode: 'numeric',
                        hint: 'Optional; a random seed when empty.'});
    controls.push({path: 'seed', kind: 'integer', control: seed.control});
    add('', seed.wrap);
    replace(fieldsSlot, [...groups].map(([group, nodes]) => group
      ? el('fieldset', {}, el('legend', {}, group), el('div', {class: 'grid'}, nodes))
      : el('div', {class: 'grid'}, nodes)));
  };
  typeField.control.addEventListener('change', build);
  build();
  form.addEventListener('submit', async ev => {
    ev.preventDefault();
    clearErrors(form);
    const body = {model_type: typeField.control.value};
    for (const c of controls) {
      const v = readValue(c.control, c.kind);
      if (v !== undefined) setPath(body, c.path, v);
    }
    const button = form.querySelector('button[type=submit]');
    button.disabled = true;
    try {
      const s = await request('POST', '/v1/sessions', {json: body});
      announce(`Session created for subject ${s.subject_id}`);
      location.hash = `#/sessions/${s.id}`;
    } catch (e) {
      showError(form, e);
    } finally {
      button.disabled = false;
    }
  });
  replace(slot, form);
}
