// One session: the posterior chart and its table, "Ask for the next setting" with the
// suggestion's provenance in words, "Record outcome" (one Idempotency-Key per form), the
// observations, the suggestions (every ask, with its MILP as LP), the audit trail, the limits
// (PATCH) and archive. ADMETS sessions get the posterior chart; aircraft sessions the state
// traces against the sphere of safety, the suggested control steps, and ask / record forms of
// their own (aircraft.js); another model type its data.
import {request, listAll, idempotencyKey, sessionPath} from './api.js';
import {el, field, replace, table, uid, announce, fmtAmp, fmtNumber, fmtPercent, fmtTime} from './dom.js';
import {clearErrors, showError, readValue} from './forms.js';
import {posteriorChart, posteriorLegend} from './plot.js';
import {bindingWords, noSafeReasonWords, policyWords} from './labels.js';
import {renderAuditTrail} from './audit.js';
import {aircraftTraces, aircraftSuggestion, stateFields, stepFields, lastState, CONTROLS} from './aircraft.js';

const STATUSES = [
  {value: 'completed', label: 'completed (outcome measured)'},
  {value: 'adverse', label: 'adverse (an unsafe response; outcome measured)'},
  {value: 'failed', label: 'failed (the device could not deliver; no data)'},
  {value: 'aborted', label: 'aborted (stopped by the clinician; no data)'},
];

export function renderSession(main, id) {
  const page = new SessionPage(main, id);
  page.load();
}

class SessionPage {
  constructor(main, id) {
    this.main = main;
    this.id = id;
    this.session = null;
    this.modelType = null;
    this.posterior = null;
    this.posteriorError = null;
    this.observations = [];
    this.suggestions = [];
    this.askError = null;
    this.slots = {
      header: el('div'), chart: el('div', {class: 'chart-slot'}), ask: el('div'), record: el('div'),
      observations: el('div'), suggestions: el('div'), audit: el('div'), limits: el('div'), archive: el('div'),
    };
    replace(main, el('p', {class: 'muted'}, 'Loading…'));
  }

  get pending() {
    return this.suggestions.find(s => s.state === 'pending') || null;
  }

  get isAdmets() {
    return this.session && this.session.model_type === 'admets';
  }

  get isAircraft() {
    return this.session && this.session.model_type === 'aircraft';
  }

  async load() {
    try {
      await this.fetchAll();
    } catch (e) {
      replace(this.main, el('h1', {}, 'Session'), el('p', {class: 'error', role: 'alert'}, e.message),
              el('p', {}, el('a', {href: '#/sessions'}, 'Back to the sessions')));
      return;
    }
    const s = this.slots;
    replace(this.main,
      s.header,
      el('div', {class: 'session-layout'},
        el('section', {class: 'card chart-card', 'aria-labelledby': 'chart-title'},
          el('h2', {id: 'chart-title'}, this.isAircraft ? 'The flight against the sphere of safety' : 'What the model believes'),
          s.chart),
        el('div', {class: 'side'},
          el('section', {class: 'card', 'aria-labelledby': 'ask-title'},
            el('h2', {id: 'ask-title'}, 'Next setting'), s.ask),
          el('section', {class: 'card', 'aria-labelledby': 'record-title'},
            el('h2', {id: 'record-title'}, 'Record outcome'), s.record))),
      el('section', {class: 'card', 'aria-labelledby': 'obs-title'},
        el('h2', {id: 'obs-title'}, 'Observations'), s.observations),
      el('section', {class: 'card', 'aria-labelledby': 'sug-title'},
        el('h2', {id: 'sug-title'}, 'Suggestions (every ask)'), s.suggestions),
      el('section', {class: 'card', 'aria-labelledby': 'audit-title'},
        el('h2', {id: 'audit-title'}, 'Audit trail'), s.audit),
      el('div', {class: 'two'},
        el('section', {class: 'card', 'aria-labelledby': 'limits-title'},
          el('h2', {id: 'limits-title'}, 'Limits'), s.limits),
        el('section', {class: 'card', 'aria-labelledby': 'archive-title'},
          el('h2', {id: 'archive-title'}, 'Archive'), s.archive)));
    this.renderAll();
    this.renderRecordForm();
    this.renderLimitsForm();
  }

  async fetchAll() {
    const base = sessionPath(this.id);
    const [session, observations, suggestions] = await Promise.all([
      request('GET', base), listAll(`${base}/observations`), listAll(`${base}/suggestions`)]);
    this.session = session;
    if (!this.modelType) {
      // The type's description (the aircraft ask form's state members); once per page.
      const types = await request('GET', '/v1/model-types');
      this.modelType = types.items.find(t => t.name === session.model_type) || null;
    }
    this.observations = observations;
    this.suggestions = suggestions;
    this.posterior = null;
    this.posteriorError = null;
    if (session.model_type === 'admets') {
      try {
        this.posterior = await request('GET', `${base}/posterior`);
      } catch (e) {
        this.posteriorError = e;
      }
    }
  }

  async refresh() {
    await this.fetchAll();
    this.renderAll();
  }

  renderAll() {
    this.renderHeader();
    this.renderChart();
    this.renderAsk();
    this.renderObservations();
    this.renderSuggestions();
    this.renderArchive();
    renderAuditTrail(this.slots.audit, this.id);
  }

  renderHeader() {
    const s = this.session;
    replace(this.slots.header,
      el('p', {class: 'crumbs'}, el('a', {href: '#/sessions'}, 'Sessions'), ' › ', s.id),
      el('h1', {}, 'Subject ', el('span', {class: 'subject', id: 'session-subject'}, s.subject_id)),
      el('dl', {class: 'facts'},
        ...[['Session', s.id], ['Name', s.name ?? '—'], ['Model type', s.model_type], ['Policy', s.policy],
            ['State', s.state], ['Observations', String(s.observation_count)], ['Created', fmtTime(s.created_at)]]
          .flatMap(([k, v]) => [el('dt', {}, k), el('dd', {dataset: {fact: k.toLowerCase()}}, v)])),
      s.state === 'archived' ? el('p', {class: 'notice'}, 'This session is archived: it can be read, not changed.') : null);
  }

  renderChart() {
    const slot = this.slots.chart;
    if (this.isAircraft) {
      replace(slot, aircraftTraces({session: this.session, observations: this.observations, suggestion: this.pending}));
      return;
    }
    if (!this.isAdmets) {
      replace(slot, el('p', {}, `The chart is drawn for ADMETS sessions; this session's model type is ${this.session.model_type}.`));
      return;
    }
    if (!this.posterior) {
      replace(slot, el('p', {class: 'error', role: 'alert'},
        `The posterior is not available: ${this.posteriorError ? this.posteriorError.message : 'unknown error'}`));
      return;
    }
    const p = this.posterior;
    const titleId = uid('chart-title');
    const rows = p.grid.map((g, i) => [fmtAmp(g), fmtNumber(p.mean[i]), fmtNumber(p.lower[i]), fmtNumber(p.upper[i]),
      fmtPercent(p.probability_safe[i]), p.safe[i] ? 'yes' : 'no',
      p.allowed.some(a => Math.abs(a - g) < 1e-9) ? 'yes' : 'no',
      p.declared_safe.some(a => Math.abs(a - g) < 1e-9) ? 'yes' : 'no']);
    const opt = p.optimum;
    replace(slot,
      el('figure', {class: 'chart-figure'},
        el('div', {class: 'chart-scroll', tabindex: 0, role: 'group', 'aria-label': 'Posterior chart (scrolls sideways on narrow screens)'},
          posteriorChart({posterior: p, observations: this.observations, suggestion: this.pending, titleId})),
        el('figcaption', {},
          `GP fitted to ${p.gp.data_points} data points (${p.gp.fit_status}); band = mean ± ${fmtNumber(p.z, 2)}·std. ` +
          'An amplitude is certified safe where the band\'s lower edge is at or above the threshold; the safe set ' +
          'adds the declared-safe settings inside the hard maximum. ' +
          `Threshold ${fmtNumber(p.safety.threshold, 2)}, ε = ${p.safety.epsilon}, hard max ${fmtAmp(p.safety.hard_max)} V, ` +
          `max step ${fmtAmp(p.safety.max_step)} V. ` +
          (opt ? `Estimated optimum ${fmtAmp(opt.amplitude)} V (mean DS ${fmtNumber(opt.ds_mean)}, P(safe) ${fmtPercent(opt.probability_safe)}).`
               : 'No safe optimum estimate yet.'))),
      posteriorLegend(),
      el('details', {class: 'numbers'},
        el('summary', {}, `The same numbers as a table (${p.grid.length} amplitudes)`),
        table({caption: 'Posterior on the amplitude grid', className: 'posterior-table',
               columns: ['Amplitude (V)', 'Mean DS', 'Lower', 'Upper', 'P(safe)', 'Safe set', 'Allowed now', 'Declared safe'],
               rows, numeric: [0, 1, 2, 3, 4]})));
  }

  renderAsk() {
    const slot = this.slots.ask;
    if (this.isAircraft) return this.renderAircraftAsk(slot);
    if (!this.isAdmets) {
      replace(slot, el('p', {}, 'The console asks for ADMETS and aircraft sessions; use the API for this model type.'));
      return;
    }
    const button = el('button', {type: 'button', id: 'ask', disabled: this.session.state !== 'active'},
                      'Ask for the next setting');
    button.addEventListener('click', () => this.ask(button));
    const pending = this.pending;
    replace(slot,
      el('p', {class: 'hint'}, 'The server fits the model to every stored observation and proposes the next amplitude ' +
        'inside the limits; while a suggestion is pending, asking again returns it.'),
      button,
      this.askError ? this.noSafeSetting(this.askError) : null,
      pending ? this.provenance(pending) : el('p', {class: 'muted', id: 'no-pending'}, 'No pending suggestion.'));
  }

  // `body`: the ask's JSON (the aircraft's carries the current state); `form`: where a field
  // error goes (null: shown as the ask's error).
  async ask(button, body, form = null) {
    button.disabled = true;
    this.askError = null;
    if (form) clearErrors(form);
    try {
      const s = await request('POST', `${sessionPath(this.id)}/suggestions`, body ? {json: body} : {});
      await this.refresh();
      this.renderRecordForm();
      announce(s.setting.amplitude !== undefined ? `Suggested amplitude ${fmtAmp(s.setting.amplitude)} volts`
                                                 : `Suggested ${s.setting.steps.length} control steps`);
    } catch (e) {
      if (form && e.field && e.field.startsWith('state')) {
        showError(form, e);
      } else {
        this.askError = e;
        this.renderAsk();
      }
      announce(e.message);
    } finally {
      button.disabled = false;
    }
  }

  renderAircraftAsk(slot) {
    const type = this.modelType;
    const members = (type && type.ask_state && type.ask_state.members) || [];
    const state = lastState(this.observations);
    const fields = stateFields(members, state);
    const button = el('button', {type: 'submit', id: 'ask', disabled: this.session.state !== 'active'},
                      'Ask for the next control steps');
    const form = el('form', {id: 'ask-form', class: 'state-form', novalidate: true, 'aria-labelledby': 'ask-title'},
      el('p', {class: 'hint'}, 'The aircraft\'s current state (the plant\'s observation; every member is required). ' +
        (state ? 'Prefilled with the last state told.' : 'Nothing told yet: enter it.') +
        ' The server learns the dynamics from every told transition and proposes the next held actions.'),
      el('details', {open: !state},
        el('summary', {}, 'Current state'),
        el('div', {class: 'grid'}, fields.map(x => x.f.wrap))),
      button);
    form.addEventListener('submit', ev => {
      ev.preventDefault();
      const body = {state: {}};
      for (const {k, f} of fields) {
        const v = readValue(f.control, 'number');
        if (v !== undefined) body.state[k] = v;
      }
      this.ask(button, body, form);
    });
    const pending = this.pending;
    replace(slot, form,
      this.askError ? this.noSafeSetting(this.askError) : null,
      pending ? aircraftSuggestion(pending, this.session)
              : el('p', {class: 'muted', id: 'no-pending'}, 'No pending suggestion.'));
  }

  noSafeSetting(e) {
    if (e.code !== 'no_safe_setting') {
      return el('p', {class: 'error', role: 'alert'}, `${e.message} (${e.code})`);
    }
    const reason = e.details && e.details.reason;
    const words = noSafeReasonWords(reason);
    return el('div', {class: 'error no-safe', role: 'alert', id: 'no-safe-setting'},
      el('p', {}, el('strong', {}, 'No safe setting. '), 'Nothing is offered instead (the service fails closed).'),
      el('p', {}, 'Reason: ', el('code', {}, reason || 'unspecified'), words ? ` — ${words}.` : ''),
      el('p', {}, e.message));
  }

  provenance(sug) {
    const pv = sug.provenance || {};
    const pred = pv.predicted || {};
    const z = this.posterior ? this.posterior.z : null;
    const amp = sug.setting.amplitude;
    const eps = pv.epsilon ?? (pv.safety && pv.safety.epsilon);
    const words = [];
    if (pred.ds_mean !== undefined) {
      words.push(z ? `Predicted DS ${fmtNumber(pred.ds_mean)} ± ${fmtNumber(z * pred.ds_std)} ` +
                     `(band mean ± ${fmtNumber(z, 2)}·std, std ${fmtNumber(pred.ds_std)}).`
                   : `Predicted DS ${fmtNumber(pred.ds_mean)}, std ${fmtNumber(pred.ds_std)}.`);
    }
    if (pred.probability_safe !== undefined) {
      words.push(`Probability that DS stays at or above the threshold: ${fmtPercent(pred.probability_safe)}` +
                 (eps !== undefined ? ` (ε = ${eps}).` : '.'));
    }
    const lowerEdge = z && pred.ds_mean !== undefined ? ` (band's lower edge ${fmtNumber(pred.ds_mean - z * pred.ds_std)})` : '';
    if (pv.safety_basis === 'declared_safe') {
      words.push(`Declared safe: ${fmtAmp(amp)} V is among the session's declared-safe settings, allowed without the chance constraint${lowerEdge}.`);
    } else if (pv.safety_basis === 'certified') {
      words.push(`Certified: the chance constraint holds at ${fmtAmp(amp)} V${lowerEdge} — the band's lower edge is at or above the threshold.`);
    }
    if (pv.binding_constraint) {
      words.push(`Binding constraint: ${bindingWords(pv.binding_constraint)} (${pv.binding_constraint}).`);
    }
    const policy = pv.policy ? policyWords(pv.policy) : '';
    if (pv.milp) {
      words.push(`Policy ${policy}: solver ${pv.milp.solver_status} in ${fmtNumber(1000 * pv.milp.solver_seconds, 1)} ms, ` +
                 `${pv.milp.nodes} nodes, gap ${pv.milp.mip_gap.toExponential(1)}.`);
    } else if (policy) {
      words.push(`Policy ${policy}` + (pv.timing_ms ? `, decided in ${fmtNumber(pv.timing_ms.propose, 1)} ms.` : '.'));
    }
    if (pv.gp) words.push(`Model: a GP on ${pv.gp.data_points} data points (${pv.gp.fit_status}), seed ${pv.seed}.`);
    if (pv.risk) words.push(`Risk budget: this suggestion spends ${JSON.stringify(pv.risk)}.`);
    const lp = sug.milp_url
      ? el('button', {type: 'button', class: 'secondary', on: {click: () => downloadLp(sug)}}, 'Download the MILP (LP)')
      : null;
    return el('div', {class: 'suggestion-card', id: 'suggestion', dataset: {suggestionId: sug.id, amplitude: amp}},
      el('p', {class: 'big'}, 'Suggested amplitude ',
         el('strong', {id: 'suggestion-amplitude', dataset: {value: amp}}, fmtAmp(amp)), ' V'),
      el('ul', {class: 'provenance'}, words.map(w => el('li', {}, w))),
      el('p', {class: 'muted'}, `${sug.id} · ${sug.state} · lease until ${fmtTime(sug.lease_expires_at)}`),
      lp);
  }

  renderRecordForm() {
    const slot = this.slots.record;
    if (this.session.state !== 'active') {
      replace(slot, el('p', {class: 'muted'}, 'An archived session takes no new observations.'));
      return;
    }
    if (this.isAircraft) return this.renderAircraftRecord(slot);
    if (!this.isAdmets) {
      replace(slot, el('p', {}, 'Record observations of this model type through the API.'));
      return;
    }
    const pending = this.pending;
    const key = idempotencyKey();
    const amplitude = field({label: 'Amplitude applied (V)', name: 'amplitude', field: 'setting.amplitude',
                             inputmode: 'decimal', required: true,
                             value: pending ? fmtAmp(pending.setting.amplitude) : '',
                             hint: 'What was actually applied (it may differ from the suggestion).'});
    const ds = field({label: 'Outcome DS', name: 'ds', field: 'outcome.ds', inputmode: 'decimal',
                      hint: 'Required for completed and adverse; none for failed and aborted.'});
    const status = field({label: 'Status', name: 'status', field: 'status', options: STATUSES, value: 'completed'});
    const answers = pending
      ? el('label', {class: 'check'},
           el('input', {type: 'checkbox', name: 'answers', checked: true, 'data-field': 'suggestion_id', id: uid('answers')}),
           ` This answers suggestion ${pending.id} (${fmtAmp(pending.setting.amplitude)} V)`)
      : null;
    const answersBox = answers ? answers.querySelector('input') : null;
    const syncStatus = () => {
      const noData = status.control.value === 'failed' || status.control.value === 'aborted';
      ds.control.disabled = noData;
      if (noData) ds.control.value = '';
    };
    status.control.addEventListener('change', syncStatus);
    const submit = el('button', {type: 'submit', id: 'record'}, 'Record outcome');
    const form = el('form', {id: 'record-form', novalidate: true, 'aria-labelledby': 'record-title',
                             dataset: {idempotencyKey: key}},
      amplitude.wrap, ds.wrap, status.wrap, answers,
      el('p', {class: 'hint'}, 'This form carries its own Idempotency-Key: sending it twice records once.'),
      submit);
    form.addEventListener('submit', async ev => {
      ev.preventDefault();
      if (submit.disabled) return;
      clearErrors(form);
      const body = {setting: {amplitude: readValue(amplitude.control, 'number')}, status: status.control.value};
      const dsValue = readValue(ds.control, 'number');
      if (!ds.control.disabled) body.outcome = dsValue === undefined ? null : {ds: dsValue};
      if (answersBox && answersBox.checked) body.suggestion_id = pending.id;
      if (body.setting.amplitude === undefined) delete body.setting.amplitude;
      await this.postObservation(form, submit, body, key);
    });
    syncStatus();
    replace(slot, form);
  }

  // The aircraft's tell: the held actions applied (prefilled with the pending suggestion's) and
  // the states flown, x_t and one after each step, as JSON from the flight computer.
  renderAircraftRecord(slot) {
    const pending = this.pending;
    const horizon = this.session.space.horizon;
    const key = idempotencyKey();
    const steps = stepFields(horizon, pending ? pending.setting.steps : null);
    const states = field({label: `States flown (JSON: ${horizon + 1} states, x_t and one after each step)`,
                          name: 'states', field: 'outcome.states', type: 'textarea', rows: 5,
                          hint: 'A JSON array of objects with every member of the ask\'s state; none for failed and aborted.'});
    const status = field({label: 'Status', name: 'status', field: 'status', options: STATUSES, value: 'completed'});
    const answers = pending
      ? el('label', {class: 'check'},
           el('input', {type: 'checkbox', name: 'answers', checked: true, 'data-field': 'suggestion_id', id: uid('answers')}),
           ` These are the steps of suggestion ${pending.id}`)
      : null;
    const answersBox = answers ? answers.querySelector('input') : null;
    const syncStatus = () => {
      const noData = status.control.value === 'failed' || status.control.value === 'aborted';
      states.control.disabled = noData;
    };
    status.control.addEventListener('change', syncStatus);
    const submit = el('button', {type: 'submit', id: 'record'}, 'Record outcome');
    const form = el('form', {id: 'record-form', class: 'steps-form', novalidate: true, 'aria-labelledby': 'record-title',
                             dataset: {idempotencyKey: key}},
      el('fieldset', {}, el('legend', {}, 'Held actions applied'), el('div', {class: 'grid'}, steps.map(x => x.f.wrap))),
      states.wrap, status.wrap, answers,
      el('p', {class: 'hint'}, 'This form carries its own Idempotency-Key: sending it twice records once.'),
      submit);
    form.addEventListener('submit', async ev => {
      ev.preventDefault();
      if (submit.disabled) return;
      clearErrors(form);
      const body = {setting: {steps: Array.from({length: horizon}, () => ({}))}, status: status.control.value};
      for (const {s, k, f} of steps) {
        const v = readValue(f.control, 'number');
        if (v !== undefined) body.setting.steps[s][k] = v;
      }
      if (!states.control.disabled) {
        const raw = states.control.value.trim();
        if (!raw) {
          body.outcome = null;
        } else {
          try {
            body.outcome = {states: JSON.parse(raw)};
          } catch (e) {
            showError(form, {field: 'outcome.states', message: `not JSON: ${e.message}`, code: 'invalid_json'});
            return;
          }
        }
      }
      if (answersBox && answersBox.checked) body.suggestion_id = pending.id;
      await this.postObservation(form, submit, body, key);
    });
    syncStatus();
    replace(slot, form);
  }

  // Records one observation from a record form (either model type), under the form's
  // Idempotency-Key, so a double click cannot record twice; on success the page refreshes and the
  // form is rebuilt with a new key, on failure the error is shown on the form and it stays usable.
  async postObservation(form, submit, body, key) {
    submit.disabled = true;
    try {
      const obs = await request('POST', `${sessionPath(this.id)}/observations`,
                                {json: body, headers: {'Idempotency-Key': key}});
      announce(`Recorded observation ${obs.seq}: ${obs.status}`);
      await this.refresh();
      this.renderRecordForm();
      this.renderLimitsForm();
    } catch (e) {
      showError(form, e);
      submit.disabled = false;
    }
  }

  renderObservations() {
    const rows = this.observations.map(o => [String(o.seq), settingText(o.setting),
      o.outcome ? (o.outcome.ds !== undefined ? fmtNumber(o.outcome.ds)
                   : Array.isArray(o.outcome.states) ? `${o.outcome.states.length} states` : JSON.stringify(o.outcome)) : '—',
      el('span', {class: `status status-${o.status}`}, o.status), o.suggestion_id ?? '—', fmtTime(o.created_at)]);
    replace(this.slots.observations, rows.length
      ? table({caption: `${rows.length} observations, oldest first`, className: 'observations-table',
               columns: ['#', this.isAircraft ? 'Held actions' : 'Amplitude (V)', this.isAircraft ? 'Outcome' : 'DS',
                         'Status', 'Suggestion', 'Recorded'], rows, numeric: this.isAircraft ? [0] : [0, 1, 2]})
      : el('p', {class: 'muted'}, this.isAircraft
          ? 'No observations yet. Tell a few transitions flown (an excitation) before the first ask: the model learns from them.'
          : 'No observations yet. Record the safe seeds first (by default 0, 0.5 and 1 V).'));
  }

  renderSuggestions() {
    const rows = this.suggestions.slice().reverse().map(s => {
      const pv = s.provenance || {};
      return [String(s.seq), settingText(s.setting), s.state, pv.safety_basis ?? '—',
        pv.predicted && pv.predicted.probability_safe !== undefined ? fmtPercent(pv.predicted.probability_safe)
          : pv.return_probability !== undefined ? fmtPercent(pv.return_probability) : '—',
        (pv.binding_constraint ?? pv.binding)
          ? el('abbr', {title: bindingWords(pv.binding_constraint ?? pv.binding)}, pv.binding_constraint ?? pv.binding) : '—',
        pv.policy ?? '—', fmtTime(s.created_at),
        s.milp_url ? el('button', {type: 'button', class: 'link', on: {click: () => downloadLp(s)},
                                   'aria-label': `Download the MILP of suggestion ${s.seq} as LP`}, 'LP') : '—'];
    });
    replace(this.slots.suggestions, rows.length
      ? table({caption: `${rows.length} suggestions, newest first`, className: 'suggestions-table',
               columns: ['#', this.isAircraft ? 'Held actions' : 'Amplitude (V)', 'State', 'Basis',
                         this.isAircraft ? 'P(return)' : 'P(safe)', 'Binding', 'Policy', 'Asked', 'MILP'],
               rows, numeric: [0, 1, 4]})
      : el('p', {class: 'muted'}, 'No suggestions yet.'));
  }

  renderLimitsForm() {
    const slot = this.slots.limits;
    const safety = this.session.safety;
    if (!this.isAdmets || this.session.state !== 'active') {
      replace(slot, table({caption: 'Current limits', columns: ['Limit', 'Value'],
                           rows: Object.entries(safety).map(([k, v]) => [k, JSON.stringify(v)])}));
      return;
    }
    const specs = [
      ['hard_max', 'Hard maximum (V)', 'number'], ['max_step', 'Maximum step (V)', 'number'],
      ['threshold', 'Threshold (DS)', 'number'], ['epsilon', 'ε (allowed probability of DS below threshold)', 'number'],
      ['safe_settings', 'Declared-safe settings (V, comma-separated)', 'array'],
      ['safe_below', 'Declared safe below (V; empty: none)', 'number'],
      ['session_risk', 'Session risk budget (empty: none)', 'number'], ['planned_steps', 'Planned steps', 'integer'],
    ].filter(([k]) => k in safety);
    const controls = specs.map(([k, label, kind]) => {
      const v = safety[k];
      const f = field({label, name: k, field: `safety.${k}`, inputmode: kind === 'array' ? undefined : 'decimal',
                       value: v === null ? '' : Array.isArray(v) ? v.map(fmtAmp).join(', ') : String(v)});
      return {k, kind, f};
    });
    const submit = el('button', {type: 'submit'}, 'Change limits');
    const form = el('form', {id: 'limits-form', novalidate: true, 'aria-labelledby': 'limits-title'},
      el('div', {class: 'grid'}, controls.map(c => c.f.wrap)),
      el('p', {class: 'hint'}, 'Only the limits you change are sent; a pending suggestion made under the old limits expires.'),
      submit, el('p', {class: 'result', role: 'status'}));
    form.addEventListener('submit', async ev => {
      ev.preventDefault();
      clearErrors(form);
      const changed = {};
      for (const {k, kind, f} of controls) {
        let v = readValue(f.control, kind);
        if (v === undefined) v = null;
        if (JSON.stringify(v) !== JSON.stringify(safety[k])) changed[k] = v;
      }
      const result = form.querySelector('.result');
      if (!Object.keys(changed).length) {
        result.textContent = 'Nothing changed.';
        return;
      }
      submit.disabled = true;
      try {
        await request('PATCH', sessionPath(this.id), {json: {safety: changed}});
        await this.refresh();
        this.renderRecordForm();
        this.renderLimitsForm();
        announce('Limits changed');
      } catch (e) {
        showError(form, e);
        submit.disabled = false;
      }
    });
    replace(slot, form);
  }

  renderArchive() {
    const slot = this.slots.archive;
    if (this.session.state !== 'active') {
      replace(slot, el('p', {}, 'Archived. Sessions are never deleted.'));
      return;
    }
    const confirm = el('button', {type: 'button', class: 'danger', hidden: true}, 'Yes, archive this session');
    const cancel = el('button', {type: 'button', class: 'secondary', hidden: true}, 'Cancel');
    const start = el('button', {type: 'button', class: 'secondary'}, 'Archive session…');
    const error = el('p', {class: 'error', role: 'alert'});
    start.addEventListener('click', () => {
      start.hidden = true;
      confirm.hidden = false;
      cancel.hidden = false;
      confirm.focus();
    });
    cancel.addEventListener('click', () => {
      start.hidden = false;
      confirm.hidden = true;
      cancel.hidden = true;
      start.focus();
    });
    confirm.addEventListener('click', async () => {
      confirm.disabled = true;
      try {
        await request('POST', `${sessionPath(this.id)}/archive`);
        await this.refresh();
        this.renderRecordForm();
        this.renderLimitsForm();
        announce('Session archived');
      } catch (e) {
        error.textContent = e.message;
        confirm.disabled = false;
      }
    });
    replace(slot, el('p', {class: 'hint'}, 'An archived session keeps its data but takes no new observations or limit changes.'),
            start, ' ', confirm, ' ', cancel, error);
  }
}

// A setting in a table cell: an amplitude in V, a sequence of held actions by its controls.
function settingText(setting) {
  if (!setting) return '—';
  if (setting.amplitude !== undefined) return fmtAmp(setting.amplitude);
  if (Array.isArray(setting.steps)) {
    return setting.steps.map((st, i) => `${i + 1}: ` + CONTROLS.map(([k, t]) => `${t.toLowerCase()} ${fmtNumber(st[k], 2)}`).join(', ')).join(' · ');
  }
  return JSON.stringify(setting);
}

// Fetches a suggestion's LP text with the bearer token and saves it as a file.
async function downloadLp(sug) {
  try {
    const text = await request('GET', sug.milp_url, {headers: {Accept: 'text/plain'}});
    const url = URL.createObjectURL(new Blob([text], {type: 'text/plain'}));
    const a = el('a', {href: url, download: `${sug.id}.lp`, hidden: true});
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
    announce(`Downloaded ${sug.id}.lp`);
  } catch (e) {
    announce(`The MILP could not be downloaded: ${e.message}`);
  }
}
