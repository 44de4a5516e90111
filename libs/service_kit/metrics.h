// The metrics facade. Services count and time through these types; only
// metrics.cc touches prometheus-cpp. Names follow docs/ARCHITECTURE.md §3:
// visforce_<service>_<what>_<unit>, base units, _total for counters.
#ifndef VISFORCE_LIBS_SERVICE_KIT_METRICS_H_
#define VISFORCE_LIBS_SERVICE_KIT_METRICS_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include "absl/strings/string_view.h"
#include <vector>

#include "absl/status/statusor.h"

namespace prometheus {
class Counter;
class Gauge;
class Histogram;
class Registry;
class Exposer;
template <typename T>
class Family;
}  // namespace prometheus

namespace visforce::service_kit {

using MetricLabels = std::map<std::string, std::string>;

class Counter {
 public:
  void Increment(double by = 1.0);
  double Value() const;

 private:
  friend class CounterFamily;
  explicit Counter(prometheus::Counter* impl) : impl_(impl) {}
  prometheus::Counter* impl_;
};

class Gauge {
 public:
  void Set(double value);
  void Increment(double by = 1.0);
  double Value() const;

 private:
  friend class GaugeFamily;
  explicit Gauge(prometheus::Gauge* impl) : impl_(impl) {}
  prometheus::Gauge* impl_;
};

class Histogram {
 public:
  void Observe(double value);

 private:
  friend class HistogramFamily;
  explicit Histogram(prometheus::Histogram* impl) : impl_(impl) {}
  prometheus::Histogram* impl_;
};

// A metric name with its label sets; With() is thread-safe and returns the
// same series for the same labels.
class CounterFamily {
 public:
  Counter With(const MetricLabels& labels);

 private:
  friend class Metrics;
  explicit CounterFamily(prometheus::Family<prometheus::Counter>* f) : f_(f) {}
  prometheus::Family<prometheus::Counter>* f_;
};

class GaugeFamily {
 public:
  Gauge With(const MetricLabels& labels);

 private:
  friend class Metrics;
  explicit GaugeFamily(prometheus::Family<prometheus::Gauge>* f) : f_(f) {}
  prometheus::Family<prometheus::Gauge>* f_;
};

class HistogramFamily {
 public:
  Histogram With(const MetricLabels& labels);

 private:
  friend class Metrics;
  HistogramFamily(prometheus::Family<prometheus::Histogram>* f,
                  std::vector<double> buckets)
      : f_(f), buckets_(std::move(buckets)) {}
  prometheus::Family<prometheus::Histogram>* f_;
  std::vector<double> buckets_;
};

// One service's metrics. `service` becomes the name prefix
// visforce_<service>_ of every family registered here.
class Metrics {
 public:
  explicit Metrics(absl::string_view service);
  ~Metrics();

  const std::string& prefix() const { return prefix_; }

  // `what` is the rest of the name, e.g. "grpc_requests_total".
  CounterFamily AddCounter(absl::string_view what, absl::string_view help);
  GaugeFamily AddGauge(absl::string_view what, absl::string_view help);
  HistogramFamily AddHistogram(absl::string_view what, absl::string_view help,
                               std::vector<double> buckets);

  // Latency buckets in seconds from 100 us to 10 s.
  static std::vector<double> LatencyBuckets();

  // Text exposition of everything registered (what /metrics serves).
  std::string Serialize() const;

 private:
  friend class MetricsExporter;
  std::string prefix_;
  std::shared_ptr<prometheus::Registry> registry_;
};

// Serves /metrics over HTTP for one Metrics registry.
class MetricsExporter {
 public:
  // `listen` is HOST:PORT (port 0 = any free port). Fails with
  // UNAVAILABLE if the address cannot be bound.
  static absl::StatusOr<std::unique_ptr<MetricsExporter>> Start(
      const std::string& listen, Metrics& metrics);
  ~MetricsExporter();
  uint16_t port() const { return port_; }

 private:
  MetricsExporter() = default;
  std::unique_ptr<prometheus::Exposer> exposer_;
  std::string host_;
  uint16_t port_ = 0;
};

}  // namespace visforce::service_kit

#endif  // VISFORCE_LIBS_SERVICE_KIT_METRICS_H_
