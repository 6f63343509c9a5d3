// A batch replay (POST /v1/replays, admin scope): a dataset CSV from this computer, a subject,
// a policy, trials and steps; the info-gain curve, the unsafe rate and the summary numbers.
// Nothing is stored on the server.
import {request} from './api.js';
import {el, field, replace, table, uid, fmtNumber, fmtPercent} from './dom.js';
import {clearErrors, showError, readValue} from './forms.js';
import {lineChart} from './plot.js';
import {policyWords} from './labels.js';

// Replays run ADMETS: its policies as GET /v1/model-types lists them.
export async function renderReplays(main) {
  replace(main, el('p', {class: 'muted'}, 'Loading…'));
  let admets;
  try {
    admets = (await request('GET', '/v1/model-types')).items.find(t => t.name === 'admets');
  } catch (e) {
    replace(main, el('h1', {}, 'Replays'), el('p', {class: 'error', role: 'alert'}, e.message));
    return;
  }
  const policies = (admets && admets.policies) || [];
  const file = field({label: 'Dataset (CSV)', name: 'csv', type: 'file',
                      hint: 'Columns rat_id, amplitude_v, ds (e.g. amplitude_ds_6rats.csv). Read in this browser and sent as the request body.'});
  file.control.setAttribute('accept', '.csv,text/csv');
  const subject = field({label: 'Subject', name: 'subject', field: 'subject', options: [{value: '', label: '(choose a CSV first)'}]});
  const policy = field({label: 'Policy', name: 'policy', field: 'policy',
                        options: policies.map(p => ({value: p, label: policyWords(p)})),
                        value: (admets && admets.default_policy) || policies[0]});
  const trials = field({label: 'Trials', name: 'trials', field: 'trials', value: '10', inputmode: 'numeric'});
  const steps = field({label: 'Steps per trial', name: 'steps', field: 'steps', value: '15', inputmode: 'numeric'});
  const seed = field({label: 'Seed', name: 'seed', field: 'seed', value: '0', inputmode: 'numeric'});
  const submit = el('button', {type: 'submit'}, 'Run replay');
  const result = el('div', {'aria-live': 'polite'});
  let csvText = '';
  file.control.addEventListener('change', async () => {
    const f = file.control.files[0];
    csvText = f ? await f.text() : '';
    const lines = csvText.split(/\r?\n/).filter(Boolean);
    const header = (lines[0] || '').split(',');
    const col = Math.max(0, header.indexOf('rat_id'));
    const ids = [...new Set(lines.slice(1).map(l => l.split(',')[col]).filter(Boolean))];
    replace(subject.control, ids.length ? ids.map(id => el('option', {value: id}, id))
                                        : el('option', {value: ''}, '(no subject found)'));
  });
  const form = el('form', {id: 'replay-form', novalidate: true, 'aria-labelledby': 'replay-title'},
    file.wrap, el('div', {class: 'grid'}, subject.wrap, policy.wrap, trials.wrap, steps.wrap, seed.wrap), submit);
  form.addEventListener('submit', async ev => {
    ev.preventDefault();
    clearErrors(form);
    if (!csvText) {
      showError(form, {message: 'Choose a CSV file first', field: ''});
      return;
    }
    const q = new URLSearchParams({subject: subject.control.value, policy: policy.control.value});
    for (const [name, f] of [['trials', trials], ['steps', steps], ['seed', seed]]) {
      const v = readValue(f.control, 'integer');
      if (v !== undefined) q.set(name, String(v));
    }
    submit.disabled = true;
    replace(result, el('p', {class: 'muted'}, 'Running…'));
    try {
      const r = await request('POST', `/v1/replays?${q}`, {csv: csvText});
      renderResult(result, r);
    } catch (e) {
      replace(result);
      showError(form, e);
    } finally {
      submit.disabled = false;
    }
  });
  replace(main, el('h1', {}, 'Replays'),
    el('section', {class: 'card', 'aria-labelledby': 'replay-title'},
      el('h2', {id: 'replay-title'}, 'Replay a policy on a subject\'s twin'),
      el('p', {class: 'hint'}, 'Needs a token with scope admin. Nothing is stored.'), form),
    el('section', {class: 'card', 'aria-labelledby': 'replay-result-title'},
      el('h2', {id: 'replay-result-title'}, 'Result'), result));
}

function renderResult(slot, r) {
  const xs = r.info_gain_per_step.map((_, i) => i + 1);
  const titleId = uid('replay-chart');
  replace(slot,
    el('dl', {class: 'facts replay-result'},
      ...[['Subject', r.subject], ['Policy', r.policy], ['Trials', r.trials], ['Steps', r.steps],
          ['Info gain', `${fmtNumber(r.info_gain)} (95 % CI ${fmtNumber(r.info_gain_ci95[0])} to ${fmtNumber(r.info_gain_ci95[1])})`],
          ['Unsafe rate', fmtPercent(r.unsafe_rate)], ['Trials without an unsafe proposal', `${r.trials_without_unsafe} of ${r.trials}`],
          ['True optimum', `${fmtNumber(r.true_optimum, 2)} V`], ['DA regret', fmtNumber(r.da_regret)]]
        .flatMap(([k, v]) => [el('dt', {}, k), el('dd', {dataset: {fact: k.toLowerCase()}}, String(v))])),
    el('figure', {class: 'chart-figure replay-result'},
      lineChart({xs, series: [{label: 'info gain', ys: r.info_gain_per_step, color: '#0072B2'}],
                 xLabel: 'Step', yLabel: 'Info gain (mean over trials)', titleId,
                 title: `Info gain per step, ${r.policy} on ${r.subject}`}),
      el('figcaption', {}, 'Mean information gain over the trials after each step, as `safetune replay` reports it.')),
    table({caption: 'Info gain per step', columns: ['Step', 'Info gain'],
           rows: r.info_gain_per_step.map((v, i) => [String(i + 1), fmtNumber(v)]), numeric: [0, 1]}));
}
