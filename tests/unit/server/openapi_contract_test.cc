// The OpenAPI contract: api/openapi.yaml and the router must name the same (method, path) pairs.
//
// The spec is the document integrators code against; the router is what the server does. This
// test fails in both directions: a route the spec does not describe, and a spec operation the
// router lacks. No YAML library is available, so the `paths:` block is read with a small
// line-based reader: path keys are indented two spaces, HTTP-method keys four.
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "models/model_type.h"
#include "server/api/api.h"
#include "server/api/metrics.h"
#include "server/store/database.h"

namespace safetune::api {
namespace {

using Operation = std::pair<std::string, std::string>;  // (METHOD, /path/{pattern})

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int Indent(const std::string& line) {
  int n = 0;
  while (n < static_cast<int>(line.size()) && line[n] == ' ') ++n;
  return n;
}

bool IsBlankOrComment(const std::string& line) {
  const int n = Indent(line);
  return n == static_cast<int>(line.size()) || line[n] == '#';
}

// "  '/v1/sessions/{id}':  # comment" -> "/v1/sessions/{id}"; empty when the line is not a
// plain "key:" mapping entry (e.g. "key: value").
std::string MappingKey(const std::string& line) {
  std::string s = line.substr(Indent(line));
  if (const auto hash = s.find(" #"); hash != std::string::npos) s = s.substr(0, hash);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\r')) s.pop_back();
  if (s.empty() || s.back() != ':') return "";
  s.pop_back();
  if (s.size() >= 2 && (s.front() == '\'' || s.front() == '"') && s.back() == s.front()) {
    s = s.substr(1, s.size() - 2);
  }
  return s;
}

struct SpecPaths {
  std::set<Operation> operations;
  // An operation's one-line `security:` value, e.g. "[{bearerAuth: [read]}]" or "[]".
  std::map<Operation, std::string> security;
  std::vector<std::string> duplicates;
  int path_count = 0;
};

SpecPaths ReadSpecPaths(const std::string& yaml) {
  static const std::set<std::string> kMethods = {"get",   "put",  "post",    "delete",
                                                 "patch", "head", "options", "trace"};
  SpecPaths out;
  std::istringstream in(yaml);
  std::string line;
  bool in_paths = false;
  std::string current_path;
  std::optional<Operation> current_op;
  while (std::getline(in, line)) {
    if (IsBlankOrComment(line)) continue;
    const int indent = Indent(line);
    if (indent == 0) {
      in_paths = MappingKey(line) == "paths";
      current_path.clear();
      continue;
    }
    if (!in_paths) continue;
    if (indent == 2) {
      current_path = MappingKey(line);
      current_op.reset();
      if (!current_path.empty()) ++out.path_count;
    } else if (indent == 4 && !current_path.empty()) {
      const std::string key = MappingKey(line);
      current_op.reset();
      if (kMethods.count(key) == 0) continue;  // parameters, summary, ...
      std::string method = key;
      for (char& c : method) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
      current_op = Operation{method, current_path};
      if (!out.operations.insert(*current_op).second) {
        out.duplicates.push_back(method + " " + current_path);
      }
    } else if (indent == 6 && current_op && line.compare(6, 10, "security: ") == 0) {
      std::string value = line.substr(16);
      while (!value.empty() && (value.back() == ' ' || value.back() == '\r')) value.pop_back();
      out.security[*current_op] = value;
    }
  }
  return out;
}

std::string Describe(const std::set<Operation>& ops) {
  std::string s;
  for (const auto& [method, path] : ops) s += "\n  " + method + " " + path;
  return s;
}

// components.schemas, line-based like the paths: schema names are keys indented four spaces
// under `  schemas:`; for each, the `$ref` targets listed directly under its `oneOf:` or
// `anyOf:` (six spaces), with which of the two it is.
struct SchemaBranches {
  std::string combinator;         // "oneOf" or "anyOf" (empty: neither)
  std::vector<std::string> refs;  // "#/components/schemas/X" -> "X"
};
std::map<std::string, SchemaBranches> ReadSchemaBranches(const std::string& yaml) {
  std::map<std::string, SchemaBranches> out;
  std::istringstream in(yaml);
  std::string line;
  bool in_components = false, in_schemas = false, in_branches = false;
  std::string current;
  const std::string kPrefix = "- $ref: '#/components/schemas/";
  while (std::getline(in, line)) {
    if (IsBlankOrComment(line)) continue;
    const int indent = Indent(line);
    if (indent == 0) {
      in_components = MappingKey(line) == "components";
      in_schemas = false;
      continue;
    }
    if (!in_components) continue;
    if (indent == 2) {
      in_schemas = MappingKey(line) == "schemas";
      current.clear();
      continue;
    }
    if (!in_schemas) continue;
    if (indent == 4) {
      current = MappingKey(line);
      in_branches = false;
      if (!current.empty()) out[current];
    } else if (indent == 6 && !current.empty()) {
      const std::string key = MappingKey(line);
      in_branches = key == "oneOf" || key == "anyOf";
      if (in_branches) out[current].combinator = key;
    } else if (indent == 8 && in_branches) {
      const std::string item = line.substr(8);
      if (item.compare(0, kPrefix.size(), kPrefix) == 0) {
        std::string ref = item.substr(kPrefix.size());
        ref = ref.substr(0, ref.find('\''));
        out[current].refs.push_back(ref);
      }
    }
  }
  return out;
}

std::string Camel(std::string_view name) {
  std::string s(name);
  if (!s.empty()) s[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
  return s;
}

class OpenApiContractTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string why;
    db_ = store::Database::Open({.path = ":memory:"}, &why);
    ASSERT_NE(db_, nullptr) << why;
    api_ = std::make_unique<Api>(*db_, registry_, metrics_, ApiOptions{.auth = AuthMode::kToken});
    yaml_ = ReadFile(std::string(SAFETUNE_SOURCE_DIR) + "/api/openapi.yaml");
    ASSERT_FALSE(yaml_.empty()) << "cannot read api/openapi.yaml under " << SAFETUNE_SOURCE_DIR;
  }

  std::set<Operation> RouterOperations() const {
    std::set<Operation> ops;
    for (const Route& r : api_->router().routes()) ops.insert({r.method, r.pattern});
    return ops;
  }

  ModelTypeRegistry registry_ = ModelTypeRegistry::BuiltIn();
  Metrics metrics_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<Api> api_;
  std::string yaml_;
};

TEST_F(OpenApiContractTest, SpecIsOpenApi31) {
  EXPECT_NE(("\n" + yaml_).find("\nopenapi: 3.1."), std::string::npos)
      << "api/openapi.yaml must declare `openapi: 3.1.x` at top level";
}

TEST_F(OpenApiContractTest, EveryRouteIsInTheSpec) {
  const SpecPaths spec = ReadSpecPaths(yaml_);
  std::set<Operation> missing;
  for (const Operation& op : RouterOperations()) {
    if (spec.operations.count(op) == 0) missing.insert(op);
  }
  EXPECT_TRUE(missing.empty()) << "routed but not described in api/openapi.yaml:"
                               << Describe(missing);
}

TEST_F(OpenApiContractTest, EverySpecOperationIsRouted) {
  const SpecPaths spec = ReadSpecPaths(yaml_);
  ASSERT_GT(spec.path_count, 0) << "no paths found under `paths:` in api/openapi.yaml";
  const std::set<Operation> routed = RouterOperations();
  std::set<Operation> missing;
  for (const Operation& op : spec.operations) {
    if (routed.count(op) == 0) missing.insert(op);
  }
  EXPECT_TRUE(missing.empty()) << "described in api/openapi.yaml but not routed:"
                               << Describe(missing);
  EXPECT_TRUE(spec.duplicates.empty()) << "operations listed twice in the spec";
}

// The scope a token needs is part of the contract: each operation's `security` must name the
// scope its route requires (Api::AddRoute), or be `[]` for the public routes.
TEST_F(OpenApiContractTest, EveryOperationNamesTheScopeItsRouteNeeds) {
  const SpecPaths spec = ReadSpecPaths(yaml_);
  for (const Route& r : api_->router().routes()) {
    const std::optional<Scope> scope = api_->RequiredScope(r);
    const std::string expected =
        scope ? std::string("[{bearerAuth: [") + ToString(*scope) + "]}]" : std::string("[]");
    const auto it = spec.security.find({r.method, r.pattern});
    ASSERT_NE(it, spec.security.end())
        << r.method << " " << r.pattern << " has no one-line `security:` in api/openapi.yaml";
    EXPECT_EQ(it->second, expected) << r.method << " " << r.pattern;
  }
}

// Issue 13: the model-typed documents are one branch per registered model type. Each of the
// six generic schemas lists exactly `<Type><Branch>` for every type of the built-in registry
// (and nothing else), and every branch it names is defined.
TEST_F(OpenApiContractTest, ModelTypedSchemasHaveOneBranchPerModelType) {
  const std::map<std::string, SchemaBranches> schemas = ReadSchemaBranches(yaml_);
  struct Generic {
    const char* name;
    const char* combinator;
    const char* branch;  // the per-type schema's suffix
  };
  const Generic generics[] = {
      {"Space", "oneOf", "Space"},     {"SpaceInput", "anyOf", "Space"},
      {"Safety", "oneOf", "Safety"},   {"SafetyInput", "anyOf", "SafetyInput"},
      {"Setting", "oneOf", "Setting"}, {"Outcome", "oneOf", "Outcome"}};
  ASSERT_GE(registry_.All().size(), 2u) << "admets and aircraft";
  for (const Generic& g : generics) {
    SCOPED_TRACE(g.name);
    const auto it = schemas.find(g.name);
    ASSERT_NE(it, schemas.end()) << "no components.schemas." << g.name;
    EXPECT_EQ(it->second.combinator, g.combinator);
    std::set<std::string> expected;
    for (const ModelType* t : registry_.All()) expected.insert(Camel(t->name()) + g.branch);
    const std::set<std::string> listed(it->second.refs.begin(), it->second.refs.end());
    EXPECT_EQ(listed, expected);
    EXPECT_EQ(listed.size(), it->second.refs.size()) << "a branch listed twice";
    for (const std::string& b : listed) EXPECT_TRUE(schemas.count(b)) << b << " is not defined";
  }
}

// The schema reader on a fragment: branches of oneOf / anyOf only, under components.schemas.
TEST(OpenApiSchemaReaderTest, ReadsTheBranchesOfEachSchema) {
  const std::string yaml =
      "paths:\n"
      "  /x:\n"
      "    get: {}\n"
      "components:\n"
      "  parameters:\n"
      "    Space:\n"
      "      oneOf:\n"
      "        - $ref: '#/components/schemas/Wrong'\n"
      "  schemas:\n"
      "    # the generic one\n"
      "    Space:\n"
      "      description: x\n"
      "      oneOf:\n"
      "        - $ref: '#/components/schemas/AdmetsSpace'\n"
      "        - $ref: '#/components/schemas/AircraftSpace'\n"
      "    SpaceInput:\n"
      "      anyOf:\n"
      "        - $ref: '#/components/schemas/AdmetsSpace'\n"
      "    AdmetsSpace:\n"
      "      type: object\n"
      "      properties:\n"
      "        amplitude:\n"
      "          oneOf:\n"
      "            - $ref: '#/components/schemas/Nested'\n";
  const std::map<std::string, SchemaBranches> s = ReadSchemaBranches(yaml);
  ASSERT_EQ(s.size(), 3u);
  EXPECT_EQ(s.at("Space").combinator, "oneOf");
  EXPECT_EQ(s.at("Space").refs, (std::vector<std::string>{"AdmetsSpace", "AircraftSpace"}));
  EXPECT_EQ(s.at("SpaceInput").combinator, "anyOf");
  EXPECT_EQ(s.at("SpaceInput").refs, (std::vector<std::string>{"AdmetsSpace"}));
  EXPECT_TRUE(s.at("AdmetsSpace").refs.empty());
}

TEST_F(OpenApiContractTest, RouterHasNoDuplicateRoutes) {
  std::set<Operation> seen;
  for (const Route& r : api_->router().routes()) {
    EXPECT_TRUE(seen.insert({r.method, r.pattern}).second)
        << "route registered twice: " << r.method << " " << r.pattern;
  }
}

// The reader itself: a spec fragment with quoted keys, comments, non-method keys and a second
// top-level section must yield exactly the operations written under `paths:`.
TEST(OpenApiPathReaderTest, ReadsOnlyMethodsUnderPaths) {
  const std::string yaml =
      "openapi: 3.1.0\n"
      "paths:\n"
      "  # a comment\n"
      "  /healthz:\n"
      "    get:\n"
      "      responses: {}\n"
      "  '/v1/sessions/{id}':\n"
      "    parameters:\n"
      "      - $ref: '#/components/parameters/SessionId'\n"
      "    get:\n"
      "      summary: x\n"
      "    patch:   # limits\n"
      "      security: [{bearerAuth: [clinician]}]\n"
      "      summary: y\n"
      "components:\n"
      "  /not-a-path:\n"
      "    get:\n"
      "      summary: z\n";
  const SpecPaths spec = ReadSpecPaths(yaml);
  const std::set<Operation> expected = {
      {"GET", "/healthz"}, {"GET", "/v1/sessions/{id}"}, {"PATCH", "/v1/sessions/{id}"}};
  EXPECT_EQ(spec.operations, expected);
  EXPECT_EQ(spec.path_count, 2);
  EXPECT_TRUE(spec.duplicates.empty());
  const std::map<Operation, std::string> security = {
      {{"PATCH", "/v1/sessions/{id}"}, "[{bearerAuth: [clinician]}]"}};
  EXPECT_EQ(spec.security, security);
}

}  // namespace
}  // namespace safetune::api
