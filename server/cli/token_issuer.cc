#include "server/cli/token_issuer.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <vector>

#include "engine/common/write_file_atomically.h"
#include "server/api/api.h"
#include "server/service/crypto.h"
#include "server/store/repository.h"

namespace safetune::cli {

namespace {
std::string IssueInTransaction(store::Connection& conn, const TokenSpec& spec,
                               const std::string& action) {
  const std::string now = api::NowUtc();
  const store::PrincipalRow p = store::UpsertPrincipal(conn, spec.principal, now);
  const service::IssuedToken t = service::IssueToken();
  store::NewToken row;
  row.token_id = t.token_id;
  row.principal_id = p.id;
  row.secret_sha256 = t.secret_sha256;
  row.name = spec.label;
  row.scope = api::ToString(spec.scope);
  row.expires_at = spec.expires_at;
  store::InsertToken(conn, row, now);
  nlohmann::json detail = {
      {"scope", row.scope},
      {"expires_at", spec.expires_at ? nlohmann::json(*spec.expires_at) : nlohmann::json(nullptr)}};
  store::AppendAudit(conn, {p.id, action, "token:" + t.token_id, std::nullopt, detail.dump()}, now);
  return t.token;
}
}  // namespace

std::optional<std::string> IssueToken(store::Database& db, const TokenSpec& spec,
                                      std::string* why) {
  try {
    store::Database::Lease conn = db.Acquire();
    store::WriteTransaction tx(conn);
    std::string token = IssueInTransaction(*conn, spec, "token.create");
    tx.Commit();
    return token;
  } catch (const store::StoreError& e) {
    *why = e.what();
    return std::nullopt;
  }
}

std::optional<std::string> IssueToken(store::Database& db, const std::string& principal,
                                      std::string* why) {
  return IssueToken(db, TokenSpec{principal, std::nullopt, api::Scope::kAdmin, std::nullopt}, why);
}

std::optional<std::optional<std::chrono::seconds>> ParseLifetime(const std::string& text,
                                                                 std::string* why) {
  if (text == "never") return std::optional<std::chrono::seconds>();
  const auto bad = [&] {
    *why = "expiry must look like 90d, 12h or never, got '" + text + "'";
    return std::nullopt;
  };
  if (text.size() < 2 || text.size() > 6) return bad();
  const char unit = text.back();
  if (unit != 'd' && unit != 'h') return bad();
  long long n = 0;
  for (std::size_t i = 0; i + 1 < text.size(); ++i) {
    if (text[i] < '0' || text[i] > '9') return bad();
    n = n * 10 + (text[i] - '0');
  }
  const long long hours = unit == 'd' ? n * 24 : n;
  if (hours < 1 || hours > 3650LL * 24) {
    *why = "expiry must be between 1h and 3650d, got '" + text + "'";
    return std::nullopt;
  }
  return std::optional<std::chrono::seconds>(std::chrono::hours(hours));
}

FirstTokenSummary IssueFirstTokenIfNone(store::Database& db, const std::string& principal,
                                        const TokenDelivery& deliver) {
  FirstTokenSummary summary;
  try {
    store::Database::Lease conn = db.Acquire();
    store::WriteTransaction tx(conn);
    store::Statement count = conn->Prepare("SELECT count(*) FROM tokens");
    count.Step();
    if (count.Int(0) > 0) {
      summary.status = FirstTokenStatus::kNotNeeded;
      return summary;
    }
    const std::string token = IssueInTransaction(
        *conn, TokenSpec{principal, "first admin token", api::Scope::kAdmin, std::nullopt},
        "token.create_first");
    if (!deliver(token, &summary.message)) return summary;  // rolls back
    tx.Commit();
    summary.status = FirstTokenStatus::kIssued;
  } catch (const store::StoreError& e) {
    summary.message = e.what();
  }
  return summary;
}

bool WriteSecretFile(const std::filesystem::path& path, const std::string& text, std::string* why) {
  return WriteFileAtomically(path, text, why, {.mode = S_IRUSR | S_IWUSR});
}

}  // namespace safetune::cli
