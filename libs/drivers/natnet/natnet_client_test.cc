#include "libs/drivers/natnet/natnet_client.h"

#include <atomic>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace visforce::drivers::natnet {
namespace {

template <typename F>
bool Eventually(F pred) {
  const absl::Time deadline = absl::Now() + absl::Seconds(5);
  while (!pred()) {
    if (absl::Now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

// Plays Motive's command channel: answers the connect with server info and
// every model-definition request with one rigid body; counts keep-alives.
class FakeMotive {
 public:
  explicit FakeMotive(NatNetVersion version) : version_(version) {
    thread_ = std::thread([this] { Run(); });
  }
  ~FakeMotive() {
    stop_ = true;
    thread_.join();
  }
  udp::UdpSocket& socket() { return socket_; }
  int connects() const { return connects_; }
  int model_requests() const { return model_requests_; }
  int keepalives() const { return keepalives_; }
  int disconnects() const { return disconnects_; }

 private:
  void Run() {
    CodecOptions o;
    o.version = version_;
    while (!stop_) {
      absl::StatusOr<udp::UdpSocket::Datagram> d =
          socket_.Receive(absl::Milliseconds(20));
      if (!d.ok()) continue;
      absl::StatusOr<PacketView> v = SplitPacket(d->data);
      if (!v.ok()) continue;
      switch (static_cast<MessageId>(v->message_id)) {
        case MessageId::kConnect: {
          if (!DecodeConnect(d->data).ok()) break;
          ++connects_;
          ServerInfo info;
          info.sender.app_name = "Motive";
          info.sender.natnet_version = version_;
          info.has_connection_info = true;
          info.high_res_clock_frequency = 10000000;
          info.data_port = 1511;
          (void)socket_.SendTo(*EncodeServerInfo(info), d->from);
          break;
        }
        case MessageId::kRequestModelDef: {
          ++model_requests_;
          ModelDefinitions defs;
          RigidBodyDescription rb;
          rb.name = "ee_body";
          rb.id = 1;
          defs.rigid_bodies.push_back(rb);
          (void)socket_.SendTo(*EncodeModelDefinitions(defs, o), d->from);
          break;
        }
        case MessageId::kKeepAlive:
          ++keepalives_;
          break;
        case MessageId::kDisconnect:
          ++disconnects_;
          break;
        default:
          break;
      }
    }
  }

  NatNetVersion version_;
  udp::UdpSocket socket_ = *udp::UdpSocket::Bind("127.0.0.1", 0);
  std::atomic<bool> stop_{false};
  std::atomic<int> connects_{0}, model_requests_{0}, keepalives_{0},
      disconnects_{0};
  std::thread thread_;
};

std::vector<uint8_t> Frame(int32_t number, bool models_changed,
                           const CodecOptions& o) {
  FrameOfData f;
  f.frame_number = number;
  RigidBody rb;
  rb.id = 1;
  rb.p_world = Eigen::Vector3d(0.1 * number, 0.2, 0.3);
  rb.tracking_valid = true;
  f.rigid_bodies.push_back(rb);
  f.params = models_changed ? 0x02 : 0;
  return *EncodeFrameOfData(f, o);
}

TEST(NatNetClient, HandshakeFramesModelRefreshAndKeepAlive) {
  FakeMotive motive(NatNetVersion{4, 1, 0, 0});
  std::atomic<int> callbacks{0};
  NatNetClientOptions o;
  o.server = motive.socket().local();
  o.bind_host = "127.0.0.1";
  o.data_port = 0;
  o.keepalive_interval = absl::Milliseconds(10);
  o.on_frame = [&callbacks](const FrameOfData&) { ++callbacks; };
  absl::StatusOr<std::unique_ptr<NatNetClient>> client =
      NatNetClient::Connect(o);
  ASSERT_TRUE(client.ok()) << client.status();
  NatNetClient& c = **client;
  EXPECT_EQ(c.server_info().sender.app_name, "Motive");
  EXPECT_EQ(c.codec_options().version, (NatNetVersion{4, 1, 0, 0}));
  EXPECT_EQ(motive.connects(), 1);
  ASSERT_TRUE(Eventually([&] { return c.model_definitions() != nullptr; }));
  EXPECT_EQ(c.model_definitions()->rigid_bodies[0].name, "ee_body");

  const udp::Endpoint data = *udp::Endpoint::Parse("127.0.0.1", c.data_port());
  for (int32_t n : {10, 11, 13}) {  // frame 12 lost
    ASSERT_TRUE(
        motive.socket().SendTo(Frame(n, false, c.codec_options()), data).ok());
  }
  ASSERT_TRUE(Eventually([&] { return c.counters().frames == 3; }));
  EXPECT_EQ(c.counters().dropped_frames, 1u);
  ASSERT_NE(c.latest_frame(), nullptr);
  EXPECT_EQ(c.latest_frame()->frame_number, 13);
  // The fake encodes world coordinates; the client's parse returns them.
  EXPECT_TRUE(c.latest_frame()->rigid_bodies[0].p_world.isApprox(
      Eigen::Vector3d(1.3, 0.2, 0.3), 1e-6));

  // Models changed -> definitions requested again (once per rising edge).
  ASSERT_TRUE(
      motive.socket().SendTo(Frame(14, true, c.codec_options()), data).ok());
  ASSERT_TRUE(
      motive.socket().SendTo(Frame(15, true, c.codec_options()), data).ok());
  ASSERT_TRUE(Eventually([&] { return motive.model_requests() == 2; }));
  ASSERT_TRUE(Eventually([&] { return c.counters().model_definitions == 2; }));
  // The callback runs after the counters are booked: wait for both.
  ASSERT_TRUE(Eventually(
      [&] { return c.counters().frames == 5 && callbacks.load() == 5; }));

  // Garbage on the data port is counted, not fatal.
  ASSERT_TRUE(
      motive.socket().SendTo(absl::string_view("\x07\x00\x10"), data).ok());
  ASSERT_TRUE(Eventually([&] { return c.counters().parse_errors == 1; }));

  // The client books a keep-alive after sending it: the server may count
  // it first (seen once under load: 2 received, 1 booked). Wait for both.
  ASSERT_TRUE(Eventually([&] {
    return motive.keepalives() >= 2 && c.counters().keepalives_sent >= 2;
  }));
  c.Stop();
  ASSERT_TRUE(Eventually([&] { return motive.disconnects() == 1; }));
}

TEST(NatNetClient, ConnectTimesOutWithoutServerAndRejectsOldVersions) {
  udp::UdpSocket silent = *udp::UdpSocket::Bind("127.0.0.1", 0);
  NatNetClientOptions o;
  o.server = silent.local();
  o.bind_host = "127.0.0.1";
  o.data_port = 0;
  o.connect_timeout = absl::Milliseconds(30);
  absl::StatusOr<std::unique_ptr<NatNetClient>> c = NatNetClient::Connect(o);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), absl::StatusCode::kDeadlineExceeded);

  FakeMotive old(NatNetVersion{2, 10, 0, 0});
  o.server = old.socket().local();
  o.connect_timeout = absl::Seconds(5);
  c = NatNetClient::Connect(o);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace visforce::drivers::natnet
