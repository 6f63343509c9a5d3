// Prometheus text-format metrics: request counts and latency histograms by route and status,
// plus gauges set at scrape time (open sessions). Thread-safe.
#pragma once

#include <array>
#include <cstdint>
#include <iosfwd>
#include <map>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

namespace safetune::api {

// A gauge sampled by the caller at scrape time. `help` is its HELP text (one line, no '\\' or
// newline), which the Prometheus format requires for every metric (`promtool check metrics`).
struct Gauge {
  std::string name;
  std::string help;
  double value = 0.0;
};

class Metrics {
 public:
  static constexpr std::array<double, 14> kBuckets = {
      0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0};
  // `route` is the route pattern (bounded cardinality), never the raw path.
  void RecordRequest(const std::string& method, const std::string& route, int status,
                     double seconds);
  void RecordRejected(const std::string& reason);  // e.g. "pool_full", "body_too_large"
  // Time of one stage of a suggestion: "gp_fit", "propose" (the policy, MILP included),
  // "milp_solve" (the solver call alone). `stage` must come from that fixed set.
  void RecordSuggestionStage(const std::string& stage, double seconds);

  // Renders every metric, `gauges` last (each with its HELP and TYPE lines).
  std::string Render(const std::vector<Gauge>& gauges) const;

 private:
  struct Histogram {
    std::array<std::uint64_t, kBuckets.size()> buckets{};
    std::uint64_t count = 0;
    double sum = 0.0;
    void Observe(double seconds);
    // The _bucket, _sum and _count lines of `name` with the label set `labels` ("k=\"v\",...").
    void Render(const std::string& name, const std::string& labels, std::ostream& os) const;
  };
  mutable std::mutex mu_;
  std::map<std::tuple<std::string, std::string, int>, std::uint64_t> requests_;
  std::map<std::pair<std::string, std::string>, Histogram> latency_;
  std::map<std::string, std::uint64_t> rejected_;
  std::map<std::string, Histogram> stages_;
};

}  // namespace safetune::api
