// Metrics (server/api/metrics.h): the Prometheus text that /metrics serves. Cumulative buckets
// with inclusive upper bounds, +Inf equal to the count, full-precision sums, one series per
// label set, HELP and TYPE for every metric (promtool requires both), gauges last.
#include "server/api/metrics.h"

#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace safetune::api {
namespace {

// The value of the one line that starts with `series` + " ", or "" when there is none.
std::string ValueOf(const std::string& text, const std::string& series) {
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(series + " ", 0) == 0) return line.substr(series.size() + 1);
  }
  return "";
}

TEST(Metrics, HistogramBucketsAreCumulativeWithInclusiveBounds) {
  Metrics m;
  m.RecordRequest("GET", "/v1/sessions/{id}", 200, 0.001);  // exactly on the 0.001 bound
  m.RecordRequest("GET", "/v1/sessions/{id}", 200, 0.3);
  m.RecordRequest("GET", "/v1/sessions/{id}", 404, 20.0);  // above the last bound
  const std::string text = m.Render({});
  const std::string h = "safetune_http_request_duration_seconds";
  const std::string l = "method=\"GET\",route=\"/v1/sessions/{id}\"";
  EXPECT_EQ(ValueOf(text, h + "_bucket{" + l + ",le=\"0.0005\"}"), "0");
  EXPECT_EQ(ValueOf(text, h + "_bucket{" + l + ",le=\"0.001\"}"), "1");
  EXPECT_EQ(ValueOf(text, h + "_bucket{" + l + ",le=\"0.25\"}"), "1");
  EXPECT_EQ(ValueOf(text, h + "_bucket{" + l + ",le=\"0.5\"}"), "2");
  EXPECT_EQ(ValueOf(text, h + "_bucket{" + l + ",le=\"10\"}"), "2");
  EXPECT_EQ(ValueOf(text, h + "_bucket{" + l + ",le=\"+Inf\"}"), "3");
  EXPECT_EQ(ValueOf(text, h + "_count{" + l + "}"), "3");
  EXPECT_EQ(std::stod(ValueOf(text, h + "_sum{" + l + "}")), 0.001 + 0.3 + 20.0);
  // Counts are per status, latency per route.
  const std::string c = "safetune_http_requests_total{" + l;
  EXPECT_EQ(ValueOf(text, c + ",status=\"200\"}"), "2");
  EXPECT_EQ(ValueOf(text, c + ",status=\"404\"}"), "1");
}

TEST(Metrics, SumsKeepFullPrecision) {
  Metrics m;
  m.RecordSuggestionStage("milp_solve", 0.1234567890123);
  m.RecordSuggestionStage("milp_solve", 1e-7);
  const std::string sum =
      ValueOf(m.Render({}), "safetune_suggestion_stage_seconds_sum{stage=\"milp_solve\"}");
  EXPECT_EQ(std::stod(sum), 0.1234567890123 + 1e-7) << sum;
}

TEST(Metrics, EveryMetricHasHelpAndTypeAndGaugesComeLast) {
  Metrics m;
  m.RecordRejected("pool_full");
  m.RecordRejected("pool_full");
  m.RecordRejected("body_too_large");
  const std::string text =
      m.Render({{"safetune_open_sessions", "Sessions not closed.", 4},
                {"safetune_pending_leases", "Suggestions leased and not yet told.", 0.5}});
  EXPECT_EQ(ValueOf(text, "safetune_http_rejected_total{reason=\"pool_full\"}"), "2");
  EXPECT_EQ(ValueOf(text, "safetune_http_rejected_total{reason=\"body_too_large\"}"), "1");
  for (const std::string name :
       {"safetune_http_requests_total", "safetune_http_request_duration_seconds",
        "safetune_http_rejected_total", "safetune_suggestion_stage_seconds",
        "safetune_open_sessions", "safetune_pending_leases"}) {
    EXPECT_NE(text.find("# HELP " + name + " "), std::string::npos) << name;
    EXPECT_NE(text.find("# TYPE " + name + " "), std::string::npos) << name;
  }
  EXPECT_NE(text.find("# HELP safetune_open_sessions Sessions not closed.\n"
                      "# TYPE safetune_open_sessions gauge\n"
                      "safetune_open_sessions 4\n"
                      "# HELP safetune_pending_leases"),
            std::string::npos)
      << text;
  EXPECT_EQ(text.substr(text.size() - std::string("safetune_pending_leases 0.5\n").size()),
            "safetune_pending_leases 0.5\n");
  EXPECT_GT(text.find("# HELP safetune_open_sessions"),
            text.find("# TYPE safetune_suggestion_stage_seconds"));
}

TEST(Metrics, ConcurrentRecordsAreAllCounted) {
  Metrics m;
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&m] {
      for (int i = 0; i < 1000; ++i) m.RecordRequest("POST", "/v1/sessions", 201, 0.002);
    });
  }
  for (std::thread& t : threads) t.join();
  const std::string text = m.Render({});
  EXPECT_EQ(ValueOf(text,
                    "safetune_http_requests_total{method=\"POST\",route=\"/v1/sessions\","
                    "status=\"201\"}"),
            "4000");
  EXPECT_EQ(ValueOf(text,
                    "safetune_http_request_duration_seconds_count{method=\"POST\",route=\"/v1/"
                    "sessions\"}"),
            "4000");
}

}  // namespace
}  // namespace safetune::api
