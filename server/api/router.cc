#include "server/api/router.h"

#include <algorithm>
#include <sstream>

#include "server/api/text.h"
#include "server/service/crypto.h"

namespace safetune::api {

namespace {

std::vector<std::string> SplitPath(const std::string& path) {
  std::vector<std::string> parts;
  std::string cur;
  for (std::size_t i = 1; i <= path.size(); ++i) {
    if (i == path.size() || path[i] == '/') {
      parts.push_back(cur);
      cur.clear();
    } else {
      cur.push_back(path[i]);
    }
  }
  return parts;
}

bool MatchPattern(const std::string& pattern, const std::vector<std::string>& parts,
                  std::map<std::string, std::string>* params) {
  const std::vector<std::string> pat = SplitPath(pattern);
  if (pat.size() != parts.size()) return false;
  std::map<std::string, std::string> found;
  for (std::size_t i = 0; i < pat.size(); ++i) {
    if (pat[i].size() > 2 && pat[i].front() == '{' && pat[i].back() == '}') {
      if (parts[i].empty()) return false;
      found[pat[i].substr(1, pat[i].size() - 2)] = parts[i];
    } else if (pat[i] != parts[i]) {
      return false;
    }
  }
  *params = std::move(found);
  return true;
}

}  // namespace

bool PercentDecode(const std::string& in, std::string* out) {
  out->clear();
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (in[i] == '%') {
      if (i + 2 >= in.size()) return false;
      const int hi = service::HexDigitValue(in[i + 1]);
      const int lo = service::HexDigitValue(in[i + 2]);
      if (hi < 0 || lo < 0) return false;
      out->push_back(static_cast<char>(hi * 16 + lo));
      i += 2;
    } else if (in[i] == '+') {
      out->push_back(' ');
    } else {
      out->push_back(in[i]);
    }
  }
  return true;
}

void Router::Add(Route route) { routes_.push_back(std::move(route)); }

RouteMatch Router::Match(const std::string& method, const std::string& target) const {
  RouteMatch m;
  if (!IsValidUtf8(target)) {
    m.status = 400;
    m.bad_encoding = true;
    m.bad_query_reason = "the request target is not valid UTF-8";
    return m;
  }
  const std::size_t q = target.find('?');
  const std::string path = target.substr(0, q);
  if (path.empty() || path[0] != '/') {
    m.status = 404;
    return m;
  }
  if (q != std::string::npos) {
    std::stringstream ss(target.substr(q + 1));
    std::string pair;
    while (std::getline(ss, pair, '&')) {
      if (pair.empty()) continue;
      const std::size_t eq = pair.find('=');
      std::string key;
      std::string value;
      if (!PercentDecode(pair.substr(0, eq), &key) ||
          !PercentDecode(eq == std::string::npos ? "" : pair.substr(eq + 1), &value)) {
        m.status = 400;
        m.bad_query_reason = "the query string has a malformed %-escape";
        return m;
      }
      if (!IsValidUtf8(key) || !IsValidUtf8(value)) {
        m.status = 400;
        m.bad_encoding = true;
        m.bad_query_reason = "a query parameter is not valid UTF-8 once %-decoded";
        return m;
      }
      m.params.query[key] = value;
    }
  }
  const std::vector<std::string> parts = SplitPath(path);
  std::vector<std::string> allowed;
  for (const Route& r : routes_) {
    std::map<std::string, std::string> params;
    if (!MatchPattern(r.pattern, parts, &params)) continue;
    if (r.method == method) {
      m.route = &r;
      m.params.path = std::move(params);
      m.status = 200;
      return m;
    }
    allowed.push_back(r.method);
  }
  std::sort(allowed.begin(), allowed.end());
  for (const std::string& a : allowed) m.allow += (m.allow.empty() ? "" : ", ") + a;
  m.status = allowed.empty() ? 404 : 405;
  return m;
}

}  // namespace safetune::api
