#include "sim/wire/motive_emulator.h"

#include <cmath>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "libs/drivers/natnet/natnet_client.h"
#include "sim/wire/wire_test_util.h"

namespace visforce::sim::wire {
namespace {

namespace natnet = drivers::natnet;
namespace udp = drivers::udp;

constexpr double kDepthSigma = 0.5e-3, kLateralSigma = 0.1e-3;

void AddMarker(MarkerLayout* layout, double x, double y, double z) {
  auto* m = layout->add_markers();
  m->set_x(x);
  m->set_y(y);
  m->set_z(z);
}

Scenario MakeScenario(bool z_up = false) {
  Scenario s;
  s.set_seed(31);
  AddMarker(s.mutable_ee_body_markers(), 0, 0, 0);
  AddMarker(s.mutable_ee_body_markers(), 0.08, 0, 0);
  AddMarker(s.mutable_ee_body_markers(), 0, 0.12, 0);
  AddMarker(s.mutable_ee_body_markers(), 0.05, 0.05, 0.03);
  auto* probe = s.mutable_probe()->mutable_markers();
  AddMarker(probe, 0, 0, 0.1);
  AddMarker(probe, 0.04, 0, 0.15);
  AddMarker(probe, -0.03, 0.02, 0.2);
  auto* t = s.mutable_tracker();
  t->mutable_depth_axis_world()->set_y(1);
  t->set_depth_stddev_m(kDepthSigma);
  t->set_lateral_stddev_m(kLateralSigma);
  t->set_frame_rate_hz(240);
  t->set_latency_s(0.005);
  t->set_z_up(z_up);
  return s;
}

Eigen::Isometry3d EePose() {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() =
      Eigen::AngleAxisd(0.6, Eigen::Vector3d(0.2, -0.5, 1).normalized())
          .toRotationMatrix();
  X.translation() = Eigen::Vector3d(1.4, -0.6, 1.1);
  return X;
}

Eigen::Isometry3d ProbePose() {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() =
      Eigen::AngleAxisd(-1.2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  X.translation() = Eigen::Vector3d(0.7, 0.2, 0.9);
  return X;
}

struct Rig {
  GuardedFakeTruth truth;
  std::unique_ptr<MotiveEmulator> motive;

  explicit Rig(MotiveEmulatorOptions o = {}, bool z_up = false) {
    truth.Update([](devices::FakeCellTruth& t) {
      t.set_time_s(12.5);
      t.set_pose("ee_body", EePose());
      t.set_pose("probe_body", ProbePose());
    });
    absl::StatusOr<devices::Tracker> tracker =
        devices::Tracker::FromScenario(MakeScenario(z_up));
    EXPECT_TRUE(tracker.ok()) << tracker.status();
    o.bind_host = "127.0.0.1";
    o.command_port = 0;
    absl::StatusOr<std::unique_ptr<MotiveEmulator>> e =
        MotiveEmulator::Start(o, *std::move(tracker), &truth.source);
    EXPECT_TRUE(e.ok()) << e.status();
    if (e.ok()) motive = *std::move(e);
  }
  udp::Endpoint command() const {
    return *udp::Endpoint::Parse("127.0.0.1", motive->command_port());
  }
  std::unique_ptr<natnet::NatNetClient> Client(
      natnet::UpAxis up = natnet::UpAxis::kYUp) {
    natnet::NatNetClientOptions o;
    o.server = command();
    o.bind_host = "127.0.0.1";
    o.data_port = 0;
    o.up_axis = up;
    absl::StatusOr<std::unique_ptr<natnet::NatNetClient>> c =
        natnet::NatNetClient::Connect(o);
    EXPECT_TRUE(c.ok()) << c.status();
    return c.ok() ? *std::move(c) : nullptr;
  }
};

const natnet::RigidBody* Body(const natnet::FrameOfData& f, int32_t id) {
  for (const natnet::RigidBody& b : f.rigid_bodies) {
    if (b.id == id) return &b;
  }
  return nullptr;
}

TEST(MotiveEmulatorTest, NatNetClientGetsTheTruthWithinTrackerNoise) {
  Rig rig;
  ASSERT_NE(rig.motive, nullptr);
  absl::Mutex mu;
  std::vector<natnet::FrameOfData> frames;
  natnet::NatNetClientOptions o;
  o.server = rig.command();
  o.bind_host = "127.0.0.1";
  o.data_port = 0;
  o.on_frame = [&](const natnet::FrameOfData& f) {
    absl::MutexLock lock(&mu);
    frames.push_back(f);
  };
  absl::StatusOr<std::unique_ptr<natnet::NatNetClient>> client =
      natnet::NatNetClient::Connect(o);
  ASSERT_TRUE(client.ok()) << client.status();
  EXPECT_TRUE((*client)->server_info().sender.natnet_version ==
              (natnet::NatNetVersion{4, 1, 0, 0}));
  EXPECT_TRUE((*client)->server_info().has_connection_info);
  ASSERT_TRUE(WaitFor([&] {
    absl::MutexLock lock(&mu);
    return frames.size() >= 100 && (*client)->model_definitions() != nullptr;
  }));
  // Model definitions: both bodies with their layouts (body frame).
  std::shared_ptr<const natnet::ModelDefinitions> defs =
      (*client)->model_definitions();
  ASSERT_EQ(defs->rigid_bodies.size(), 2u);
  EXPECT_EQ(defs->rigid_bodies[0].name, "ee_body");
  EXPECT_EQ(defs->rigid_bodies[0].id, devices::kEeBodyId);
  ASSERT_EQ(defs->rigid_bodies[0].markers.size(), 4u);
  EXPECT_TRUE(defs->rigid_bodies[0].markers[2].p_body.isApprox(
      Eigen::Vector3d(0, 0.12, 0), 1e-6));
  EXPECT_EQ(defs->rigid_bodies[1].name, "probe_body");
  EXPECT_EQ(defs->rigid_bodies[1].markers.size(), 3u);

  // Poses: each frame within a few sigma, the mean of 100 much closer.
  absl::MutexLock lock(&mu);
  Eigen::Vector3d mean_ee = Eigen::Vector3d::Zero();
  double max_angle = 0;
  for (size_t k = 0; k < 100; ++k) {
    const natnet::RigidBody* ee = Body(frames[k], devices::kEeBodyId);
    const natnet::RigidBody* probe = Body(frames[k], devices::kProbeBodyId);
    ASSERT_TRUE(ee != nullptr && probe != nullptr);
    ASSERT_TRUE(ee->tracking_valid && probe->tracking_valid);
    EXPECT_LT((ee->p_world - EePose().translation()).norm(), 5e-3);
    EXPECT_LT((probe->p_world - ProbePose().translation()).norm(), 8e-3);
    mean_ee += ee->p_world / 100;
    max_angle = std::max(max_angle, ee->q_world_body.angularDistance(
                                        Eigen::Quaterniond(EePose().linear())));
    EXPECT_GT(ee->mean_marker_error, 0);
    EXPECT_LT(ee->mean_marker_error, 3e-3);
  }
  // The origin error also carries the rotation error times the lever, so the
  // bound is loose; a frame mix-up (Y-up vs Z-up) is off by metres.
  EXPECT_LT((mean_ee - EePose().translation()).norm(), 1.5e-3);
  EXPECT_LT(max_angle, 0.05);
  // Frame numbers count up; labeled markers carry the body id.
  EXPECT_GT(frames[99].frame_number, frames[0].frame_number);
  ASSERT_FALSE(frames[0].labeled_markers.empty());
  EXPECT_EQ(frames[0].labeled_markers[0].model_id(), devices::kEeBodyId);
  EXPECT_EQ(frames[0].labeled_markers[0].marker_id(), 1);
  // Timestamps: mid-exposure = the truth's time; transmit 5 ms later.
  EXPECT_DOUBLE_EQ(frames[0].timestamp, 12.5);
  const uint64_t hz = (*client)->server_info().high_res_clock_frequency;
  EXPECT_EQ(hz, 10000000u);
  EXPECT_EQ(frames[0].camera_mid_exposure_ticks, 125000000u);
  EXPECT_EQ(frames[0].transmit_ticks - frames[0].camera_mid_exposure_ticks,
            50000u);
}

TEST(MotiveEmulatorTest, ADropoutMakesTheBodyInvalid) {
  Rig rig;
  ASSERT_NE(rig.motive, nullptr);
  std::unique_ptr<natnet::NatNetClient> client = rig.Client();
  ASSERT_NE(client, nullptr);
  auto probe_valid = [&]() -> std::optional<bool> {
    std::shared_ptr<const natnet::FrameOfData> f = client->latest_frame();
    if (f == nullptr) return std::nullopt;
    const natnet::RigidBody* b = Body(*f, devices::kProbeBodyId);
    if (b == nullptr) return std::nullopt;
    return b->tracking_valid;
  };
  ASSERT_TRUE(WaitFor([&] { return probe_valid() == true; }));
  ASSERT_TRUE(rig.motive->SetBodyHidden("probe_body", true).ok());
  ASSERT_TRUE(WaitFor([&] { return probe_valid() == false; }));
  {
    std::shared_ptr<const natnet::FrameOfData> f = client->latest_frame();
    EXPECT_TRUE(Body(*f, devices::kEeBodyId)->tracking_valid);
    // Its markers are reported occluded.
    int occluded = 0;
    for (const natnet::LabeledMarker& m : f->labeled_markers) {
      if (m.model_id() == devices::kProbeBodyId && (m.params & 0x01))
        ++occluded;
    }
    EXPECT_EQ(occluded, 3);
  }
  ASSERT_TRUE(rig.motive->SetBodyHidden("probe_body", false).ok());
  ASSERT_TRUE(WaitFor([&] { return probe_valid() == true; }));
  EXPECT_FALSE(rig.motive->SetBodyHidden("nose", true).ok());
}

// The bytes on the wire are Motive's Y-up: p_motive = (x, z, -y) of world.
TEST(MotiveEmulatorTest, WireIsYUpUnlessZUp) {
  for (bool z_up : {false, true}) {
    SCOPED_TRACE(z_up ? "z_up" : "y_up");
    MotiveEmulatorOptions o;
    Rig rig(o, z_up);
    ASSERT_NE(rig.motive, nullptr);
    absl::StatusOr<udp::UdpSocket> raw = udp::UdpSocket::Bind("127.0.0.1", 0);
    ASSERT_TRUE(raw.ok());
    natnet::ConnectRequest hello;
    hello.sender = natnet::SenderInfo{"raw", {1, 0, 0, 0}, {4, 1, 0, 0}};
    ASSERT_TRUE(raw->SendTo(*natnet::EncodeConnect(hello), rig.command()).ok());
    natnet::CodecOptions identity;
    identity.version = {4, 1, 0, 0};
    identity.up_axis = natnet::UpAxis::kZUp;  // no mapping: Motive's numbers
    std::optional<natnet::FrameOfData> frame;
    for (int i = 0; i < 100 && !frame.has_value(); ++i) {
      absl::StatusOr<udp::UdpSocket::Datagram> d =
          raw->Receive(absl::Seconds(5));
      ASSERT_TRUE(d.ok()) << d.status();
      absl::StatusOr<natnet::PacketView> v = natnet::SplitPacket(d->data);
      ASSERT_TRUE(v.ok());
      if (v->message_id ==
          static_cast<uint16_t>(natnet::MessageId::kFrameOfData)) {
        absl::StatusOr<natnet::FrameOfData> f =
            natnet::DecodeFrameOfData(d->data, identity);
        ASSERT_TRUE(f.ok()) << f.status();
        frame = *f;
      }
    }
    ASSERT_TRUE(frame.has_value());
    const natnet::RigidBody* ee = Body(*frame, devices::kEeBodyId);
    ASSERT_NE(ee, nullptr);
    const Eigen::Vector3d w = EePose().translation();
    const Eigen::Vector3d expected =
        z_up ? w : Eigen::Vector3d(w.x(), w.z(), -w.y());
    EXPECT_LT((ee->p_world - expected).norm(), 5e-3)
        << ee->p_world.transpose() << " vs " << expected.transpose();
    EXPECT_EQ(rig.motive->codec_options().up_axis,
              z_up ? natnet::UpAxis::kZUp : natnet::UpAxis::kYUp);
  }
}

TEST(MotiveEmulatorTest, SilentClientsAreDroppedAndUnknownRequestsAnswered) {
  MotiveEmulatorOptions o;
  o.client_timeout = absl::Milliseconds(200);
  Rig rig(o);
  ASSERT_NE(rig.motive, nullptr);
  absl::StatusOr<udp::UdpSocket> raw = udp::UdpSocket::Bind("127.0.0.1", 0);
  ASSERT_TRUE(raw.ok());
  ASSERT_TRUE(raw->SendTo(natnet::EncodeEmpty(natnet::MessageId::kConnect),
                          rig.command())
                  .ok());
  ASSERT_TRUE(WaitFor([&] { return rig.motive->counters().clients == 1; }));
  // Never a keep-alive: dropped after the timeout.
  ASSERT_TRUE(WaitFor([&] { return rig.motive->counters().clients == 0; }));
  EXPECT_EQ(rig.motive->counters().clients_timed_out, 1u);
  // An unknown message id is answered with NAT_UNRECOGNIZED_REQUEST.
  ASSERT_TRUE(
      raw->SendTo(absl::string_view("\x2a\x00\x00\x00", 4), rig.command())
          .ok());
  bool answered = false;
  for (int i = 0; i < 1000 && !answered; ++i) {
    absl::StatusOr<udp::UdpSocket::Datagram> d = raw->Receive(absl::Seconds(5));
    ASSERT_TRUE(d.ok()) << d.status();
    absl::StatusOr<natnet::PacketView> v = natnet::SplitPacket(d->data);
    answered =
        v.ok() && v->message_id == static_cast<uint16_t>(
                                       natnet::MessageId::kUnrecognizedRequest);
  }
  EXPECT_TRUE(answered);
  EXPECT_EQ(rig.motive->counters().unrecognized, 1u);
}

TEST(MotiveEmulatorTest, KeepAlivesKeepTheClientAndDisconnectDropsIt) {
  MotiveEmulatorOptions o;
  o.client_timeout = absl::Milliseconds(300);
  Rig rig(o);
  ASSERT_NE(rig.motive, nullptr);
  natnet::NatNetClientOptions co;
  co.server = rig.command();
  co.bind_host = "127.0.0.1";
  co.data_port = 0;
  co.keepalive_interval = absl::Milliseconds(50);
  absl::StatusOr<std::unique_ptr<natnet::NatNetClient>> client =
      natnet::NatNetClient::Connect(co);
  ASSERT_TRUE(client.ok()) << client.status();
  ASSERT_TRUE(WaitFor([&] { return rig.motive->counters().keepalives >= 20; }));
  EXPECT_EQ(rig.motive->counters().clients, 1u);
  EXPECT_EQ(rig.motive->counters().clients_timed_out, 0u);
  (*client)->Stop();
  ASSERT_TRUE(WaitFor([&] { return rig.motive->counters().disconnects == 1; }));
  EXPECT_EQ(rig.motive->counters().clients, 0u);
}

TEST(MotiveEmulatorTest, PacketLossLosesFramesTheClientSeesAsGaps) {
  Rig rig;
  ASSERT_NE(rig.motive, nullptr);
  EXPECT_FALSE(rig.motive->SetPacketLoss(-0.1).ok());
  std::unique_ptr<natnet::NatNetClient> client = rig.Client();
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(WaitFor([&] { return client->counters().frames >= 10; }));
  ASSERT_TRUE(rig.motive->SetPacketLoss(0.25).ok());
  const MotiveCounters a = rig.motive->counters();
  const natnet::NatNetClientCounters ca = client->counters();
  ASSERT_TRUE(WaitFor(
      [&] { return rig.motive->counters().frames >= a.frames + 300; }));
  ASSERT_TRUE(rig.motive->SetPacketLoss(0).ok());
  const MotiveCounters b = rig.motive->counters();
  const double lost = static_cast<double>(b.frames_lost - a.frames_lost);
  const double total =
      lost + static_cast<double>(b.frames_sent - a.frames_sent);
  // 25% of 300+ datagrams (binomial sd ~2.5%; 6 sd bounds).
  EXPECT_NEAR(lost / total, 0.25, 0.15);
  // The client sees them as gaps in the frame numbers.
  ASSERT_TRUE(WaitFor([&] {
    return client->counters().dropped_frames - ca.dropped_frames + 2 >=
           b.frames_lost - a.frames_lost;
  }));
  // With the loss off, no more are lost.
  const uint64_t lost_before = rig.motive->counters().frames_lost;
  ASSERT_TRUE(WaitFor(
      [&] { return rig.motive->counters().frames >= b.frames + 50; }));
  EXPECT_EQ(rig.motive->counters().frames_lost, lost_before);
}

}  // namespace
}  // namespace visforce::sim::wire
