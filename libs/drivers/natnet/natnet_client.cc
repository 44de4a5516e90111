#include "libs/drivers/natnet/natnet_client.h"

#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"

namespace visforce::drivers::natnet {
namespace {

constexpr size_t kMaxDatagram = kHeaderBytes + kMaxPayloadBytes;

}  // namespace

absl::StatusOr<std::unique_ptr<NatNetClient>> NatNetClient::Connect(
    const NatNetClientOptions& o) {
  if (!(o.metres_per_unit > 0)) {
    return absl::InvalidArgumentError("metres_per_unit must be > 0");
  }
  absl::StatusOr<udp::UdpSocket> command = udp::UdpSocket::Bind(o.bind_host, 0);
  if (!command.ok()) return command.status();
  udp::SocketOptions data_opts;
  data_opts.reuse_address = o.multicast_group.has_value();
  data_opts.receive_buffer_bytes = 1 << 20;
  absl::StatusOr<udp::UdpSocket> data = udp::UdpSocket::Bind(
      o.multicast_group.has_value() ? "0.0.0.0" : o.bind_host, o.data_port,
      data_opts);
  if (!data.ok()) return data.status();
  if (o.multicast_group.has_value()) {
    if (absl::Status s =
            data->JoinMulticast(*o.multicast_group, o.multicast_interface);
        !s.ok()) {
      return s;
    }
  }

  ConnectRequest req;
  req.sender = SenderInfo{o.app_name, {0, 1, 0, 0}, {4, 1, 0, 0}};
  req.options = ConnectionOptions{};
  absl::StatusOr<std::vector<uint8_t>> hello = EncodeConnect(req);
  if (!hello.ok()) return hello.status();
  if (absl::Status s = command->SendTo(*hello, o.server); !s.ok()) return s;

  // Wait for the server info; other traffic before it is ignored.
  const absl::Time deadline = absl::Now() + o.connect_timeout;
  std::vector<uint8_t> buffer(kMaxDatagram);
  std::optional<ServerInfo> info;
  while (!info.has_value()) {
    const absl::Duration left = deadline - absl::Now();
    if (left <= absl::ZeroDuration()) {
      return absl::DeadlineExceededError(
          absl::StrCat("no NAT_SERVERINFO from ", o.server.ToString(),
                       " within ", absl::FormatDuration(o.connect_timeout),
                       "; is Motive streaming and the command port right?"));
    }
    absl::StatusOr<udp::UdpSocket::Received> got =
        command->ReceiveInto(absl::MakeSpan(buffer), left);
    if (!got.ok()) {
      if (absl::IsDeadlineExceeded(got.status())) continue;
      return got.status();
    }
    absl::Span<const uint8_t> d(buffer.data(), got->size);
    absl::StatusOr<PacketView> view = SplitPacket(d);
    if (!view.ok() ||
        view->message_id != static_cast<uint16_t>(MessageId::kServerInfo)) {
      continue;
    }
    absl::StatusOr<ServerInfo> parsed = DecodeServerInfo(d);
    if (!parsed.ok()) return parsed.status();
    info = *parsed;
  }
  CodecOptions codec;
  codec.version = info->sender.natnet_version;
  codec.up_axis = o.up_axis;
  codec.metres_per_unit = o.metres_per_unit;
  if (absl::Status s = CheckSupportedVersion(codec.version); !s.ok()) return s;

  std::unique_ptr<NatNetClient> client(
      new NatNetClient(o, *std::move(command), *std::move(data), *info, codec));
  if (absl::Status s = client->RequestModelDefinitions(); !s.ok()) return s;
  client->command_thread_ =
      std::thread([c = client.get()] { c->CommandLoop(); });
  client->data_thread_ = std::thread([c = client.get()] { c->DataLoop(); });
  return client;
}

NatNetClient::NatNetClient(const NatNetClientOptions& options,
                           udp::UdpSocket command, udp::UdpSocket data,
                           ServerInfo info, CodecOptions codec)
    : options_(options),
      command_socket_(std::move(command)),
      data_socket_(std::move(data)),
      server_info_(std::move(info)),
      codec_(codec) {}

NatNetClient::~NatNetClient() { Stop(); }

void NatNetClient::Stop() {
  if (stop_.exchange(true)) return;
  if (command_thread_.joinable()) command_thread_.join();
  if (data_thread_.joinable()) data_thread_.join();
  (void)command_socket_.SendTo(EncodeEmpty(MessageId::kDisconnect),
                               options_.server);
}

absl::Status NatNetClient::RequestModelDefinitions() {
  absl::Status s = command_socket_.SendTo(
      EncodeEmpty(MessageId::kRequestModelDef), options_.server);
  absl::MutexLock lock(&mu_);
  ++counters_.model_requests;
  if (!s.ok()) counters_.last_error = std::string(s.message());
  return s;
}

std::shared_ptr<const FrameOfData> NatNetClient::latest_frame() const {
  absl::MutexLock lock(&mu_);
  return latest_;
}

std::shared_ptr<const ModelDefinitions> NatNetClient::model_definitions()
    const {
  absl::MutexLock lock(&mu_);
  return models_;
}

NatNetClientCounters NatNetClient::counters() const {
  absl::MutexLock lock(&mu_);
  return counters_;
}

void NatNetClient::CommandLoop() {
  std::vector<uint8_t> buffer(kMaxDatagram);
  absl::Time last_keepalive = absl::Now();
  const bool keepalive = options_.keepalive_interval > absl::ZeroDuration() &&
                         !options_.multicast_group.has_value();
  while (!stop_.load()) {
    absl::Duration wait = absl::Milliseconds(50);
    if (keepalive) wait = std::min(wait, options_.keepalive_interval);
    ReceiveAndHandle(command_socket_, buffer, wait);
    if (keepalive &&
        absl::Now() - last_keepalive >= options_.keepalive_interval) {
      last_keepalive = absl::Now();
      absl::Status s = command_socket_.SendTo(
          EncodeEmpty(MessageId::kKeepAlive), options_.server);
      absl::MutexLock lock(&mu_);
      if (s.ok()) {
        ++counters_.keepalives_sent;
      } else {
        counters_.last_error = std::string(s.message());
      }
    }
  }
}

void NatNetClient::ReceiveAndHandle(udp::UdpSocket& socket,
                                    std::vector<uint8_t>& buffer,
                                    absl::Duration wait) {
  absl::StatusOr<udp::UdpSocket::Received> got =
      socket.ReceiveInto(absl::MakeSpan(buffer), wait);
  if (got.ok()) {
    Handle(absl::MakeConstSpan(buffer.data(), got->size));
  } else if (!absl::IsDeadlineExceeded(got.status())) {
    absl::MutexLock lock(&mu_);
    ++counters_.parse_errors;
    counters_.last_error = std::string(got.status().message());
  }
}

void NatNetClient::DataLoop() {
  std::vector<uint8_t> buffer(kMaxDatagram);
  while (!stop_.load()) {
    ReceiveAndHandle(data_socket_, buffer, absl::Milliseconds(50));
  }
}

void NatNetClient::Handle(absl::Span<const uint8_t> datagram) {
  absl::StatusOr<PacketView> view = SplitPacket(datagram);
  if (!view.ok()) {
    absl::MutexLock lock(&mu_);
    ++counters_.parse_errors;
    counters_.last_error = std::string(view.status().message());
    return;
  }
  switch (static_cast<MessageId>(view->message_id)) {
    case MessageId::kFrameOfData:
      HandleFrame(datagram);
      return;
    case MessageId::kModelDef: {
      absl::StatusOr<ModelDefinitions> defs =
          DecodeModelDefinitions(datagram, codec_);
      absl::MutexLock lock(&mu_);
      if (!defs.ok()) {
        ++counters_.parse_errors;
        counters_.last_error = std::string(defs.status().message());
        return;
      }
      ++counters_.model_definitions;
      models_ = std::make_shared<const ModelDefinitions>(*std::move(defs));
      return;
    }
    default: {
      absl::MutexLock lock(&mu_);
      ++counters_.other_messages;
      return;
    }
  }
}

void NatNetClient::HandleFrame(absl::Span<const uint8_t> datagram) {
  absl::StatusOr<FrameOfData> frame = DecodeFrameOfData(datagram, codec_);
  if (!frame.ok()) {
    absl::MutexLock lock(&mu_);
    ++counters_.parse_errors;
    counters_.last_error = std::string(frame.status().message());
    return;
  }
  auto shared = std::make_shared<const FrameOfData>(*std::move(frame));
  bool request_models = false;
  {
    absl::MutexLock lock(&mu_);
    if (have_frame_ && latest_ != nullptr &&
        shared->frame_number > latest_->frame_number + 1) {
      counters_.dropped_frames += static_cast<uint64_t>(shared->frame_number) -
                                  latest_->frame_number - 1;
    }
    have_frame_ = true;
    ++counters_.frames;
    // Ask again on the rising edge of "models changed".
    request_models = shared->models_changed() && !models_changed_;
    models_changed_ = shared->models_changed();
    latest_ = shared;
  }
  if (request_models) (void)RequestModelDefinitions();
  if (options_.on_frame) options_.on_frame(*shared);
}

}  // namespace visforce::drivers::natnet
