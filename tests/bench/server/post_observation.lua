-- wrk script: POST observations, each with a fresh Idempotency-Key (unless
-- SAFETUNE_IDEMPOTENCY=0), so every request is a new durable transaction.
--   SAFETUNE_TOKEN=st_... wrk -t1 -c16 -d20s --latency -s post_observation.lua \
--     http://127.0.0.1:PORT/v1/sessions/ID/observations
local token = assert(os.getenv("SAFETUNE_TOKEN"), "set SAFETUNE_TOKEN")
local use_keys = os.getenv("SAFETUNE_IDEMPOTENCY") ~= "0"

local threads = {}
function setup(thread)
  table.insert(threads, thread)
  thread:set("tid", #threads)
end

local counter = 0
local prefix = ""
function init(args)
  prefix = string.format("bench-%d-%d-", tid or 0, os.time())
end

function request()
  counter = counter + 1
  local headers = {
    ["Authorization"] = "Bearer " .. token,
    ["Content-Type"] = "application/json",
  }
  if use_keys then headers["Idempotency-Key"] = prefix .. counter end
  local body = string.format(
    '{"setting":{"amplitude":%.2f},"outcome":{"ds":%.3f},"status":"completed"}',
    (counter % 400) / 100, ((counter % 2000) - 1000) / 1000)
  return wrk.format("POST", nil, headers, body)
end
