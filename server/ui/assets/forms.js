// Form plumbing shared by the create, limits and record forms: reading typed values and
// showing the API's field errors next to the field they name.
import {el} from './dom.js';

// Clears every field error of `form` and its form-level message.
export function clearErrors(form) {
  for (const p of form.querySelectorAll('.field-error')) p.textContent = '';
  for (const c of form.querySelectorAll('[aria-invalid]')) c.removeAttribute('aria-invalid');
  const top = form.querySelector('.form-error');
  if (top) top.textContent = '';
}

// Shows `err` (an ApiError) next to the control whose data-field is err.field (an array
// index such as safety.safe_settings[1] goes to its list; a member inside a control's JSON,
// outcome.states[2].q_deg_s, goes to that control), else in the form's .form-error.
export function showError(form, err) {
  const path = (err.field || '').replace(/\[\d+\]$/, '');
  // The control of that path, else the first one under it ('outcome' -> 'outcome.ds').
  let target = null;
  if (path) {
    const controls = [...form.querySelectorAll('[data-field]')];
    target = controls.find(c => c.dataset.field === path) ||
             controls.find(c => c.dataset.field.startsWith(path + '.')) ||
             controls.find(c => path.startsWith(c.dataset.field + '[') || path.startsWith(c.dataset.field + '.')) ||
             null;
  }
  const text = `${err.message}${err.code ? ` (${err.code})` : ''}`;
  const slot = target && target.id ? form.querySelector(`#${CSS.escape(target.id + '-error')}`) : null;
  if (slot) {
    target.setAttribute('aria-invalid', 'true');
    slot.textContent = text;
    target.focus();
    return;
  }
  let top = form.querySelector('.form-error');
  if (!top) {
    top = el('p', {class: 'form-error', role: 'alert'});
    form.prepend(top);
  }
  top.textContent = text;
}

// A typed value from a text control: '' -> undefined (the server's default applies), numbers
// parsed (a non-number is sent as typed, so the server's own error explains it), lists split
// on commas, 'null' -> null.
export function readValue(control, kind) {
  const raw = control.value.trim();
  if (raw === '') return undefined;
  if (raw === 'null') return null;
  if (kind === 'array') {
    return raw.split(/[,\s]+/).filter(Boolean).map(s => (Number.isFinite(Number(s)) ? Number(s) : s));
  }
  if (kind === 'number' || kind === 'integer') {
    const n = Number(raw);
    return Number.isFinite(n) ? n : raw;
  }
  return raw;
}

// Sets a nested member: setPath(o, 'safety.epsilon', 0.1).
export function setPath(obj, path, value) {
  const keys = path.split('.');
  let o = obj;
  for (const k of keys.slice(0, -1)) o = (o[k] ??= {});
  o[keys[keys.length - 1]] = value;
}
