// The console's routes: GET / and /ui (redirects to /ui/), /ui/ (index.html) and /ui/{asset},
// served from the embedded assets (assets.h), public (the assets hold no data; every /v1 call
// the console makes carries the signed-in user's bearer token), inline on the network thread
// (a lookup in a sorted table, no I/O).
//
// Every console response carries a strict Content-Security-Policy (kConsoleCsp: scripts, styles,
// images and fetches from this origin only, no inline script or style, no eval, no plugins, no
// framing, forms post nowhere), Referrer-Policy: no-referrer, X-Frame-Options: DENY and
// Cross-Origin-Opener-Policy / Resource-Policy: same-origin; the HTTP layer adds
// X-Content-Type-Options: nosniff. The API's CORS stays closed: no route sends
// Access-Control-Allow-Origin, so another origin's page cannot read any /v1 answer.
#pragma once

#include "server/api/routes.h"

namespace safetune::ui {

inline constexpr const char* kConsoleCsp =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; "
    "connect-src 'self'; form-action 'none'; base-uri 'none'; frame-ancestors 'none'";

// Adds the console's routes to `sink` (Api's route table).
void AddConsoleRoutes(api::RouteSink& sink);

}  // namespace safetune::ui
