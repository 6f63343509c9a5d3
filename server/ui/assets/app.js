// The console's entry point: sign-in, the hash router and sign-out.
//   #/sessions[?subject=S]   the sessions list and the create form
//   #/sessions/ses_...       one session (chart, ask, record outcome, observations, limits)
//   #/replays                a batch replay of a dataset CSV
import {request, token, setUnauthorizedHandler} from './api.js';
import {el, field, replace, announce} from './dom.js';
import {renderSessions} from './sessions.js';
import {renderSession} from './session_page.js';
import {renderReplays} from './replays.js';

const main = document.getElementById('main');
const nav = document.getElementById('nav');
const signOutButton = document.getElementById('sign-out');

function renderSignIn(message) {
  const t = field({label: 'Access token', name: 'token', type: 'password', required: true,
                   autocomplete: 'off',
                   hint: 'The bearer token from `safetune token create`, or the first start\'s ' +
                         '<db>.admin-token file. Kept in this tab only (sessionStorage) until you sign out.'});
  const submit = el('button', {type: 'submit'}, 'Sign in');
  const form = el('form', {class: 'card narrow', id: 'sign-in', 'aria-labelledby': 'sign-in-title'},
    el('h1', {id: 'sign-in-title'}, 'Sign in'),
    message ? el('p', {class: 'notice', role: 'status'}, message) : null,
    t.wrap, submit);
  form.addEventListener('submit', async ev => {
    ev.preventDefault();
    const value = t.control.value.trim();
    if (!value) return;
    submit.disabled = true;
    t.error.textContent = '';
    try {
      await request('GET', '/v1/model-types', {tokenOverride: value});
      token.set(value);
      announce('Signed in');
      if (!location.hash || location.hash === '#/' || location.hash === '#') location.hash = '#/sessions';
      else route();
    } catch (e) {
      t.error.textContent = e.status === 401 ? 'This token is not valid (unknown, expired or revoked).' : e.message;
      t.control.focus();
    } finally {
      submit.disabled = false;
    }
  });
  replace(main, form);
  t.control.focus();
}

function route() {
  const signedIn = Boolean(token.get());
  nav.hidden = !signedIn;
  signOutButton.hidden = !signedIn;
  if (!signedIn) return renderSignIn();
  const hash = location.hash || '#/sessions';
  for (const a of nav.querySelectorAll('a')) {
    if (hash.startsWith(a.getAttribute('href'))) a.setAttribute('aria-current', 'page');
    else a.removeAttribute('aria-current');
  }
  const session = hash.match(/^#\/sessions\/([A-Za-z0-9_]+)$/);
  if (session) return renderSession(main, session[1]);
  if (hash.startsWith('#/replays')) return renderReplays(main);
  const query = new URLSearchParams(hash.includes('?') ? hash.slice(hash.indexOf('?') + 1) : '');
  return renderSessions(main, {subject: query.get('subject') || ''});
}

function signOut(message) {
  token.clear();
  nav.hidden = true;
  signOutButton.hidden = true;
  history.replaceState(null, '', location.pathname);
  renderSignIn(message);
}

signOutButton.addEventListener('click', () => signOut('Signed out. The token was removed from this tab.'));
setUnauthorizedHandler(e => signOut(`Signed out: ${e.message}`));
window.addEventListener('hashchange', route);
route();
