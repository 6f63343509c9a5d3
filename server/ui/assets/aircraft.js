// The aircraft session view: the state traces flown, per sphere dimension, against the sphere
// of safety (its centre, the reference trim, and its L1 radius along each axis; the session's
// `derived` member), the L1 distance to the sphere over time, the pending suggestion's control
// steps and predicted return, and the ask (with the current state) and record forms.
//
// Hand-made SVG, as the ADMETS chart (plot.js says why): small multiples, one per dimension,
// every mark with a <title>, colours from the Okabe-Ito palette, and the same numbers as a table.
import {el, svg, field, table, uid, fmtNumber, fmtPercent, fmtTime} from './dom.js';
import {bindingWords, policyWords} from './labels.js';

export const SPHERE_DIMS = [
  ['tas_fps', 'True airspeed', 'ft/s'], ['alpha_deg', 'Angle of attack α', 'deg'],
  ['beta_deg', 'Sideslip β', 'deg'], ['p_deg_s', 'Roll rate p', 'deg/s'], ['q_deg_s', 'Pitch rate q', 'deg/s'],
  ['r_deg_s', 'Yaw rate r', 'deg/s'], ['phi_deg', 'Bank φ', 'deg'], ['theta_deg', 'Pitch θ', 'deg'],
  ['altitude_ft', 'Altitude', 'ft'],
];
export const CONTROLS = [
  ['elevator_deg', 'Elevator', 'deg'], ['aileron_deg', 'Aileron', 'deg'], ['rudder_deg', 'Rudder', 'deg'],
  ['throttle_pct', 'Throttle', '%'],
];

const COLOR = {trace: '#0072B2', bound: '#009E73', centre: '#4D4D4D', adverse: '#D55E00', predicted: '#000000',
               hard: '#D55E00', grid: '#D9D9D9', axis: '#1A1A1A'};
const W = 360;
const H = 190;
const M = {left: 58, right: 12, top: 26, bottom: 34};

// Σ_d |x_d − c_d| / r_d over the nine dimensions: <= 1 inside the sphere (derived.sphere.norm l1).
export function l1Distance(state, sphere) {
  return SPHERE_DIMS.reduce((s, [k]) => s + Math.abs(state[k] - sphere.centre[k]) / sphere.radius[k], 0);
}

// The flown states in time order: [{t, seq, status, state}], each told observation's x_t .. x_{t+T}
// following the one before (T held actions of hold_seconds each).
export function flownPoints(observations, holdSeconds) {
  const points = [];
  let t0 = 0;
  for (const o of observations) {
    const states = o.outcome && Array.isArray(o.outcome.states) ? o.outcome.states : null;
    if (!states) continue;
    states.forEach((s, j) => points.push({t: t0 + j * holdSeconds, seq: o.seq, status: o.status, state: s}));
    t0 += (states.length - 1) * holdSeconds;
  }
  return points;
}

function linear([d0, d1], [r0, r1]) {
  const k = d1 === d0 ? 0 : (r1 - r0) / (d1 - d0);
  return v => r0 + (v - d0) * k;
}

function ticks(lo, hi, count) {
  const raw = (hi - lo) / Math.max(1, count);
  const mag = 10 ** Math.floor(Math.log10(raw || 1));
  const f = raw / mag;
  const step = (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * mag;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.round(v / step) * step);
  return out;
}

// One panel: the trace of `values` over `ts`, the band [lo, hi], a centre line, optional hard
// limit and a predicted point with its band.
function panel({title, unit, ts, values, statuses, lo, hi, centre, hard, predicted, cls}) {
  const titleId = uid('trace');
  const finite = values.filter(Number.isFinite);
  const extra = predicted ? [predicted.mean - predicted.band, predicted.mean + predicted.band] : [];
  let yLo = Math.min(lo, ...finite, ...extra, hard ?? Infinity);
  let yHi = Math.max(hi, ...finite, ...extra, hard ?? -Infinity);
  const pad = 0.06 * (yHi - yLo || 1);
  yLo -= pad;
  yHi += pad;
  const tMax = Math.max(predicted ? predicted.t : 0, ...ts, 0.2);
  const x = linear([0, tMax], [M.left, W - M.right]);
  const y = linear([yLo, yHi], [H - M.bottom, M.top]);
  const axes = svg('g', {class: 'axes'});
  for (const v of ticks(yLo, yHi, 4)) {
    axes.append(svg('line', {x1: M.left, x2: W - M.right, y1: y(v), y2: y(v), stroke: COLOR.grid}));
    axes.append(svg('text', {x: M.left - 5, y: y(v) + 4, 'text-anchor': 'end', class: 'tick'}, fmtNumber(v, Math.abs(v) >= 100 ? 0 : 1)));
  }
  for (const v of ticks(0, tMax, 5)) {
    axes.append(svg('text', {x: x(v), y: H - M.bottom + 15, 'text-anchor': 'middle', class: 'tick'}, fmtNumber(v, 1)));
  }
  axes.append(svg('line', {x1: M.left, x2: W - M.right, y1: H - M.bottom, y2: H - M.bottom, stroke: COLOR.axis}));
  axes.append(svg('line', {x1: M.left, x2: M.left, y1: M.top, y2: H - M.bottom, stroke: COLOR.axis}));
  axes.append(svg('text', {x: (M.left + W - M.right) / 2, y: H - 4, 'text-anchor': 'middle', class: 'axis-label'}, 'time (s)'));
  const band = svg('rect', {class: 'bound', x: M.left, width: W - M.right - M.left, y: y(hi), height: Math.max(0, y(lo) - y(hi)),
                            fill: COLOR.bound, 'fill-opacity': 0.16, stroke: COLOR.bound, 'stroke-dasharray': '4 3',
                            dataset: {lo, hi}},
                   svg('title', {}, `within ${fmtNumber(lo, 2)} … ${fmtNumber(hi, 2)} ${unit}`));
  const centreLine = Number.isFinite(centre)
    ? svg('line', {class: 'centre', x1: M.left, x2: W - M.right, y1: y(centre), y2: y(centre), stroke: COLOR.centre,
                   'stroke-dasharray': '2 3'}, svg('title', {}, `centre (trim) ${fmtNumber(centre, 2)} ${unit}`))
    : null;
  const hardLine = Number.isFinite(hard)
    ? svg('line', {class: 'hard-limit', x1: M.left, x2: W - M.right, y1: y(hard), y2: y(hard), stroke: COLOR.hard,
                   'stroke-width': 2.5}, svg('title', {}, `hard limit ${fmtNumber(hard, 1)} ${unit}`))
    : null;
  const pts = ts.map((t, i) => [t, values[i]]).filter(([, v]) => Number.isFinite(v));
  const line = pts.length > 1
    ? svg('polyline', {points: pts.map(([t, v]) => `${x(t).toFixed(2)},${y(v).toFixed(2)}`).join(' '),
                       fill: 'none', stroke: COLOR.trace, 'stroke-width': 2})
    : null;
  const marks = ts.map((t, i) => Number.isFinite(values[i])
    ? svg('circle', {class: `state-point status-${statuses[i]}`, cx: x(t), cy: y(values[i]), r: 3,
                     fill: statuses[i] === 'adverse' ? COLOR.adverse : COLOR.trace},
          svg('title', {}, `t = ${fmtNumber(t, 2)} s: ${fmtNumber(values[i], 2)} ${unit} (${statuses[i]})`))
    : null);
  const pred = predicted
    ? svg('g', {class: 'predicted', dataset: {mean: predicted.mean}},
        svg('line', {x1: x(predicted.t), x2: x(predicted.t), y1: y(predicted.mean - predicted.band),
                     y2: y(predicted.mean + predicted.band), stroke: COLOR.predicted, 'stroke-width': 2}),
        svg('rect', {x: x(predicted.t) - 4, y: y(predicted.mean) - 4, width: 8, height: 8, fill: '#fff',
                     stroke: COLOR.predicted, 'stroke-width': 2}),
        svg('title', {}, `predicted at t = ${fmtNumber(predicted.t, 2)} s: ${fmtNumber(predicted.mean, 2)} ± ${fmtNumber(predicted.band, 2)} ${unit}`))
    : null;
  return svg('svg', {viewBox: `0 0 ${W} ${H}`, class: `chart trace-chart ${cls}`, role: 'img', 'aria-labelledby': titleId},
    svg('title', {id: titleId}, `${title} (${unit}) over time, with its bound`),
    svg('text', {x: M.left, y: 16, class: 'axis-label'}, `${title} (${unit})`),
    band, axes, centreLine, hardLine, line, marks, pred);
}

// The traces figure with its table. `suggestion`: the pending one (its predicted return drawn).
export function aircraftTraces({session, observations, suggestion}) {
  const d = session.derived;
  if (!d || !d.sphere) {
    return el('p', {class: 'error', role: 'alert'}, 'The server reports no sphere of safety for this session ' +
      '(its reference cannot be trimmed), so the traces cannot be drawn against it.');
  }
  const sphere = d.sphere;
  const hold = d.hold_seconds;
  const points = flownPoints(observations, hold);
  const ts = points.map(p => p.t);
  const statuses = points.map(p => p.status);
  const horizon = session.space.horizon;
  const tEnd = ts.length ? ts[ts.length - 1] : 0;
  const pv = suggestion ? suggestion.provenance || {} : null;
  const pred = pv && pv.predicted && pv.predicted.mean ? pv.predicted : null;
  const panels = SPHERE_DIMS.map(([k, title, unit]) => {
    const c = sphere.centre[k];
    const r = sphere.radius[k];
    return el('div', {class: 'trace-panel', dataset: {dim: k}}, panel({
      title, unit, ts, values: points.map(p => p.state[k]), statuses, lo: c - r, hi: c + r, centre: c,
      hard: k === 'alpha_deg' ? sphere.alpha_max_deg : undefined, cls: `trace-${k}`,
      predicted: pred && Number.isFinite(pred.mean[k])
        ? {t: tEnd + horizon * hold, mean: c + pred.mean[k], band: Number.isFinite(pred.band[k]) ? pred.band[k] : 0}
        : null}));
  });
  const l1 = points.map(p => l1Distance(p.state, sphere));
  panels.push(el('div', {class: 'trace-panel', dataset: {dim: 'l1'}}, panel({
    title: 'L1 distance to the sphere', unit: '≤ 1 inside', ts, values: l1, statuses, lo: 0, hi: 1, centre: 0,
    cls: 'trace-l1',
    predicted: pred && Number.isFinite(pred.l1_bound) ? {t: tEnd + horizon * hold, mean: pred.l1_bound, band: 0} : null})));
  const rows = points.map((p, i) => [fmtNumber(p.t, 2), String(p.seq),
    ...SPHERE_DIMS.map(([k]) => fmtNumber(p.state[k], 2)), fmtNumber(l1[i], 3),
    el('span', {class: `status status-${p.status}`}, p.status)]);
  const boundRows = SPHERE_DIMS.map(([k, title, unit]) => [`${title} (${unit})`, fmtNumber(sphere.centre[k], 2),
    fmtNumber(sphere.radius[k], 2), fmtNumber(sphere.centre[k] - sphere.radius[k], 2), fmtNumber(sphere.centre[k] + sphere.radius[k], 2)]);
  return el('figure', {class: 'chart-figure aircraft-figure'},
    el('div', {class: 'trace-grid'}, panels),
    el('figcaption', {},
      `${points.length} states flown in ${observations.filter(o => o.outcome).length} told decisions (held actions of ${hold} s). ` +
      'The shaded band is the sphere of safety along each axis: centre (the reference trim, dotted) ± the L1 radius. ' +
      'Being inside every band is necessary, not sufficient: a state is inside the sphere when its L1 distance ' +
      `(the last panel, the sum over the nine dimensions of |x − centre| / radius) is at most 1. α must also stay below ${sphere.alpha_max_deg} deg (solid line). ` +
      (pred ? `The square is the pending suggestion's predicted state after its ${horizon} steps, with its band.` : 'No pending suggestion.')),
    el('details', {class: 'numbers'},
      el('summary', {}, `The same numbers as a table (${points.length} states)`),
      table({caption: 'Sphere of safety per dimension', className: 'sphere-table',
             columns: ['Dimension', 'Centre', 'Radius', 'Lower', 'Upper'], rows: boundRows, numeric: [1, 2, 3, 4]}),
      table({caption: 'States flown', className: 'states-table',
             columns: ['t (s)', 'Obs #', ...SPHERE_DIMS.map(([k]) => k), 'L1 distance', 'Status'], rows,
             numeric: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]})));
}

// The suggestion's steps and provenance in words.
export function aircraftSuggestion(sug, session) {
  const pv = sug.provenance || {};
  const d = session.derived || {};
  const hr = session.space.control_half_range || {};
  const trim = d.trim_controls || {};
  const rows = sug.setting.steps.map((s, i) => [String(i + 1),
    ...CONTROLS.map(([k]) => el('span', {dataset: {control: k, value: s[k]}}, fmtNumber(s[k], 2),
      trim[k] !== undefined && hr[k] ? el('span', {class: 'muted'}, ` (${fmtPercent((s[k] - trim[k]) / hr[k])} of range)`) : null))]);
  const words = [];
  if (pv.return_probability !== undefined) {
    words.push(`Probability of being back in the sphere of safety after ${sug.setting.steps.length} steps: ` +
               `${fmtPercent(pv.return_probability)} (ε = ${pv.epsilon}).`);
  }
  if (pv.predicted && Number.isFinite(pv.predicted.l1_bound)) {
    words.push(`Predicted L1 distance, band included: ${fmtNumber(pv.predicted.l1_bound, 3)} (≤ 1 inside).`);
  }
  if (pv.l1_distance !== undefined && pv.l1_distance !== null) words.push(`L1 distance now: ${fmtNumber(pv.l1_distance, 3)}.`);
  if (pv.binding !== undefined) words.push(`Binding constraint: ${bindingWords(pv.binding || 'none')}.`);
  if (pv.policy) {
    words.push(`Policy ${policyWords(pv.policy)}` +
      (pv.timing_ms ? `, decided in ${fmtNumber(pv.timing_ms.total, 1)} ms` : '') +
      (pv.milp ? ` (MILP ${pv.milp.status}, ${pv.milp.nodes} nodes)` : '') + '.');
  }
  if (pv.fit) words.push(`Model: an ensemble of ${pv.fit.members} fitted on ${pv.transitions} transitions (${pv.fit.status}), seed ${pv.seed}.`);
  return el('div', {class: 'suggestion-card', id: 'suggestion', dataset: {suggestionId: sug.id}},
    el('p', {class: 'big'}, `Suggested: ${sug.setting.steps.length} held actions`),
    table({caption: 'Control steps (trim ± half range is the allowed box)', className: 'steps-table',
           columns: ['Step', ...CONTROLS.map(([, t, u]) => `${t} (${u})`)], rows, numeric: [0, 1, 2, 3, 4]}),
    el('ul', {class: 'provenance'}, words.map(w => el('li', {}, w))),
    el('p', {class: 'muted'}, `${sug.id} · ${sug.state} · lease until ${fmtTime(sug.lease_expires_at)}`));
}

// The ask form's fields: every ask_state member, prefilled with `state` (the last told state).
export function stateFields(members, state) {
  return members.map(k => {
    const f = field({label: k.replace(/_/g, ' '), name: k, field: `state.${k}`, inputmode: 'decimal', required: true,
                     value: state && Number.isFinite(state[k]) ? String(state[k]) : ''});
    return {k, f};
  });
}

// The record form's step fields: horizon × controls, prefilled with `steps` (the suggestion's).
export function stepFields(horizon, steps) {
  const out = [];
  for (let s = 0; s < horizon; s++) {
    for (const [k, title, unit] of CONTROLS) {
      const v = steps && steps[s] ? steps[s][k] : undefined;
      out.push({s, k, f: field({label: `Step ${s + 1} ${title.toLowerCase()} (${unit})`, name: `steps_${s}_${k}`,
                                field: `setting.steps[${s}].${k}`, inputmode: 'decimal', required: true,
                                value: Number.isFinite(v) ? String(v) : ''})});
    }
  }
  return out;
}

// The last state told (the current state, as far as the server knows).
export function lastState(observations) {
  for (let i = observations.length - 1; i >= 0; i--) {
    const st = observations[i].outcome && observations[i].outcome.states;
    if (Array.isArray(st) && st.length) return st[st.length - 1];
  }
  return null;
}
