// The clinician's console (server/ui): the embedded assets are exactly the files of
// server/ui/assets/, every file a page or module refers to is embedded, and the routes serve
// them publicly with the console's security headers.
#include <filesystem>
#include <fstream>
#include <memory>
#include <regex>
#include <set>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "server/api/api.h"
#include "server/store/database.h"
#include "server/ui/assets.h"
#include "server/ui/console_routes.h"

namespace safetune::ui {
namespace {

namespace fs = std::filesystem;

const fs::path kAssetDir = fs::path(SAFETUNE_SOURCE_DIR) / "server" / "ui" / "assets";

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The build embeds what is in the tree, byte for byte: an edited, added or removed asset that
// the binary does not carry (a stale generated file) fails here.
TEST(ConsoleAssetsTest, EmbeddedAssetsEqualTheFilesInTheTree) {
  ASSERT_TRUE(fs::is_directory(kAssetDir)) << kAssetDir;
  std::set<std::string> in_tree;
  for (const fs::directory_entry& e : fs::directory_iterator(kAssetDir)) {
    ASSERT_TRUE(e.is_regular_file()) << "server/ui/assets must be flat: " << e.path();
    const std::string name = e.path().filename().string();
    in_tree.insert(name);
    const Asset* asset = FindAsset(name);
    ASSERT_NE(asset, nullptr) << name << " is in the tree but not embedded";
    EXPECT_EQ(asset->body, ReadFile(e.path())) << name << " differs from the tree";
    EXPECT_FALSE(asset->content_type.empty()) << name;
  }
  std::set<std::string> embedded;
  for (const Asset& a : Assets()) embedded.insert(std::string(a.name));
  EXPECT_EQ(embedded, in_tree);
  EXPECT_TRUE(in_tree.count("index.html"));
}

// Every local file index.html loads and every module imports is embedded, and nothing is
// loaded from another origin (no CDN, no runtime download).
TEST(ConsoleAssetsTest, EveryReferencedFileIsEmbeddedAndNothingIsRemote) {
  const std::regex html_ref(R"re((?:src|href)="([^"#]+)")re");
  const std::regex js_import(R"re((?:import|from)\s*['"]\./([^'"]+)['"])re");
  int refs = 0;
  for (const Asset& a : Assets()) {
    std::string body(a.body);
    // The SVG namespace is a name, not a location: nothing is fetched from it.
    const std::string svg_ns = "http://www.w3.org/2000/svg";
    for (auto p = body.find(svg_ns); p != std::string::npos; p = body.find(svg_ns)) {
      body.erase(p, svg_ns.size());
    }
    EXPECT_EQ(body.find("http://"), std::string::npos) << a.name << " names an http:// URL";
    EXPECT_EQ(body.find("https://"), std::string::npos) << a.name << " names an https:// URL";
    EXPECT_EQ(body.find("innerHTML"), std::string::npos) << a.name << ": text only, never HTML";
    EXPECT_EQ(body.find("eval("), std::string::npos) << a.name;
    const std::regex& ref = a.name.ends_with(".html") ? html_ref : js_import;
    for (auto it = std::sregex_iterator(body.begin(), body.end(), ref);
         it != std::sregex_iterator(); ++it) {
      ++refs;
      EXPECT_NE(FindAsset((*it)[1].str()), nullptr) << a.name << " refers to " << (*it)[1];
    }
  }
  EXPECT_GT(refs, 5);
}

TEST(ConsoleAssetsTest, ContentTypesByExtension) {
  EXPECT_EQ(ContentTypeFor("index.html"), "text/html; charset=utf-8");
  EXPECT_EQ(ContentTypeFor("app.js"), "text/javascript; charset=utf-8");
  EXPECT_EQ(ContentTypeFor("console.css"), "text/css; charset=utf-8");
  EXPECT_EQ(ContentTypeFor("icon.svg"), "image/svg+xml");
  EXPECT_EQ(ContentTypeFor("js"), "");
  EXPECT_EQ(ContentTypeFor("secret.db"), "");
  EXPECT_EQ(FindAsset("../index.html"), nullptr);
  EXPECT_EQ(FindAsset(""), nullptr);
}

class ConsoleRoutesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string why;
    db_ = store::Database::Open({.path = ":memory:"}, &why);
    ASSERT_TRUE(db_) << why;
    api_ = std::make_unique<api::Api>(*db_, registry_, metrics_, api::ApiOptions{});
  }
  // No Authorization header: the console's files are public.
  api::ApiResponse Get(const std::string& target, const std::string& method = "GET") {
    api::ApiRequest r;
    r.method = method;
    r.target = target;
    r.request_id = "req-console";
    return api_->Handle(r);
  }
  static std::string HeaderOf(const api::ApiResponse& r, const std::string& name) {
    for (const auto& [k, v] : r.headers) {
      if (k == name) return v;
    }
    return "";
  }
  static void ExpectSecurityHeaders(const api::ApiResponse& r) {
    EXPECT_EQ(HeaderOf(r, "Content-Security-Policy"), kConsoleCsp);
    EXPECT_EQ(HeaderOf(r, "X-Frame-Options"), "DENY");
    EXPECT_EQ(HeaderOf(r, "Referrer-Policy"), "no-referrer");
    EXPECT_EQ(HeaderOf(r, "Access-Control-Allow-Origin"), "");
  }

  ModelTypeRegistry registry_ = ModelTypeRegistry::BuiltIn();
  api::Metrics metrics_;
  std::unique_ptr<store::Database> db_;
  std::unique_ptr<api::Api> api_;
};

TEST_F(ConsoleRoutesTest, RootAndUiRedirectToTheConsole) {
  for (const char* target : {"/", "/ui"}) {
    const api::ApiResponse r = Get(target);
    EXPECT_EQ(r.status, 302) << target;
    EXPECT_EQ(HeaderOf(r, "Location"), "/ui/") << target;
    ExpectSecurityHeaders(r);
  }
}

TEST_F(ConsoleRoutesTest, ServesIndexAndAssetsWithoutAToken) {
  api::ApiResponse r = Get("/ui/");
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.content_type, "text/html; charset=utf-8");
  EXPECT_EQ(r.body, FindAsset("index.html")->body);
  ExpectSecurityHeaders(r);
  for (const Asset& a : Assets()) {
    r = Get("/ui/" + std::string(a.name));
    EXPECT_EQ(r.status, 200) << a.name;
    EXPECT_EQ(r.content_type, a.content_type) << a.name;
    EXPECT_EQ(r.body, a.body) << a.name;
    ExpectSecurityHeaders(r);
  }
  // A query string (a cache-buster) does not change what is served.
  EXPECT_EQ(Get("/ui/app.js?v=2").body, FindAsset("app.js")->body);
}

TEST_F(ConsoleRoutesTest, UnknownAssetsAndOtherMethodsAreRefused) {
  EXPECT_EQ(Get("/ui/no-such.js").status, 404);
  EXPECT_EQ(Get("/ui/..%2Findex.html").status, 404);
  EXPECT_EQ(Get("/ui/sub/app.js").status, 404);
  const api::ApiResponse r = Get("/ui/", "POST");
  EXPECT_EQ(r.status, 405);
  EXPECT_EQ(HeaderOf(r, "Allow"), "GET");
}

// The policy forbids inline script and style, eval, plugins, framing and foreign origins.
TEST(ConsoleCspTest, PolicyIsStrict) {
  const std::string csp = kConsoleCsp;
  EXPECT_NE(csp.find("default-src 'none'"), std::string::npos);
  EXPECT_NE(csp.find("script-src 'self'"), std::string::npos);
  EXPECT_NE(csp.find("frame-ancestors 'none'"), std::string::npos);
  EXPECT_EQ(csp.find("unsafe-inline"), std::string::npos);
  EXPECT_EQ(csp.find("unsafe-eval"), std::string::npos);
  EXPECT_EQ(csp.find("*"), std::string::npos);
  EXPECT_EQ(csp.find("data:"), std::string::npos);
}

}  // namespace
}  // namespace safetune::ui
