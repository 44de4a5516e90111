#include "libs/drivers/netft/rdt_client.h"

#include <utility>
#include <vector>

namespace visforce::drivers::netft {

absl::StatusOr<std::unique_ptr<RdtClient>> RdtClient::Start(
    const RdtClientOptions& options) {
  if (absl::Status s = ValidateConversion(options.conversion); !s.ok()) {
    return s;
  }
  if (options.resend_after <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("resend_after must be > 0");
  }
  absl::StatusOr<udp::UdpSocket> socket =
      udp::UdpSocket::Bind(options.bind_host, options.local_port);
  if (!socket.ok()) return socket.status();
  std::unique_ptr<RdtClient> client(new RdtClient(options, *std::move(socket)));
  if (absl::Status s = client->SendCommand(RdtCommand::kStartRealtime);
      !s.ok()) {
    return s;
  }
  client->thread_ = std::thread([c = client.get()] { c->Run(); });
  return client;
}

RdtClient::RdtClient(const RdtClientOptions& options, udp::UdpSocket socket)
    : options_(options), socket_(std::move(socket)) {}

RdtClient::~RdtClient() { Stop(); }

void RdtClient::Stop() {
  if (stop_.exchange(true)) return;
  if (thread_.joinable()) thread_.join();
  (void)SendCommand(RdtCommand::kStop);
}

absl::Status RdtClient::SendCommand(RdtCommand command) {
  const std::array<uint8_t, kRequestBytes> req =
      EncodeRequest(RdtRequest{command, 0});
  if (command == RdtCommand::kStartRealtime) {
    // Counted before it leaves, so the count is never behind what the
    // sensor has received.
    absl::MutexLock lock(&mu_);
    ++counters_.start_requests;
  }
  absl::Status s = socket_.SendTo(req, options_.sensor);
  if (!s.ok()) {
    absl::MutexLock lock(&mu_);
    counters_.last_error = std::string(s.message());
  }
  return s;
}

absl::Status RdtClient::SetBias() {
  return SendCommand(RdtCommand::kSetSoftwareBias);
}

void RdtClient::ClearStatusLatch() {
  absl::MutexLock lock(&mu_);
  tracker_.ClearStatusLatch();
}

std::optional<WrenchSample> RdtClient::Latest() const {
  absl::MutexLock lock(&mu_);
  return latest_;
}

RdtClientCounters RdtClient::counters() const {
  absl::MutexLock lock(&mu_);
  RdtClientCounters c = counters_;
  c.stream = tracker_.stats();
  return c;
}

void RdtClient::Run() {
  std::vector<uint8_t> buffer(kRecordBytes * 64);
  absl::Time last_data = absl::Now();
  while (!stop_.load()) {
    absl::StatusOr<udp::UdpSocket::Received> got = socket_.ReceiveInto(
        absl::MakeSpan(buffer),
        std::min(options_.resend_after, absl::Milliseconds(50)));
    const absl::Time now = absl::Now();
    if (!got.ok()) {
      if (!absl::IsDeadlineExceeded(got.status())) {
        absl::MutexLock lock(&mu_);
        ++counters_.decode_errors;
        counters_.last_error = std::string(got.status().message());
      }
      if (now - last_data >= options_.resend_after) {
        {
          absl::MutexLock lock(&mu_);
          tracker_.Restart();
        }
        (void)SendCommand(RdtCommand::kStartRealtime);
        last_data = now;
      }
      continue;
    }
    std::vector<WrenchSample> fresh;
    {
      absl::MutexLock lock(&mu_);
      if (got->from.ip != options_.sensor.ip) {
        ++counters_.foreign_datagrams;
        continue;
      }
      ++counters_.datagrams;
      absl::StatusOr<std::vector<RdtRecord>> records =
          DecodeRecords(absl::MakeConstSpan(buffer.data(), got->size));
      if (!records.ok()) {
        ++counters_.decode_errors;
        counters_.last_error = std::string(records.status().message());
        continue;
      }
      last_data = now;
      for (const RdtRecord& r : *records) {
        StreamTracker::Observation obs = tracker_.Observe(r);
        if (obs.duplicate || obs.out_of_order) continue;  // keep the newest
        absl::StatusOr<Wrench> w = ToWrench(r, options_.conversion);
        if (!w.ok()) continue;  // conversion validated at start
        latest_ = WrenchSample{*w, r.rdt_sequence, r.ft_sequence, r.status, now};
        if (options_.on_sample) fresh.push_back(*latest_);
      }
    }
    // Outside the lock: the callback may call back into the client.
    for (const WrenchSample& sample : fresh) options_.on_sample(sample);
  }
}

}  // namespace visforce::drivers::netft
