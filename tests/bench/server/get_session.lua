-- wrk script: GET one session with the bearer token from $SAFETUNE_TOKEN.
--   SAFETUNE_TOKEN=st_... wrk -t1 -c16 -d20s --latency -s get_session.lua http://127.0.0.1:PORT/v1/sessions/ID
wrk.method = "GET"
wrk.headers["Authorization"] = "Bearer " .. assert(os.getenv("SAFETUNE_TOKEN"), "set SAFETUNE_TOKEN")
