#include "server/cli/token_issuer.h"

#include "server/api/api.h"
#include "server/service/crypto.h"
#include "server/store/repository.h"

namespace safetune::cli {

namespace {
std::string IssueInTransaction(store::Connection& conn, const std::string& principal,
                               const std::string& action) {
  const std::string now = api::NowUtc();
  const store::PrincipalRow p = store::UpsertPrincipal(conn, principal, now);
  const service::IssuedToken t = service::IssueToken();
  store::InsertToken(conn, t.token_id, p.id, t.secret_sha256, now);
  store::AppendAudit(conn, {p.id, action, "token:" + t.token_id, std::nullopt, std::nullopt}, now);
  return t.token;
}
}  // namespace

std::optional<std::string> IssueToken(store::Database& db, const std::string& principal,
                                      std::string* why) {
  try {
    store::Database::Lease conn = db.Acquire();
    store::WriteTransaction tx(conn);
    std::string token = IssueInTransaction(*conn, principal, "token.create");
    tx.Commit();
    return token;
  } catch (const store::StoreError& e) {
    *why = e.what();
    return std::nullopt;
  }
}

std::optional<std::string> IssueFirstTokenIfNone(store::Database& db, const std::string& principal,
                                                 std::string* why) {
  why->clear();
  try {
    store::Database::Lease conn = db.Acquire();
    store::WriteTransaction tx(conn);
    store::Statement count = conn->Prepare("SELECT count(*) FROM tokens");
    count.Step();
    if (count.Int(0) > 0) return std::nullopt;
    std::string token = IssueInTransaction(*conn, principal, "token.create_first");
    tx.Commit();
    return token;
  } catch (const store::StoreError& e) {
    *why = e.what();
    return std::nullopt;
  }
}

}  // namespace safetune::cli
