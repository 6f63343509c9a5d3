// `safetune token create | list | revoke`: the bearer tokens of a database.
//
//   safetune token create --name NAME [--scope read|clinician|admin] [--expires 90d|12h|never]
//   safetune token list [--json]
//   safetune token revoke ID
//
// A token's secret is printed once, by `create`, and never again (only its SHA-256 is stored).
// These commands open the database directly: run them on the server's machine, as the user
// that owns the database file. A running server sees a new or revoked token at once.
#include <iomanip>
#include <iostream>

#include "server/api/api.h"
#include "server/cli/args.h"
#include "server/cli/commands.h"
#include "server/cli/token_issuer.h"
#include "server/store/repository.h"

namespace safetune::cli {

namespace {

const FlagSpec kDbFlag = {"db", "PATH", "./safetune.db", "SQLite database file"};

constexpr const char* kTokenUsage =
    "usage: safetune token COMMAND [FLAGS]   (safetune token COMMAND --help for its flags)\n\n"
    "commands:\n"
    "  create --name NAME [--scope S] [--expires E]   issue a token and print it once\n"
    "  list [--json]                                  every token (never a secret)\n"
    "  revoke ID                                      revoke a token at once\n\n"
    "scopes: read (GET only), clinician (sessions, observations, suggestions; the default),\n"
    "        admin (everything, including replays)\n";

std::unique_ptr<store::Database> OpenDb(const ParsedArgs& args, const std::string& command) {
  store::Database::Options options;
  options.path = args.Get("db");
  options.connections = 1;
  std::string why;
  std::unique_ptr<store::Database> db = store::Database::Open(options, &why);
  if (!db) std::cerr << "safetune token " << command << ": " << why << "\n";
  return db;
}

std::string OrDash(const std::optional<std::string>& v) { return v ? *v : "-"; }

}  // namespace

int RunToken(const std::vector<std::string>& argv) {
  if (!argv.empty() && (argv[0] == "--help" || argv[0] == "-h" || argv[0] == "help")) {
    std::cout << kTokenUsage;
    return 0;
  }
  if (argv.empty()) {
    std::cerr << kTokenUsage;
    return 2;
  }
  std::cerr << "safetune token: unknown command '" << argv[0] << "'\n\n" << kTokenUsage;
  return 2;
}

int RunTokenCreate(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {
      kDbFlag,
      {"name", "NAME", "", "the principal (created if new), e.g. a clinician or an integration"},
      {"scope", "read|clinician|admin", "clinician", "what the token may do"},
      {"expires", "Nd|Nh|never", "90d", "lifetime"},
      {"label", "TEXT", "", "a note on this token, shown by token list"}};
  TokenSpec spec;
  std::string scope_name;
  std::string expires;
  CommandLine cl(
      "token create",
      "usage: safetune token create --name NAME [--scope S] [--expires E] [--db PATH]\n\n", kFlags,
      "\nPrints the token (st_...) once on stdout; store it now.\n");
  if (const std::optional<int> exit =
          cl.Parse(argv, {BindString("name", &spec.principal), BindString("scope", &scope_name),
                          BindString("expires", &expires)}))
    return *exit;
  const ParsedArgs& args = cl.args();
  if (spec.principal.empty() || spec.principal.size() > 128) {
    return cl.UsageError("--name is required (1 to 128 characters)");
  }
  const std::optional<api::Scope> scope = api::ParseScope(scope_name);
  if (!scope) {
    return cl.UsageError("--scope must be read, clinician or admin, got '" + scope_name + "'");
  }
  spec.scope = *scope;
  std::string why;
  const auto lifetime = ParseLifetime(expires, &why);
  if (!lifetime) return cl.UsageError("--expires: " + why);
  if (*lifetime) spec.expires_at = api::UtcAfter(static_cast<int>((*lifetime)->count()));
  if (args.Has("label")) {
    const std::string label = args.Get("label");
    if (label.size() > 128) return cl.UsageError("--label must be at most 128 characters");
    spec.label = label;
  }
  std::unique_ptr<store::Database> db = OpenDb(args, "create");
  if (!db) return 1;
  std::optional<std::string> token = IssueToken(*db, spec, &why);
  if (!token) return cl.Failure(why);
  std::cout << *token << "\n";
  std::cerr << "token " << token->substr(3, 16) << " for principal '" << spec.principal
            << "', scope " << api::ToString(spec.scope) << ", expires "
            << spec.expires_at.value_or("never") << "\n";
  return 0;
}

int RunTokenList(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {kDbFlag, {"json", "", "", "one JSON array"}};
  bool json = false;
  CommandLine cl("token list", "usage: safetune token list [--json] [--db PATH]\n\n", kFlags,
                 "\nlast_used is recorded at most once a minute per token.\n");
  if (const std::optional<int> exit = cl.Parse(argv, {BindBool("json", &json)})) return *exit;
  std::unique_ptr<store::Database> db = OpenDb(cl.args(), "list");
  if (!db) return 1;
  std::vector<store::TokenRow> rows;
  try {
    store::Database::Lease conn = db->Acquire();
    rows = store::ListTokens(*conn);
  } catch (const store::StoreError& e) {
    std::cerr << "safetune token list: " << e.what() << "\n";
    return 1;
  }
  const std::string now = api::NowUtc();
  const auto state = [&](const store::TokenRow& r) {
    if (r.revoked) return "revoked";
    if (r.expires_at && *r.expires_at <= now) return "expired";
    return "active";
  };
  if (json) {
    nlohmann::json out = nlohmann::json::array();
    const auto opt = [](const std::optional<std::string>& v) {
      return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
    };
    for (const store::TokenRow& r : rows) {
      out.push_back({{"id", r.token_id},
                     {"principal", r.principal_name},
                     {"label", opt(r.name)},
                     {"scope", r.scope},
                     {"state", state(r)},
                     {"created_at", r.created_at},
                     {"expires_at", opt(r.expires_at)},
                     {"last_used_at", opt(r.last_used_at)},
                     {"revoked_at", opt(r.revoked_at)}});
    }
    std::cout << out.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
    return 0;
  }
  std::cout << std::left << std::setw(18) << "ID" << std::setw(20) << "PRINCIPAL" << std::setw(11)
            << "SCOPE" << std::setw(9) << "STATE" << std::setw(26) << "CREATED" << std::setw(26)
            << "EXPIRES" << std::setw(26) << "LAST USED" << std::setw(26) << "REVOKED"
            << "LABEL\n";
  for (const store::TokenRow& r : rows) {
    std::cout << std::setw(18) << r.token_id << std::setw(20) << r.principal_name << std::setw(11)
              << r.scope << std::setw(9) << state(r) << std::setw(26) << r.created_at
              << std::setw(26) << r.expires_at.value_or("never") << std::setw(26)
              << OrDash(r.last_used_at) << std::setw(26) << OrDash(r.revoked_at) << OrDash(r.name)
              << "\n";
  }
  return 0;
}

int RunTokenRevoke(const std::vector<std::string>& argv) {
  static const std::vector<FlagSpec> kFlags = {kDbFlag};
  CommandLine cl("token revoke", "usage: safetune token revoke ID [--db PATH]\n\n", kFlags,
                 "\nID is the token's id as shown by token list (the 16 hex digits after st_).\n"
                 "A revoked token is refused (401) from the next request on.\n",
                 /*max_positional=*/1);
  if (const std::optional<int> exit = cl.Parse(argv)) return *exit;
  const ParsedArgs& args = cl.args();
  if (args.positional().empty()) {
    return cl.UsageError("the token ID is required (see safetune token list)");
  }
  std::string id = args.positional()[0];
  // Accept a whole token too (st_<id>_<secret>): only its id is used.
  if (id.rfind("st_", 0) == 0) id = id.substr(3, 16);
  std::unique_ptr<store::Database> db = OpenDb(args, "revoke");
  if (!db) return 1;
  try {
    store::Database::Lease conn = db->Acquire();
    store::WriteTransaction tx(conn);
    const std::optional<store::TokenRow> row = store::FindToken(*conn, id);
    if (!row) {
      std::cerr << "safetune token revoke: no token '" << id << "' (see safetune token list)\n";
      return 1;
    }
    if (row->revoked) {
      std::cout << "token " << id << " was already revoked at " << *row->revoked_at << "\n";
      return 0;
    }
    const std::string now = api::NowUtc();
    store::RevokeToken(*conn, id, now);
    store::AppendAudit(
        *conn, {row->principal_id, "token.revoke", "token:" + id, std::nullopt, std::nullopt}, now);
    tx.Commit();
    std::cout << "revoked token " << id << " of principal '" << row->principal_name << "'\n";
  } catch (const store::StoreError& e) {
    std::cerr << "safetune token revoke: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace safetune::cli
