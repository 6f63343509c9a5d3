#include "server/api/router.h"

#include <gtest/gtest.h>

namespace safetune::api {
namespace {

Router MakeRouter() {
  Router r;
  auto h = [](const ApiRequest&, const RouteParams&) { return ApiResponse{}; };
  r.Add({"GET", "/v1/sessions", Execution::kWorker, true, h});
  r.Add({"POST", "/v1/sessions", Execution::kWorker, true, h});
  r.Add({"GET", "/v1/sessions/{id}", Execution::kWorker, true, h});
  r.Add({"POST", "/v1/sessions/{id}/observations", Execution::kWorker, true, h});
  return r;
}

TEST(Router, MatchesPatternsAndDecodesQueries) {
  Router r = MakeRouter();
  RouteMatch m = r.Match("GET", "/v1/sessions/ses_1?x=a%20b&y=c+d&flag");
  ASSERT_NE(m.route, nullptr);
  EXPECT_EQ(m.route->pattern, "/v1/sessions/{id}");
  EXPECT_EQ(m.params.path.at("id"), "ses_1");
  EXPECT_EQ(m.params.query.at("x"), "a b");
  EXPECT_EQ(m.params.query.at("y"), "c d");
  EXPECT_EQ(m.params.query.at("flag"), "");
}

TEST(Router, DistinguishesNotFoundFromMethodNotAllowed) {
  Router r = MakeRouter();
  EXPECT_EQ(r.Match("GET", "/v2/sessions").status, 404);
  EXPECT_EQ(r.Match("GET", "/v1/sessions/").status, 404);
  EXPECT_EQ(r.Match("GET", "/v1/sessions/a/b").status, 404);
  RouteMatch m = r.Match("DELETE", "/v1/sessions");
  EXPECT_EQ(m.status, 405);
  EXPECT_EQ(m.allow, "GET, POST");
  EXPECT_EQ(r.Match("GET", "/v1/sessions?x=%zz").status, 400);
  EXPECT_EQ(r.Match("GET", "/v1/sessions?x=%4").status, 400);
}

}  // namespace
}  // namespace safetune::api
