#include "server/api/metrics.h"

#include <ostream>
#include <sstream>

namespace safetune::api {

void Metrics::Histogram::Observe(double seconds) {
  for (std::size_t i = 0; i < kBuckets.size(); ++i) {
    if (seconds <= kBuckets[i]) ++buckets[i];
  }
  ++count;
  sum += seconds;
}

void Metrics::Histogram::Render(const std::string& name, const std::string& labels,
                                std::ostream& os) const {
  for (std::size_t i = 0; i < kBuckets.size(); ++i) {
    os << name << "_bucket{" << labels << ",le=\"" << kBuckets[i] << "\"} " << buckets[i] << "\n";
  }
  os << name << "_bucket{" << labels << ",le=\"+Inf\"} " << count << "\n";
  const std::streamsize precision = os.precision(17);  // sums keep full precision
  os << name << "_sum{" << labels << "} " << sum << "\n";
  os.precision(precision);
  os << name << "_count{" << labels << "} " << count << "\n";
}

void Metrics::RecordRequest(const std::string& method, const std::string& route, int status,
                            double seconds) {
  std::lock_guard<std::mutex> lock(mu_);
  ++requests_[{method, route, status}];
  latency_[{method, route}].Observe(seconds);
}

void Metrics::RecordSuggestionStage(const std::string& stage, double seconds) {
  std::lock_guard<std::mutex> lock(mu_);
  stages_[stage].Observe(seconds);
}

void Metrics::RecordRejected(const std::string& reason) {
  std::lock_guard<std::mutex> lock(mu_);
  ++rejected_[reason];
}

std::string Metrics::Render(const std::vector<Gauge>& gauges) const {
  std::lock_guard<std::mutex> lock(mu_);
  std::ostringstream os;
  os << "# HELP safetune_http_requests_total HTTP requests by method, route and status.\n"
        "# TYPE safetune_http_requests_total counter\n";
  for (const auto& [key, n] : requests_) {
    const auto& [method, route, status] = key;
    os << "safetune_http_requests_total{method=\"" << method << "\",route=\"" << route
       << "\",status=\"" << status << "\"} " << n << "\n";
  }
  os << "# HELP safetune_http_request_duration_seconds Request latency by method and route.\n"
        "# TYPE safetune_http_request_duration_seconds histogram\n";
  for (const auto& [key, h] : latency_) {
    h.Render("safetune_http_request_duration_seconds",
             "method=\"" + key.first + "\",route=\"" + key.second + "\"", os);
  }
  os << "# HELP safetune_http_rejected_total Requests refused before a handler ran.\n"
        "# TYPE safetune_http_rejected_total counter\n";
  for (const auto& [reason, n] : rejected_) {
    os << "safetune_http_rejected_total{reason=\"" << reason << "\"} " << n << "\n";
  }
  os << "# HELP safetune_suggestion_stage_seconds Time of the stages of computing a suggestion.\n"
        "# TYPE safetune_suggestion_stage_seconds histogram\n";
  for (const auto& [stage, h] : stages_) {
    h.Render("safetune_suggestion_stage_seconds", "stage=\"" + stage + "\"", os);
  }
  for (const Gauge& g : gauges) {
    os << "# HELP " << g.name << " " << g.help << "\n"
       << "# TYPE " << g.name << " gauge\n"
       << g.name << " " << g.value << "\n";
  }
  return os.str();
}

}  // namespace safetune::api
