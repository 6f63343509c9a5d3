// Plain words for the API's codes: binding constraints, no_safe_setting reasons, policies and
// audit actions. The codes themselves stay visible beside the words (a clinician can quote them
// to a developer); an unknown code is shown as it is. Sources: models/admets (provenance),
// engine/policy/grid_safe_set.cc (SafeSet::BindingConstraint, ReasonCode),
// engine/safety/grid_safety.cc (InfeasibleFamily), engine/milp/safe_action_milp.cc (the
// aircraft's families) and docs/decisions/safety.md.

// One binding-constraint family: what stopped the suggestion from moving further.
const BINDING = {
  none: 'no constraint was binding (the policy chose freely inside the allowed settings)',
  chance: 'the chance constraint: a neighbouring setting is not probably safe enough',
  hard_limit: 'the hard limit: a neighbouring setting is beyond the hard maximum',
  hard_max: 'the hard maximum',
  max_step: 'the maximum step from the last safe setting',
  space: 'the edge of the parameter space',
  risk_budget_spent: 'the session\'s risk budget is spent: only declared-safe settings may be suggested',
  no_safe_anchor: 'no observation has been safe yet: only declared-safe settings may be suggested',
  certified_allowed: 'settings certified by the chance constraint may be suggested',
  declared_safe: 'a declared-safe setting',
  // The aircraft's families (the MILP over held actions).
  box: 'a control is at the edge of its range (trim ± half range)',
  rate: 'a control changes as fast as the rate limit allows',
  linear: 'a linear limit on the actions',
  no_safe_action: 'no sequence of actions returns to the sphere of safety with the required probability',
};

// Why nothing may be suggested (409 no_safe_setting, details.reason).
const NO_SAFE_REASON = {
  no_safe_anchor: 'no observation so far was safe, so the step limit has nothing to start from, ' +
                  'and no declared-safe setting is reachable',
  risk_budget_spent: 'the session\'s risk budget is spent and no declared-safe setting is reachable',
  chance: 'no setting is probably safe enough',
  hard_limit: 'no setting lies within the hard limits',
  max_step: 'no setting lies within the maximum step of the last safe setting',
  no_safe_action: BINDING.no_safe_action,
};

const POLICY = {
  meta: 'the MILP over the meta-learned Q-network',
  bao: 'Bayesian optimization with a safe set',
  safeopt: 'SafeOpt: expands the safe set',
  metabo: 'Meta BO: a learned acquisition function',
  lal: 'learning active learning (a regression forest)',
  uncertainty: 'the most uncertain allowed choice',
  diversity: 'the allowed choice farthest from what was tried',
  random: 'a random allowed choice',
  passive: 'holds steady: the safest predicted return',
};

const AUDIT_ACTION = {
  'session.create': 'session created',
  'session.patch': 'limits changed',
  'session.archive': 'session archived',
  'observation.create': 'outcome recorded',
  'suggestion.create': 'setting suggested',
  'session.read': 'session viewed',
  'sessions.list': 'sessions listed',
  'observations.read': 'observations viewed',
  'suggestions.read': 'suggestions viewed',
  'suggestion.read': 'one suggestion viewed',
  'suggestion_milp.read': 'MILP downloaded',
  'posterior.read': 'posterior viewed',
  'audit.read': 'audit trail viewed',
};

function split(code) {
  return String(code).split(/[,+]/).map(s => s.trim()).filter(Boolean);
}

// 'chance,max_step' or 'chance+hard_limit' -> 'the chance constraint … and the maximum step …'.
export function bindingWords(code) {
  if (code === null || code === undefined || code === '') return '—';
  return split(code).map(c => BINDING[c] || c).join('; and ');
}

export function noSafeReasonWords(code) {
  if (!code) return '';
  const parts = split(code);
  return parts.map(c => NO_SAFE_REASON[c] || BINDING[c] || c).join('; and ');
}

export function policyWords(name) {
  return POLICY[name] ? `${name} (${POLICY[name]})` : String(name ?? '—');
}

export function auditActionWords(action) {
  return AUDIT_ACTION[action] || String(action);
}

export function isReadAction(action) {
  return /\.(read|list)$/.test(String(action));
}
