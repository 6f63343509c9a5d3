// Hand-made SVG charts. Why not a charting library: the posterior picture needs shaded runs
// (the safe set, the region beyond the hard maximum), vertical limits and a bracket (the
// max-step window), a second axis and per-point shapes, which a generic library draws only
// through plugins; as SVG each is a few lines, every mark is a DOM element with a <title>
// (tooltips, screen readers, and the browser test reads them), it prints and zooms sharply,
// and the console ships no third-party code. Colours are the Okabe-Ito palette (safe for
// colour-blind readers); statuses differ by shape too.
import {svg, el, fmtAmp, fmtNumber} from './dom.js';

const W = 800;
const H = 420;
const M = {left: 60, right: 62, top: 34, bottom: 50};

const COLOR = {
  mean: '#0072B2', band: '#56B4E9', threshold: '#D55E00', psafe: '#B35C00', safe: '#009E73',
  hardMax: '#D55E00', maxStep: '#8E3B77', completed: '#007A5A', adverse: '#D55E00',
  noData: '#4D4D4D', optimum: '#F0E442', suggestion: '#000000', grid: '#D9D9D9', axis: '#1A1A1A',
};

function niceStep(range, count) {
  const raw = range / Math.max(1, count);
  const mag = 10 ** Math.floor(Math.log10(raw));
  const f = raw / mag;
  return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * mag;
}

function ticks(lo, hi, count = 5) {
  const step = niceStep(hi - lo, count);
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Math.round(v / step) * step);
  return out;
}

function linear([d0, d1], [r0, r1]) {
  const k = d1 === d0 ? 0 : (r1 - r0) / (d1 - d0);
  return v => r0 + (v - d0) * k;
}

function axisLabel(text, x, y, rotate, anchor = 'middle') {
  return svg('text', {x, y, 'text-anchor': anchor, class: 'axis-label',
                      transform: rotate ? `rotate(${rotate} ${x} ${y})` : undefined}, text);
}

function frame({xDomain, yDomain, xLabel, yLabel, y2Label, y2Ticks}) {
  const x = linear(xDomain, [M.left, W - M.right]);
  const y = linear(yDomain, [H - M.bottom, M.top]);
  const y2 = linear([0, 1], [H - M.bottom, M.top]);
  const grid = svg('g', {class: 'grid'});
  const axes = svg('g', {class: 'axes'});
  for (const t of ticks(...yDomain)) {
    grid.append(svg('line', {x1: M.left, x2: W - M.right, y1: y(t), y2: y(t), stroke: COLOR.grid}));
    axes.append(svg('text', {x: M.left - 6, y: y(t) + 4, 'text-anchor': 'end', class: 'tick'}, fmtNumber(t, 2)));
  }
  for (const t of ticks(...xDomain, 8)) {
    axes.append(svg('line', {x1: x(t), x2: x(t), y1: H - M.bottom, y2: H - M.bottom + 5, stroke: COLOR.axis}));
    axes.append(svg('text', {x: x(t), y: H - M.bottom + 18, 'text-anchor': 'middle', class: 'tick'}, fmtAmp(t)));
  }
  axes.append(svg('line', {x1: M.left, x2: W - M.right, y1: H - M.bottom, y2: H - M.bottom, stroke: COLOR.axis}));
  axes.append(svg('line', {x1: M.left, x2: M.left, y1: M.top, y2: H - M.bottom, stroke: COLOR.axis}));
  axes.append(axisLabel(xLabel, (M.left + W - M.right) / 2, H - 12));
  axes.append(axisLabel(yLabel, 16, (M.top + H - M.bottom) / 2, -90));
  if (y2Label) {
    axes.append(svg('line', {x1: W - M.right, x2: W - M.right, y1: M.top, y2: H - M.bottom, stroke: COLOR.axis}));
    for (const t of y2Ticks) {
      axes.append(svg('text', {x: W - M.right + 6, y: y2(t) + 4, 'text-anchor': 'start', class: 'tick'}, fmtNumber(t, 1)));
    }
    axes.append(axisLabel(y2Label, W - 14, (M.top + H - M.bottom) / 2, 90));
  }
  return {x, y, y2, grid, axes};
}

function polyline(points, attrs) {
  return svg('polyline', {points: points.map(([a, b]) => `${a.toFixed(2)},${b.toFixed(2)}`).join(' '),
                          fill: 'none', ...attrs});
}

// Runs of consecutive true values: [[i0, i1], ...] (inclusive).
function runs(flags) {
  const out = [];
  let start = -1;
  flags.forEach((f, i) => {
    if (f && start < 0) start = i;
    if ((!f || i === flags.length - 1) && start >= 0) {
      out.push([start, f ? i : i - 1]);
      start = -1;
    }
  });
  return out;
}

function marker(shape, cx, cy, r, attrs) {
  if (shape === 'triangle') {
    return svg('polygon', {points: `${cx},${cy - r * 1.2} ${cx - r * 1.1},${cy + r * 0.8} ${cx + r * 1.1},${cy + r * 0.8}`, ...attrs});
  }
  if (shape === 'diamond') {
    return svg('polygon', {points: `${cx},${cy - r * 1.3} ${cx + r},${cy} ${cx},${cy + r * 1.3} ${cx - r},${cy}`, ...attrs});
  }
  if (shape === 'cross') {
    return svg('path', {d: `M${cx - r},${cy - r}L${cx + r},${cy + r}M${cx - r},${cy + r}L${cx + r},${cy - r}`,
                        'stroke-width': 2.5, ...attrs});
  }
  return svg('circle', {cx, cy, r, ...attrs});
}

export const STATUS_STYLE = {
  completed: {shape: 'circle', fill: COLOR.completed, label: 'completed'},
  adverse: {shape: 'triangle', fill: COLOR.adverse, label: 'adverse'},
  failed: {shape: 'cross', fill: COLOR.noData, label: 'failed (no data)'},
  aborted: {shape: 'cross', fill: COLOR.noData, label: 'aborted (no data)'},
};

// The ADMETS posterior over the amplitude grid (GET .../posterior), with the session's
// observations and the pending suggestion (or null).
export function posteriorChart({posterior: p, observations, suggestion, titleId}) {
  const n = p.grid.length;
  const step = n > 1 ? p.grid[1] - p.grid[0] : 1;
  const xDomain = [p.grid[0], p.grid[n - 1]];
  const dsValues = [...p.lower, ...p.upper, p.safety.threshold,
                    ...observations.filter(o => o.outcome).map(o => o.outcome.ds)];
  let lo = Math.min(...dsValues);
  let hi = Math.max(...dsValues);
  const pad = 0.06 * (hi - lo || 1);
  lo -= pad;
  hi += pad;
  const f = frame({xDomain, yDomain: [lo, hi], xLabel: 'Amplitude (V)', yLabel: 'DS (discrimination score)',
                   y2Label: 'Probability of safety', y2Ticks: [0, 0.2, 0.4, 0.6, 0.8, 1]});
  const {x, y, y2} = f;
  const top = M.top;
  const bottom = H - M.bottom;
  const half = (x(p.grid[0] + step) - x(p.grid[0])) / 2;
  const layers = [];

  const hardMax = p.safety.hard_max;
  if (hardMax < xDomain[1]) {
    layers.push(svg('rect', {class: 'beyond-hard-max', x: x(hardMax), y: top, width: x(xDomain[1]) - x(hardMax),
                             height: bottom - top, fill: 'url(#hatch)'},
                    svg('title', {}, `Above the hard maximum ${fmtAmp(hardMax)} V: never suggested`)));
  }
  const safeRuns = svg('g', {class: 'safe-set'});
  for (const [a, b] of runs(p.safe)) {
    safeRuns.append(svg('rect', {x: Math.max(M.left, x(p.grid[a]) - half), y: top,
                                 width: Math.min(W - M.right, x(p.grid[b]) + half) - Math.max(M.left, x(p.grid[a]) - half),
                                 height: bottom - top, fill: COLOR.safe, 'fill-opacity': 0.16},
                        svg('title', {}, `Safe set ${fmtAmp(p.grid[a])}–${fmtAmp(p.grid[b])} V`)));
  }
  layers.push(safeRuns, f.grid);

  const band = [...p.grid.map((g, i) => [x(g), y(p.upper[i])]), ...p.grid.map((g, i) => [x(g), y(p.lower[i])]).reverse()];
  layers.push(svg('polygon', {class: 'band', points: band.map(([a, b]) => `${a.toFixed(2)},${b.toFixed(2)}`).join(' '),
                              fill: COLOR.band, 'fill-opacity': 0.35, stroke: 'none'},
                  svg('title', {}, `Confidence band: mean ± ${fmtNumber(p.z, 2)}·std`)));
  layers.push(polyline(p.grid.map((g, i) => [x(g), y(p.mean[i])]), {class: 'mean', stroke: COLOR.mean, 'stroke-width': 2.5}));
  layers.push(svg('g', {class: 'threshold'},
    svg('line', {x1: M.left, x2: W - M.right, y1: y(p.safety.threshold), y2: y(p.safety.threshold),
                 stroke: COLOR.threshold, 'stroke-width': 2, 'stroke-dasharray': '8 5'}),
    svg('text', {x: M.left + 6, y: y(p.safety.threshold) - 6, class: 'mark-label', fill: COLOR.threshold},
        `threshold ${fmtNumber(p.safety.threshold, 2)}`)));
  layers.push(svg('g', {class: 'p-safe'},
    polyline(p.grid.map((g, i) => [x(g), y2(p.probability_safe[i])]),
             {stroke: COLOR.psafe, 'stroke-width': 2, 'stroke-dasharray': '10 3 2 3'})));

  if (p.last_safe_setting !== null && p.last_safe_setting !== undefined) {
    const a = Math.max(xDomain[0], p.last_safe_setting - p.safety.max_step);
    const b = Math.min(xDomain[1], p.last_safe_setting + p.safety.max_step);
    const yb = top - 14;
    layers.push(svg('g', {class: 'max-step', dataset: {from: a, to: b}},
      svg('line', {x1: x(a), x2: x(a), y1: yb, y2: bottom, stroke: COLOR.maxStep, 'stroke-dasharray': '4 4'}),
      svg('line', {x1: x(b), x2: x(b), y1: yb, y2: bottom, stroke: COLOR.maxStep, 'stroke-dasharray': '4 4'}),
      svg('line', {x1: x(a), x2: x(b), y1: yb, y2: yb, stroke: COLOR.maxStep, 'stroke-width': 3}),
      svg('text', {x: (x(a) + x(b)) / 2, y: yb - 5, 'text-anchor': 'middle', class: 'mark-label', fill: COLOR.maxStep},
          `max-step window ${fmtAmp(a)}–${fmtAmp(b)} V (last safe ${fmtAmp(p.last_safe_setting)} V)`)));
  }
  layers.push(svg('g', {class: 'hard-max'},
    svg('line', {x1: x(hardMax), x2: x(hardMax), y1: top, y2: bottom, stroke: COLOR.hardMax, 'stroke-width': 2.5}),
    svg('text', {x: x(hardMax) - 5, y: bottom - 8, 'text-anchor': 'end', class: 'mark-label', fill: COLOR.hardMax},
        `hard max ${fmtAmp(hardMax)} V`)));

  const obs = svg('g', {class: 'observations'});
  for (const o of observations) {
    const style = STATUS_STYLE[o.status] || STATUS_STYLE.completed;
    const amp = o.setting.amplitude;
    const hasData = o.outcome && typeof o.outcome.ds === 'number';
    const cy = hasData ? y(o.outcome.ds) : bottom - 8;
    obs.append(marker(style.shape, x(amp), cy, 6,
      {class: `obs obs-${o.status}`, dataset: {seq: o.seq}, fill: style.fill,
       stroke: hasData ? '#000' : style.fill}));
    obs.lastChild.append(svg('title', {},
      `#${o.seq}: ${fmtAmp(amp)} V, ${hasData ? `DS ${fmtNumber(o.outcome.ds)}` : 'no outcome'}, ${o.status}`));
  }
  layers.push(obs);

  if (p.optimum) {
    layers.push(svg('g', {class: 'optimum', dataset: {amplitude: p.optimum.amplitude}},
      marker('diamond', x(p.optimum.amplitude), y(p.optimum.ds_mean), 8,
             {fill: COLOR.optimum, stroke: '#000', 'stroke-width': 1.5}),
      svg('title', {}, `Estimated optimum ${fmtAmp(p.optimum.amplitude)} V (mean DS ${fmtNumber(p.optimum.ds_mean)})`)));
  }
  if (suggestion) {
    const amp = suggestion.setting.amplitude;
    const pred = suggestion.provenance && suggestion.provenance.predicted;
    const g = svg('g', {class: 'suggestion', dataset: {amplitude: amp, suggestionId: suggestion.id}},
      svg('line', {x1: x(amp), x2: x(amp), y1: top, y2: bottom, stroke: COLOR.suggestion, 'stroke-width': 2,
                   'stroke-dasharray': '1 4', 'stroke-linecap': 'round'}),
      svg('text', {x: x(amp) + 5, y: top + 14, class: 'mark-label', fill: COLOR.suggestion}, `next ${fmtAmp(amp)} V`));
    if (pred) {
      g.append(marker('diamond', x(amp), y(pred.ds_mean), 7, {fill: 'none', stroke: COLOR.suggestion, 'stroke-width': 2}));
    }
    g.append(svg('title', {}, `Pending suggestion ${fmtAmp(amp)} V`));
    layers.push(g);
  }

  const title = `Posterior of DS over amplitude, ${observations.length} observations`;
  return svg('svg', {viewBox: `0 0 ${W} ${H}`, class: 'chart posterior-chart', role: 'img',
                     'aria-labelledby': titleId, preserveAspectRatio: 'xMidYMid meet'},
    svg('title', {id: titleId}, `${title}; the same numbers are in the table below.`),
    svg('defs', {},
      svg('pattern', {id: 'hatch', width: 8, height: 8, patternUnits: 'userSpaceOnUse', patternTransform: 'rotate(45)'},
        svg('rect', {width: 8, height: 8, fill: '#EFEFEF'}),
        svg('line', {x1: 0, y1: 0, x2: 0, y2: 8, stroke: '#9A9A9A', 'stroke-width': 3}))),
    layers, f.axes);
}

// The legend of posteriorChart, as an HTML list.
export function posteriorLegend() {
  const swatch = (...children) => svg('svg', {viewBox: '0 0 24 14', width: 24, height: 14, 'aria-hidden': 'true'}, children);
  const items = [
    [swatch(svg('line', {x1: 0, x2: 24, y1: 7, y2: 7, stroke: COLOR.mean, 'stroke-width': 3})), 'posterior mean of DS'],
    [swatch(svg('rect', {width: 24, height: 14, fill: COLOR.band, 'fill-opacity': 0.35})), 'confidence band'],
    [swatch(svg('line', {x1: 0, x2: 24, y1: 7, y2: 7, stroke: COLOR.threshold, 'stroke-width': 2, 'stroke-dasharray': '6 3'})), 'safety threshold'],
    [swatch(svg('line', {x1: 0, x2: 24, y1: 7, y2: 7, stroke: COLOR.psafe, 'stroke-width': 2, 'stroke-dasharray': '6 2 2 2'})), 'probability of safety (right axis)'],
    [swatch(svg('rect', {width: 24, height: 14, fill: COLOR.safe, 'fill-opacity': 0.3})), 'safe set'],
    [swatch(svg('line', {x1: 12, x2: 12, y1: 0, y2: 14, stroke: COLOR.hardMax, 'stroke-width': 3})), 'hard maximum'],
    [swatch(svg('line', {x1: 0, x2: 24, y1: 3, y2: 3, stroke: COLOR.maxStep, 'stroke-width': 3})), 'max-step window'],
    [swatch(marker('circle', 12, 7, 5, {fill: COLOR.completed, stroke: '#000'})), 'completed'],
    [swatch(marker('triangle', 12, 8, 5, {fill: COLOR.adverse, stroke: '#000'})), 'adverse'],
    [swatch(marker('cross', 12, 7, 4, {stroke: COLOR.noData})), 'failed / aborted (no data)'],
    [swatch(marker('diamond', 12, 7, 5, {fill: COLOR.optimum, stroke: '#000'})), 'estimated optimum'],
    [swatch(svg('line', {x1: 12, x2: 12, y1: 0, y2: 14, stroke: '#000', 'stroke-width': 2, 'stroke-dasharray': '1 3'})), 'pending suggestion'],
  ];
  return el('ul', {class: 'legend', 'aria-label': 'Legend'}, items.map(([s, t]) => el('li', {}, s, ' ', t)));
}

// A line chart of one or more series over shared x values: series [{label, ys, color}].
export function lineChart({xs, series, xLabel, yLabel, titleId, title}) {
  const all = series.flatMap(s => s.ys).filter(Number.isFinite);
  let lo = Math.min(0, ...all);
  let hi = Math.max(...all, lo + 1e-9);
  const pad = 0.08 * (hi - lo || 1);
  lo -= pad;
  hi += pad;
  const f = frame({xDomain: [xs[0], xs[xs.length - 1] === xs[0] ? xs[0] + 1 : xs[xs.length - 1]], yDomain: [lo, hi], xLabel, yLabel});
  const lines = series.map(s => svg('g', {class: 'series'},
    polyline(xs.map((v, i) => [f.x(v), f.y(s.ys[i])]), {stroke: s.color, 'stroke-width': 2.5}),
    xs.map((v, i) => svg('circle', {cx: f.x(v), cy: f.y(s.ys[i]), r: 3.5, fill: s.color},
                         svg('title', {}, `${s.label} at ${v}: ${fmtNumber(s.ys[i])}`)))));
  const zero = svg('line', {x1: M.left, x2: W - M.right, y1: f.y(0), y2: f.y(0), stroke: '#666', 'stroke-dasharray': '3 3'});
  return svg('svg', {viewBox: `0 0 ${W} ${H}`, class: 'chart', role: 'img', 'aria-labelledby': titleId},
    svg('title', {id: titleId}, title), f.grid, zero, lines, f.axes);
}

