// DOM helpers. Every string becomes a text node (never HTML): a subject id such as
// `<img src=x onerror=alert(1)>` is shown as those characters; nothing here parses HTML.

const SVG_NS = 'http://www.w3.org/2000/svg';

function build(node, attrs, children) {
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'on') {
      for (const [type, fn] of Object.entries(v)) node.addEventListener(type, fn);
    } else if (k === 'dataset') {
      for (const [dk, dv] of Object.entries(v)) node.dataset[dk] = String(dv);
    } else if (k === 'text') {
      node.textContent = String(v);
    } else {
      node.setAttribute(k, v === true ? '' : String(v));
    }
  }
  append(node, children);
  return node;
}

// Appends children: nodes as they are, strings and numbers as text, arrays flattened, null skipped.
export function append(node, children) {
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

// el('p', {class: 'x'}, 'text', child, ...)
export function el(tag, attrs, ...children) {
  return build(document.createElement(tag), attrs, children);
}

export function svg(tag, attrs, ...children) {
  return build(document.createElementNS(SVG_NS, tag), attrs, children);
}

export function clear(node) {
  while (node.firstChild) node.removeChild(node.firstChild);
  return node;
}

export function replace(node, ...children) {
  return append(clear(node), children);
}

// Tells screen readers what just happened (the page's polite live region).
export function announce(message) {
  const region = document.getElementById('announce');
  if (region) region.textContent = String(message);
}

let nextId = 0;
export function uid(prefix) {
  nextId += 1;
  return `${prefix}-${nextId}`;
}

// A labelled form control with a slot for the API's error about it (aria-describedby).
// `field` is the API's JSON path ("safety.epsilon"); errors for it are shown in the slot.
// type 'textarea': a multi-line control of `rows` lines.
export function field({label, name, field, type = 'text', value = '', placeholder, hint,
                       required = false, options, inputmode, autocomplete, rows = 4}) {
  const id = uid('f');
  const errorId = `${id}-error`;
  const hintId = hint ? `${id}-hint` : null;
  let control;
  if (options) {
    control = el('select', {id, name}, options.map(o => {
      const opt = el('option', {value: o.value}, o.label ?? o.value);
      if (String(o.value) === String(value)) opt.selected = true;
      return opt;
    }));
  } else if (type === 'textarea') {
    control = el('textarea', {id, name, rows, placeholder, spellcheck: 'false',
                              required: required || undefined});
    control.value = value === null || value === undefined ? '' : String(value);
  } else {
    control = el('input', {id, name, type, placeholder, inputmode, autocomplete,
                           required: required || undefined});
    control.value = value === null || value === undefined ? '' : String(value);
  }
  control.setAttribute('aria-describedby', [hintId, errorId].filter(Boolean).join(' '));
  if (field) control.dataset.field = field;
  const error = el('p', {id: errorId, class: 'field-error', dataset: {errorFor: field || name}});
  const wrap = el('div', {class: 'field'},
    el('label', {for: id}, label, required ? el('span', {class: 'req', 'aria-hidden': 'true'}, ' *') : null),
    control,
    hint ? el('p', {id: hintId, class: 'hint'}, hint) : null,
    error);
  return {wrap, control, error};
}

export function fmtNumber(x, digits = 3) {
  if (x === null || x === undefined) return '—';
  if (typeof x !== 'number' || !Number.isFinite(x)) return String(x);
  return x.toFixed(digits);
}

// Amplitudes: grid values such as 0.15000000000000002 shown as 0.15.
export function fmtAmp(x) {
  if (x === null || x === undefined) return '—';
  return String(Math.round(x * 1e6) / 1e6);
}

export function fmtPercent(p) {
  if (p === null || p === undefined || !Number.isFinite(p)) return '—';
  return `${(100 * p).toFixed(1)} %`;
}

export function fmtTime(iso) {
  if (!iso) return '—';
  return String(iso).replace('T', ' ').replace(/\.\d+Z$/, ' UTC').replace(/Z$/, ' UTC');
}

// A table with a caption, header row and body rows (arrays of cells: strings or nodes).
export function table({caption, columns, rows, className, numeric = []}) {
  return el('div', {class: 'table-wrap'},
    el('table', {class: className},
      caption ? el('caption', {}, caption) : null,
      el('thead', {}, el('tr', {}, columns.map(c => el('th', {scope: 'col'}, c)))),
      el('tbody', {}, rows.map(r => el('tr', {}, r.map((cell, i) =>
        el('td', {class: numeric.includes(i) ? 'num' : undefined}, cell)))))));
}
