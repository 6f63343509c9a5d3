-- wrk script for soak.sh: a clinical mix over SAFETUNE_SESSIONS (comma-separated ids):
--   45 % GET session, 10 % GET observations (a page), 5 % GET posterior,
--   35 % POST observation (a fresh Idempotency-Key each: a new durable row),
--    5 % POST suggestion (lease 1 s, so pending leases expire instead of piling up).
-- Every response is classified; done() prints one JSON line "SOAK {...}" with the counts.
local token = assert(os.getenv("SAFETUNE_TOKEN"), "set SAFETUNE_TOKEN")
local sessions_env = assert(os.getenv("SAFETUNE_SESSIONS"), "set SAFETUNE_SESSIONS")

local threads = {}
function setup(thread)
  table.insert(threads, thread)
  thread:set("tid", #threads)
end

local sessions = {}
local counter = 0
local prefix = ""
-- counts, read by done() through thread:get
acked_obs = 0
suggestions = 0
s2xx = 0
s4xx = 0
s503 = 0
s503_no_retry = 0
s5xx_other = 0
statuses = ""

function init(args)
  for id in string.gmatch(sessions_env, "[^,]+") do table.insert(sessions, id) end
  prefix = string.format("soak-%d-%d-", tid or 0, os.time())
  math.randomseed(os.time() + (tid or 0))
end

local auth = nil
function request()
  counter = counter + 1
  auth = auth or ("Bearer " .. token)
  local sid = sessions[math.random(#sessions)]
  local r = math.random(100)
  local base = "/v1/sessions/" .. sid
  if r <= 45 then
    return wrk.format("GET", base, {["Authorization"] = auth})
  elseif r <= 55 then
    return wrk.format("GET", base .. "/observations?page_size=50", {["Authorization"] = auth})
  elseif r <= 60 then
    return wrk.format("GET", base .. "/posterior", {["Authorization"] = auth})
  elseif r <= 95 then
    local body = string.format(
      '{"setting":{"amplitude":%.2f},"outcome":{"ds":%.3f},"status":"completed"}',
      (counter % 300) / 100, ((counter % 700) - 200) / 1000)
    return wrk.format("POST", base .. "/observations",
                      {["Authorization"] = auth, ["Content-Type"] = "application/json",
                       ["Idempotency-Key"] = prefix .. counter}, body)
  else
    return wrk.format("POST", base .. "/suggestions",
                      {["Authorization"] = auth, ["Content-Type"] = "application/json"},
                      '{"lease_seconds":1}')
  end
end

local seen = {}
function response(status, headers, body)
  if status >= 200 and status < 300 then
    s2xx = s2xx + 1
    if status == 201 and body ~= nil then
      if string.find(body, '"provenance"', 1, true) then
        suggestions = suggestions + 1
      elseif string.find(body, '"outcome"', 1, true) then
        acked_obs = acked_obs + 1
      end
    end
  elseif status == 503 then
    s503 = s503 + 1
    if headers["Retry-After"] == nil then s503_no_retry = s503_no_retry + 1 end
  elseif status >= 500 then
    s5xx_other = s5xx_other + 1
  else
    s4xx = s4xx + 1
  end
  if not seen[status] then
    seen[status] = true
    statuses = statuses .. status .. " "
  end
end

function done(summary, latency, requests)
  local t = {acked_obs = 0, suggestions = 0, s2xx = 0, s4xx = 0, s503 = 0, s503_no_retry = 0,
             s5xx_other = 0}
  local codes = ""
  for _, thread in ipairs(threads) do
    for k, _ in pairs(t) do t[k] = t[k] + (thread:get(k) or 0) end
    codes = codes .. (thread:get("statuses") or "")
  end
  io.write(string.format(
    'SOAK {"requests":%d,"duration_s":%.1f,"rps":%.1f,"p50_ms":%.2f,"p99_ms":%.2f,' ..
    '"max_ms":%.2f,"acked_observations":%d,"suggestions":%d,"s2xx":%d,"s4xx":%d,' ..
    '"s503":%d,"s503_without_retry_after":%d,"s5xx_other":%d,"socket_errors":%d,' ..
    '"timeouts":%d,"statuses":"%s"}\n',
    summary.requests, summary.duration / 1e6, summary.requests / (summary.duration / 1e6),
    latency:percentile(50) / 1000, latency:percentile(99) / 1000, latency.max / 1000,
    t.acked_obs, t.suggestions, t.s2xx, t.s4xx, t.s503, t.s503_no_retry, t.s5xx_other,
    summary.errors.connect + summary.errors.read + summary.errors.write, summary.errors.timeout,
    codes))
end
