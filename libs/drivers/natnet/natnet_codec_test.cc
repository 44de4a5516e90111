#include "libs/drivers/natnet/natnet_codec.h"

#include <cmath>
#include <initializer_list>
#include <random>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace visforce::drivers::natnet {
namespace {

using ::testing::HasSubstr;

// Test packets are written byte by byte from the NatNet packet description
// (little-endian). Float constants used below:
//   1.0f = 00 00 80 3F   2.0f = 00 00 00 40   3.0f = 00 00 40 40
//   0.5f = 00 00 00 3F   0.25f = 00 00 80 3E  -1.0f = 00 00 80 BF
//   0.70710677f = F3 04 35 3F   0.001f = 6F 12 83 3A   4.0f = 00 00 80 40
//   12.5 (double) = 00 00 00 00 00 00 29 40
using Bytes = std::vector<uint8_t>;

void Put(Bytes* out, std::initializer_list<uint8_t> b) {
  out->insert(out->end(), b.begin(), b.end());
}
void PutText(Bytes* out, const std::string& s) {  // with the NUL
  out->insert(out->end(), s.begin(), s.end());
  out->push_back(0);
}
void PutPadded(Bytes* out, const std::string& s, size_t n) {
  out->insert(out->end(), s.begin(), s.end());
  out->insert(out->end(), n - s.size(), 0);
}

constexpr float kH = 0.70710677f;

CodecOptions Options(uint8_t major, uint8_t minor, UpAxis up = UpAxis::kYUp) {
  CodecOptions o;
  o.version = NatNetVersion{major, minor, 0, 0};
  o.up_axis = up;
  return o;
}

// ---- server info / connect -------------------------------------------------

Bytes ServerInfoPacket() {
  Bytes p;
  Put(&p, {0x01, 0x00});         // NAT_SERVERINFO
  Put(&p, {0x17, 0x01});         // payload 279 bytes
  PutPadded(&p, "Motive", 256);  // szName[256]
  Put(&p, {3, 1, 0, 0});         // app version 3.1.0.0
  Put(&p, {4, 1, 0, 0});         // NatNet version 4.1.0.0
  Put(&p, {0x80, 0x96, 0x98, 0x00, 0x00, 0x00, 0x00, 0x00});  // 10 MHz clock
  Put(&p, {0xE7, 0x05});                                      // data port 1511
  Put(&p, {0x01});                                            // multicast
  Put(&p, {239, 255, 42, 99});  // group 239.255.42.99
  return p;
}

TEST(ServerInfo, ParsesHandWrittenPacket) {
  const Bytes p = ServerInfoPacket();
  ASSERT_EQ(p.size(), 4u + 279u);
  absl::StatusOr<ServerInfo> info = DecodeServerInfo(p);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->sender.app_name, "Motive");
  EXPECT_EQ(info->sender.app_version, (std::array<uint8_t, 4>{3, 1, 0, 0}));
  EXPECT_EQ(info->sender.natnet_version, (NatNetVersion{4, 1, 0, 0}));
  EXPECT_TRUE(info->has_connection_info);
  EXPECT_EQ(info->high_res_clock_frequency, 10000000u);
  EXPECT_EQ(info->data_port, 1511);
  EXPECT_TRUE(info->is_multicast);
  EXPECT_EQ(info->multicast_address,
            (std::array<uint8_t, 4>{239, 255, 42, 99}));
}

TEST(ServerInfo, AcceptsSenderOnlyAndRejectsOddSizes) {
  Bytes p = ServerInfoPacket();
  p.resize(4 + 264);
  p[2] = 0x08;  // payload 264 = 0x0108
  p[3] = 0x01;
  absl::StatusOr<ServerInfo> info = DecodeServerInfo(p);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_FALSE(info->has_connection_info);
  EXPECT_EQ(info->sender.natnet_version.major, 4);

  p.resize(4 + 270);
  p[2] = 0x0E;  // 270: neither
  EXPECT_THAT(DecodeServerInfo(p).status().message(), HasSubstr("270 bytes"));

  Bytes wrong = ServerInfoPacket();
  wrong[0] = 0x07;
  EXPECT_THAT(DecodeServerInfo(wrong).status().message(),
              HasSubstr("message id is 7"));
}

TEST(ServerInfo, RejectsEveryTruncation) {
  const Bytes p = ServerInfoPacket();
  for (size_t n = 0; n < p.size(); ++n) {
    Bytes cut(p.begin(), p.begin() + n);
    EXPECT_FALSE(DecodeServerInfo(cut).ok()) << n;
  }
}

TEST(Connect, ParsesBareGreetingAndFullRequest) {
  const Bytes bare = {0x00, 0x00, 0x00, 0x00};
  absl::StatusOr<ConnectRequest> r = DecodeConnect(bare);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->sender.has_value());

  Bytes ping;
  Put(&ping, {0x00, 0x00, 0x05, 0x00});
  PutText(&ping, "Ping");
  r = DecodeConnect(ping);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->sender->app_name, "Ping");

  Bytes full;
  Put(&full, {0x00, 0x00});  // NAT_CONNECT
  Put(&full, {0x0D, 0x01});  // 269 bytes
  PutPadded(&full, "visforce", 256);
  Put(&full, {0, 1, 0, 0});  // app version
  Put(&full, {4, 2, 0, 0});  // client NatNet version
  Put(&full, {0x01});        // subscribed data only
  Put(&full, {4, 1, 0, 0});  // requested bitstream 4.1
  r = DecodeConnect(full);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->sender->app_name, "visforce");
  EXPECT_EQ(r->sender->natnet_version, (NatNetVersion{4, 2, 0, 0}));
  ASSERT_TRUE(r->options.has_value());
  EXPECT_TRUE(r->options->subscribed_data_only);
  EXPECT_EQ(r->options->bitstream_version, (NatNetVersion{4, 1, 0, 0}));

  const Bytes unterminated = {0x00, 0x00, 0x02, 0x00, 'h', 'i'};
  EXPECT_THAT(DecodeConnect(unterminated).status().message(),
              HasSubstr("no NUL terminator"));
}

TEST(Header, SplitsAndChecksLength) {
  const Bytes keepalive = {0x0A, 0x00, 0x00, 0x00};
  absl::StatusOr<PacketView> v = SplitPacket(keepalive);
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(v->message_id, 10);
  EXPECT_TRUE(v->payload.empty());
  const Bytes lying = {0x07, 0x00, 0x10, 0x00, 0x01};  // claims 16 bytes
  EXPECT_THAT(SplitPacket(lying).status().message(),
              HasSubstr("declares 16 bytes"));
  const Bytes tiny = {0x07};
  EXPECT_FALSE(SplitPacket(tiny).ok());
  const Bytes extra = {0x0A, 0x00, 0x00, 0x00, 0xFF};
  v = SplitPacket(extra);
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(v->trailing_bytes, 1u);
}

// ---- frames
// ------------------------------------------------------------------

// NatNet 3.1 frame: no per-block byte counts, no assets, no PTP stamp.
Bytes Frame31() {
  Bytes p;
  Put(&p, {0x07, 0x00});              // NAT_FRAMEOFDATA
  Put(&p, {0xB5, 0x00});              // payload 181 bytes
  Put(&p, {0xD2, 0x04, 0x00, 0x00});  // frame number 1234
  // marker sets
  Put(&p, {0x01, 0x00, 0x00, 0x00});  // 1 marker set
  PutText(&p, "ee");                  // name
  Put(&p, {0x01, 0x00, 0x00, 0x00});  // 1 marker
  Put(&p, {0x00, 0x00, 0x80, 0x3F,    // x 1.0
           0x00, 0x00, 0x00, 0x40,    // y 2.0
           0x00, 0x00, 0x40, 0x40});  // z 3.0
  // legacy other markers
  Put(&p, {0x00, 0x00, 0x00, 0x00});  // 0
  // rigid bodies
  Put(&p, {0x01, 0x00, 0x00, 0x00});  // 1 rigid body
  Put(&p, {0x07, 0x00, 0x00, 0x00});  // id 7
  Put(&p, {0x00, 0x00, 0x80, 0x3F,    // x 1.0
           0x00, 0x00, 0x00, 0x40,    // y 2.0
           0x00, 0x00, 0x40, 0x40});  // z 3.0
  Put(&p, {0x00, 0x00, 0x00, 0x00,    // qx 0
           0xF3, 0x04, 0x35, 0x3F,    // qy 0.70710677
           0x00, 0x00, 0x00, 0x00,    // qz 0
           0xF3, 0x04, 0x35, 0x3F});  // qw 0.70710677
  Put(&p, {0x6F, 0x12, 0x83, 0x3A});  // mean marker error 0.001
  Put(&p, {0x01, 0x00});              // params: tracking valid
  // skeletons
  Put(&p, {0x00, 0x00, 0x00, 0x00});  // 0
  // labeled markers
  Put(&p, {0x01, 0x00, 0x00, 0x00});  // 1 labeled marker
  Put(&p, {0x02, 0x00, 0x07, 0x00});  // id: model 7, marker 2
  Put(&p, {0x00, 0x00, 0x00, 0x3F,    // x 0.5
           0x00, 0x00, 0x80, 0x3E,    // y 0.25
           0x00, 0x00, 0x80, 0xBF});  // z -1.0
  Put(&p, {0x6F, 0x12, 0x83, 0x3A});  // size 0.001
  Put(&p, {0x08, 0x00});              // params: has model
  Put(&p, {0x6F, 0x12, 0x83, 0x3A});  // residual 0.001
  // force plates
  Put(&p, {0x01, 0x00, 0x00, 0x00});  // 1 plate
  Put(&p, {0x01, 0x00, 0x00, 0x00});  // id 1
  Put(&p, {0x02, 0x00, 0x00, 0x00});  // 2 channels
  Put(&p, {0x01, 0x00, 0x00, 0x00});  //   channel 0: 1 sample
  Put(&p, {0x00, 0x00, 0x80, 0x40});  //     4.0
  Put(&p, {0x00, 0x00, 0x00, 0x00});  //   channel 1: 0 samples
  // devices
  Put(&p, {0x00, 0x00, 0x00, 0x00});  // 0
  // suffix
  Put(&p, {0x04, 0x03, 0x02, 0x01});  // timecode 0x01020304
  Put(&p, {0x05, 0x00, 0x00, 0x00});  // timecode sub 5
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x29, 0x40});  // 12.5 s
  Put(&p, {0x64, 0, 0, 0, 0, 0, 0, 0});     // mid-exposure 100
  Put(&p, {0xC8, 0, 0, 0, 0, 0, 0, 0});     // data received 200
  Put(&p, {0x2C, 0x01, 0, 0, 0, 0, 0, 0});  // transmit 300
  Put(&p, {0x03, 0x00});                    // params: recording, models changed
  Put(&p, {0x00, 0x00, 0x00, 0x00});        // end of data
  return p;
}

TEST(FrameOfData, ParsesHandWritten31FrameYUp) {
  const Bytes p = Frame31();
  ASSERT_EQ(p.size(), 4u + 181u);
  absl::StatusOr<FrameOfData> f = DecodeFrameOfData(p, Options(3, 1));
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->frame_number, 1234);
  ASSERT_EQ(f->marker_sets.size(), 1u);
  EXPECT_EQ(f->marker_sets[0].name, "ee");
  ASSERT_EQ(f->marker_sets[0].p_world.size(), 1u);
  // Motive Y-up (1, 2, 3) -> world (x, -z, y) = (1, -3, 2).
  EXPECT_TRUE(
      f->marker_sets[0].p_world[0].isApprox(Eigen::Vector3d(1, -3, 2), 1e-12));
  EXPECT_TRUE(f->other_markers_world.empty());

  ASSERT_EQ(f->rigid_bodies.size(), 1u);
  const RigidBody& rb = f->rigid_bodies[0];
  EXPECT_EQ(rb.id, 7);
  EXPECT_TRUE(rb.tracking_valid);
  EXPECT_EQ(rb.params, 1);
  EXPECT_TRUE(rb.p_world.isApprox(Eigen::Vector3d(1, -3, 2), 1e-12));
  EXPECT_NEAR(rb.mean_marker_error, 0.001, 1e-9);
  // The body is turned 90 deg about Motive's up axis Y: its x axis points
  // along Motive -Z, which is world +Y; its y axis along Motive +Y = world +Z.
  EXPECT_TRUE((rb.q_world_body * Eigen::Vector3d::UnitX())
                  .isApprox(Eigen::Vector3d::UnitY(), 1e-6));
  EXPECT_TRUE((rb.q_world_body * Eigen::Vector3d::UnitY())
                  .isApprox(Eigen::Vector3d::UnitZ(), 1e-6));
  EXPECT_NEAR(rb.q_world_body.norm(), 1.0, 1e-12);

  ASSERT_EQ(f->labeled_markers.size(), 1u);
  const LabeledMarker& m = f->labeled_markers[0];
  EXPECT_EQ(m.model_id(), 7);
  EXPECT_EQ(m.marker_id(), 2);
  EXPECT_TRUE(m.p_world.isApprox(Eigen::Vector3d(0.5, 1.0, 0.25), 1e-12));
  EXPECT_EQ(m.params, 0x08);
  EXPECT_NEAR(m.size, 0.001, 1e-9);
  EXPECT_NEAR(m.residual, 0.001, 1e-9);

  ASSERT_EQ(f->force_plates.size(), 1u);
  EXPECT_EQ(f->force_plates[0].id, 1);
  ASSERT_EQ(f->force_plates[0].channels.size(), 2u);
  EXPECT_EQ(f->force_plates[0].channels[0], std::vector<float>{4.0f});
  EXPECT_TRUE(f->force_plates[0].channels[1].empty());
  EXPECT_TRUE(f->devices.empty());
  EXPECT_TRUE(f->skeletons.empty());
  EXPECT_TRUE(f->assets.empty());

  EXPECT_EQ(f->timecode, 0x01020304u);
  EXPECT_EQ(f->timecode_sub, 5u);
  EXPECT_DOUBLE_EQ(f->timestamp, 12.5);
  EXPECT_EQ(f->camera_mid_exposure_ticks, 100u);
  EXPECT_EQ(f->camera_data_received_ticks, 200u);
  EXPECT_EQ(f->transmit_ticks, 300u);
  EXPECT_TRUE(f->recording());
  EXPECT_TRUE(f->models_changed());
}

TEST(FrameOfData, ZUpIsIdentityAndScaleApplies) {
  CodecOptions o = Options(3, 1, UpAxis::kZUp);
  o.metres_per_unit = 0.001;  // Motive streaming millimetres
  absl::StatusOr<FrameOfData> f = DecodeFrameOfData(Frame31(), o);
  ASSERT_TRUE(f.ok()) << f.status();
  const RigidBody& rb = f->rigid_bodies[0];
  EXPECT_TRUE(rb.p_world.isApprox(Eigen::Vector3d(0.001, 0.002, 0.003)));
  EXPECT_NEAR(rb.q_world_body.w(), kH, 1e-7);
  EXPECT_NEAR(rb.q_world_body.y(), kH, 1e-7);
  EXPECT_NEAR(rb.mean_marker_error, 1e-6, 1e-12);
}

TEST(FrameOfData, YUpMappingIsAProperRotation) {
  // The marker set marker (1,2,3) and the labeled marker (0.5,0.25,-1) in
  // Motive: distances and handedness survive the mapping.
  absl::StatusOr<FrameOfData> y = DecodeFrameOfData(Frame31(), Options(3, 1));
  absl::StatusOr<FrameOfData> z =
      DecodeFrameOfData(Frame31(), Options(3, 1, UpAxis::kZUp));
  ASSERT_TRUE(y.ok() && z.ok());
  const Eigen::Vector3d a_y = y->marker_sets[0].p_world[0];
  const Eigen::Vector3d b_y = y->labeled_markers[0].p_world;
  const Eigen::Vector3d a_m = z->marker_sets[0].p_world[0];  // raw Motive
  const Eigen::Vector3d b_m = z->labeled_markers[0].p_world;
  EXPECT_NEAR((a_y - b_y).norm(), (a_m - b_m).norm(), 1e-12);
  EXPECT_NEAR(a_y.cross(b_y).dot(y->rigid_bodies[0].p_world),
              a_m.cross(b_m).dot(z->rigid_bodies[0].p_world), 1e-9);
  // Motive's up axis +Y becomes world +Z.
  const Eigen::Vector3d up =
      y->rigid_bodies[0].q_world_body *
      (z->rigid_bodies[0].q_world_body.conjugate() * Eigen::Vector3d::UnitY());
  EXPECT_TRUE(up.isApprox(Eigen::Vector3d::UnitZ(), 1e-6));
}

// NatNet 4.1 frame: byte counts after every block count, assets, PTP stamp.
Bytes Frame41() {
  Bytes p;
  Put(&p, {0x07, 0x00});              // NAT_FRAMEOFDATA
  Put(&p, {0x35, 0x01});              // payload 309 bytes
  Put(&p, {0x2A, 0x00, 0x00, 0x00});  // frame number 42
  // marker sets: 1, 19 bytes
  Put(&p, {0x01, 0x00, 0x00, 0x00, 0x13, 0x00, 0x00, 0x00});
  PutText(&p, "ee");
  Put(&p, {0x01, 0x00, 0x00, 0x00});
  Put(&p, {0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x40,
           0x40});  // (1, 2, 3)
  // other markers: 0, 0 bytes
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00});
  // rigid bodies: 1, 38 bytes
  Put(&p, {0x01, 0x00, 0x00, 0x00, 0x26, 0x00, 0x00, 0x00});
  Put(&p, {0x03, 0x00, 0x00, 0x00});  // id 3
  Put(&p, {0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
           0x00});  // (0.5, 0, 0)
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
           0x00, 0x00, 0x00, 0x00, 0x00});  // all-zero quat
  Put(&p, {0x00, 0x00, 0x00, 0x00});        // error 0
  Put(&p, {0x00, 0x00});                    // params: NOT tracked
  // skeletons: 1, 46 bytes
  Put(&p, {0x01, 0x00, 0x00, 0x00, 0x2E, 0x00, 0x00, 0x00});
  Put(&p, {0x09, 0x00, 0x00, 0x00});  // skeleton id 9
  Put(&p, {0x01, 0x00, 0x00, 0x00});  // 1 bone
  Put(&p, {0x01, 0x00, 0x09, 0x00});  // bone id 0x00090001
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00,
           0x00});  // (0, 1, 0)
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
           0x00, 0x00, 0x00, 0x80, 0x3F});  // identity
  Put(&p, {0x00, 0x00, 0x00, 0x00});        // error 0
  Put(&p, {0x01, 0x00});                    // tracked
  // assets: 1, 38 bytes
  Put(&p, {0x01, 0x00, 0x00, 0x00, 0x26, 0x00, 0x00, 0x00});
  Put(&p, {0x05, 0x00, 0x00, 0x00});  // asset id 5
  Put(&p, {0x00, 0x00, 0x00, 0x00});  // 0 rigid bodies
  Put(&p, {0x01, 0x00, 0x00, 0x00});  // 1 marker
  Put(&p, {0x0B, 0x00, 0x00, 0x00});  // id 11
  Put(&p, {0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x00,
           0x40});                    // (2, 2, 2)
  Put(&p, {0x6F, 0x12, 0x83, 0x3A});  // size 0.001
  Put(&p, {0x00, 0x00});              // params
  Put(&p, {0x00, 0x00, 0x00, 0x00});  // residual 0
  // labeled markers: 1, 26 bytes
  Put(&p, {0x01, 0x00, 0x00, 0x00, 0x1A, 0x00, 0x00, 0x00});
  Put(&p, {0x0C, 0x00, 0x00, 0x00});  // id 12 (point cloud)
  Put(&p, {0x00, 0x00, 0x80, 0xBF, 0x00, 0x00, 0x80, 0xBF, 0x00, 0x00, 0x80,
           0xBF});                    // (-1, -1, -1)
  Put(&p, {0x6F, 0x12, 0x83, 0x3A});  // size 0.001
  Put(&p, {0x10, 0x00});              // unlabeled
  Put(&p, {0x00, 0x00, 0x00, 0x00});  // residual 0
  // force plates: 0, 0 bytes
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00});
  // devices: 1, 20 bytes
  Put(&p, {0x01, 0x00, 0x00, 0x00, 0x14, 0x00, 0x00, 0x00});
  Put(&p, {0x02, 0x00, 0x00, 0x00});                          // id 2
  Put(&p, {0x01, 0x00, 0x00, 0x00});                          // 1 channel
  Put(&p, {0x02, 0x00, 0x00, 0x00});                          // 2 samples
  Put(&p, {0x00, 0x00, 0x80, 0x3E, 0x00, 0x00, 0x00, 0xBF});  // 0.25, -0.5
  // suffix
  Put(&p, {0x00, 0x00, 0x00, 0x00});                          // timecode 0
  Put(&p, {0x00, 0x00, 0x00, 0x00});                          // sub 0
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x29, 0x40});  // 12.5 s
  Put(&p, {0x01, 0, 0, 0, 0, 0, 0, 0});                       // mid-exposure 1
  Put(&p, {0x02, 0, 0, 0, 0, 0, 0, 0});                       // received 2
  Put(&p, {0x03, 0, 0, 0, 0, 0, 0, 0});                       // transmit 3
  Put(&p, {0x00, 0xF1, 0x53, 0x65});  // PTP seconds 1700000000
  Put(&p, {0x00, 0x00, 0x00, 0x80});  // PTP fraction 2^31
  Put(&p, {0x00, 0x00});              // params
  Put(&p, {0x00, 0x00, 0x00, 0x00});  // end of data
  return p;
}

TEST(FrameOfData, ParsesHandWritten41Frame) {
  const Bytes p = Frame41();
  ASSERT_EQ(p.size(), 4u + 309u);
  absl::StatusOr<FrameOfData> f = DecodeFrameOfData(p, Options(4, 1));
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->frame_number, 42);
  ASSERT_EQ(f->rigid_bodies.size(), 1u);
  // Untracked body with an all-zero quaternion: identity, flagged invalid.
  EXPECT_FALSE(f->rigid_bodies[0].tracking_valid);
  EXPECT_TRUE(f->rigid_bodies[0].q_world_body.isApprox(
      Eigen::Quaterniond(std::sqrt(0.5), std::sqrt(0.5), 0, 0)));
  EXPECT_TRUE(f->rigid_bodies[0].p_world.isApprox(Eigen::Vector3d(0.5, 0, 0)));
  ASSERT_EQ(f->skeletons.size(), 1u);
  EXPECT_EQ(f->skeletons[0].id, 9);
  ASSERT_EQ(f->skeletons[0].bones.size(), 1u);
  EXPECT_EQ(f->skeletons[0].bones[0].id, 0x00090001);
  // Motive (0, 1, 0) -> world (0, 0, 1).
  EXPECT_TRUE(f->skeletons[0].bones[0].p_world.isApprox(
      Eigen::Vector3d(0, 0, 1), 1e-12));
  ASSERT_EQ(f->assets.size(), 1u);
  EXPECT_EQ(f->assets[0].id, 5);
  EXPECT_TRUE(f->assets[0].rigid_bodies.empty());
  ASSERT_EQ(f->assets[0].markers.size(), 1u);
  EXPECT_EQ(f->assets[0].markers[0].id, 11);
  EXPECT_TRUE(f->assets[0].markers[0].p_world.isApprox(
      Eigen::Vector3d(2, -2, 2), 1e-12));
  ASSERT_EQ(f->labeled_markers.size(), 1u);
  EXPECT_EQ(f->labeled_markers[0].params, 0x10);
  EXPECT_TRUE(f->labeled_markers[0].p_world.isApprox(Eigen::Vector3d(-1, 1, -1),
                                                     1e-12));
  EXPECT_TRUE(f->force_plates.empty());
  ASSERT_EQ(f->devices.size(), 1u);
  EXPECT_EQ(f->devices[0].channels[0], (std::vector<float>{0.25f, -0.5f}));
  EXPECT_EQ(f->transmit_ticks, 3u);
  EXPECT_EQ(f->precision_timestamp_secs, 1700000000u);
  EXPECT_EQ(f->precision_timestamp_frac_secs, 0x80000000u);
  EXPECT_FALSE(f->recording());
}

TEST(FrameOfData, ChecksDeclaredBlockSizes) {
  Bytes p = Frame41();
  // The rigid body block's byte count sits at payload offset 4+27+8+4 = 43,
  // datagram offset 47. Claim 40 instead of 38.
  ASSERT_EQ(p[47], 0x26);
  p[47] = 0x28;
  absl::StatusOr<FrameOfData> f = DecodeFrameOfData(p, Options(4, 1));
  ASSERT_FALSE(f.ok());
  EXPECT_THAT(f.status().message(), HasSubstr("rigid bodies"));
  EXPECT_THAT(f.status().message(), HasSubstr("declares 40 bytes"));
  p[47] = 0x25;  // 37: the body's params run past the block
  f = DecodeFrameOfData(p, Options(4, 1));
  ASSERT_FALSE(f.ok());
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("rigid bodies: count 1 at offset 43 needs at least 38 "
                        "bytes, only 37 remain"));
}

TEST(FrameOfData, VersionDecidesTheLayout) {
  // The 3.1 frame read as 4.1 (and the reverse) must fail, not misparse.
  EXPECT_FALSE(DecodeFrameOfData(Frame31(), Options(4, 1)).ok());
  EXPECT_FALSE(DecodeFrameOfData(Frame41(), Options(3, 1)).ok());
  // 4.0 has the same layout as 3.x.
  EXPECT_TRUE(DecodeFrameOfData(Frame31(), Options(4, 0)).ok());
  absl::StatusOr<FrameOfData> old = DecodeFrameOfData(Frame31(), Options(2, 9));
  ASSERT_FALSE(old.ok());
  EXPECT_EQ(old.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_FALSE(DecodeFrameOfData(Frame31(), Options(0, 0)).ok());
}

// Rewrites the payload byte count so truncation hits the field parsers.
Bytes Truncated(const Bytes& p, size_t payload) {
  Bytes t(p.begin(), p.begin() + 4 + payload);
  t[2] = static_cast<uint8_t>(payload & 0xFF);
  t[3] = static_cast<uint8_t>(payload >> 8);
  return t;
}

TEST(FrameOfData, EveryTruncationFailsWithAnOffset) {
  for (const auto& [packet, opt] : {std::make_pair(Frame31(), Options(3, 1)),
                                    std::make_pair(Frame41(), Options(4, 1))}) {
    const size_t full = packet.size() - 4;
    for (size_t n = 0; n < full; ++n) {
      absl::StatusOr<FrameOfData> f =
          DecodeFrameOfData(Truncated(packet, n), opt);
      if (n == full - 4) {
        EXPECT_TRUE(f.ok()) << "the end-of-data tag is optional";
        continue;
      }
      ASSERT_FALSE(f.ok()) << n;
      EXPECT_THAT(f.status().message(), HasSubstr("offset")) << n;
    }
    // Cut datagram but an honest header: the payload check catches it.
    Bytes cut(packet.begin(), packet.end() - 1);
    EXPECT_THAT(DecodeFrameOfData(cut, opt).status().message(),
                HasSubstr("payload"));
    // Extra bytes inside the payload are an error.
    Bytes longer = packet;
    longer.insert(longer.end(), {1, 2, 3});
    size_t n = full + 3;
    longer[2] = n & 0xFF;
    longer[3] = n >> 8;
    EXPECT_THAT(DecodeFrameOfData(longer, opt).status().message(),
                HasSubstr("unexpected bytes"));
  }
}

TEST(FrameOfData, RejectsHostileCountsAndValues) {
  Bytes p = Frame31();
  // Rigid body count at datagram offset 4+4+23+4 = 35.
  ASSERT_EQ(p[35], 0x01);
  Bytes huge = p;
  huge[35] = 0xFF;
  huge[36] = 0xFF;
  huge[37] = 0xFF;
  huge[38] = 0x7F;
  EXPECT_THAT(DecodeFrameOfData(huge, Options(3, 1)).status().message(),
              HasSubstr("rigid bodies: count 2147483647"));
  Bytes negative = p;
  negative[38] = 0xFF;
  EXPECT_THAT(DecodeFrameOfData(negative, Options(3, 1)).status().message(),
              HasSubstr("negative count"));
  // A NaN rigid body x (offset 39 id, 43 x).
  Bytes nan = p;
  nan[43] = 0x00;
  nan[44] = 0x00;
  nan[45] = 0xC0;
  nan[46] = 0x7F;
  EXPECT_THAT(DecodeFrameOfData(nan, Options(3, 1)).status().message(),
              HasSubstr("non-finite"));
  // A tracked body with a zero quaternion (qy, qw at 59 and 67).
  Bytes zero_q = p;
  for (int i = 0; i < 4; ++i) zero_q[59 + i] = zero_q[67 + i] = 0;
  EXPECT_THAT(DecodeFrameOfData(zero_q, Options(3, 1)).status().message(),
              HasSubstr("quaternion norm 0"));
  // A marker set name without its NUL before the end of the datagram.
  Bytes no_nul;
  Put(&no_nul, {0x07, 0x00, 0x10, 0x00,  // 16-byte payload
                0x01, 0x00, 0x00, 0x00,  // frame 1
                0x01, 0x00, 0x00, 0x00,  // 1 marker set
                'a',  'b',  'c',  'd',  'e', 'f', 'g', 'h'});
  EXPECT_THAT(DecodeFrameOfData(no_nul, Options(3, 1)).status().message(),
              HasSubstr("no NUL terminator"));
}

TEST(FrameOfData, RandomCorruptionNeverCrashes) {
  std::mt19937 rng(2024);
  const Bytes base31 = Frame31();
  const Bytes base41 = Frame41();
  int ok = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    Bytes p = trial % 2 ? base31 : base41;
    for (int k = 0; k < 1 + trial % 4; ++k) p[rng() % p.size()] = rng();
    if (trial % 3 == 0) p.resize(rng() % (p.size() + 1));
    if (DecodeFrameOfData(p, trial % 2 ? Options(3, 1) : Options(4, 1)).ok()) {
      ++ok;
    }
  }
  EXPECT_LT(ok, 4000);
}

// ---- model definitions
// --------------------------------------------------------

Bytes ModelDefs41() {
  Bytes p;
  Put(&p, {0x05, 0x00});              // NAT_MODELDEF
  Put(&p, {0x96, 0x00});              // payload 150
  Put(&p, {0x04, 0x00, 0x00, 0x00});  // 4 datasets
  // 0: marker set, 13 bytes
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x0D, 0x00, 0x00, 0x00});
  PutText(&p, "ee");
  Put(&p, {0x02, 0x00, 0x00, 0x00});
  PutText(&p, "m1");
  PutText(&p, "m2");
  // 1: rigid body, 65 bytes
  Put(&p, {0x01, 0x00, 0x00, 0x00, 0x41, 0x00, 0x00, 0x00});
  PutText(&p, "ee");
  Put(&p, {0x07, 0x00, 0x00, 0x00});  // id 7
  Put(&p, {0xFF, 0xFF, 0xFF, 0xFF});  // parent -1
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
           0x00});                    // offset 0
  Put(&p, {0x02, 0x00, 0x00, 0x00});  // 2 markers
  Put(&p, {0x00, 0x00, 0x80, 0x3E, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
           0x00});  // marker 0 at (0.25, 0, 0)
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80, 0x3E, 0x00, 0x00, 0x00,
           0x00});                    // marker 1 at (0, 0.25, 0)
  Put(&p, {0x00, 0x00, 0x00, 0x00});  // active label 0
  Put(&p, {0x05, 0x00, 0x00, 0x00});  // active label 5
  PutText(&p, "m1");
  PutText(&p, "m2");
  // 2: camera, 33 bytes
  Put(&p, {0x05, 0x00, 0x00, 0x00, 0x21, 0x00, 0x00, 0x00});
  PutText(&p, "cam1");
  Put(&p, {0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x40,
           0x40});  // (1, 2, 3)
  Put(&p, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
           0x00, 0x00, 0x00, 0x80, 0x3F});  // identity
  // 3: a type this parser does not know, 3 bytes
  Put(&p, {0x2A, 0x00, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00});
  Put(&p, {0xAA, 0xBB, 0xCC});
  return p;
}

TEST(ModelDefinitions, ParsesHandWritten41Descriptions) {
  const Bytes p = ModelDefs41();
  ASSERT_EQ(p.size(), 4u + 150u);
  absl::StatusOr<ModelDefinitions> d = DecodeModelDefinitions(p, Options(4, 1));
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_EQ(d->marker_sets.size(), 1u);
  EXPECT_EQ(d->marker_sets[0].name, "ee");
  EXPECT_EQ(d->marker_sets[0].marker_names,
            (std::vector<std::string>{"m1", "m2"}));
  ASSERT_EQ(d->rigid_bodies.size(), 1u);
  const RigidBodyDescription& rb = d->rigid_bodies[0];
  EXPECT_EQ(rb.name, "ee");
  EXPECT_EQ(rb.id, 7);
  EXPECT_EQ(rb.parent_id, -1);
  ASSERT_EQ(rb.markers.size(), 2u);
  // Body-frame offsets are not re-axed.
  EXPECT_TRUE(rb.markers[0].p_body.isApprox(Eigen::Vector3d(0.25, 0, 0)));
  EXPECT_TRUE(rb.markers[1].p_body.isApprox(Eigen::Vector3d(0, 0.25, 0)));
  EXPECT_EQ(rb.markers[1].active_label, 5);
  EXPECT_EQ(rb.markers[1].name, "m2");
  ASSERT_EQ(d->cameras.size(), 1u);
  EXPECT_EQ(d->cameras[0].name, "cam1");
  EXPECT_TRUE(d->cameras[0].p_world.isApprox(Eigen::Vector3d(1, -3, 2)));
  // An identity camera in Motive is the +90 deg X turn in world.
  EXPECT_TRUE((d->cameras[0].q_world_camera * Eigen::Vector3d::UnitY())
                  .isApprox(Eigen::Vector3d::UnitZ(), 1e-12));
  EXPECT_EQ(d->skipped_unknown, 1);
}

TEST(ModelDefinitions, Parses30And42RigidBodies) {
  // 3.0: no byte counts, no marker names.
  Bytes p30;
  Put(&p30, {0x05, 0x00, 0x33, 0x00});  // NAT_MODELDEF, 51 bytes
  Put(&p30, {0x01, 0x00, 0x00, 0x00});  // 1 dataset
  Put(&p30, {0x01, 0x00, 0x00, 0x00});  // type rigid body
  PutText(&p30, "rb");
  Put(&p30, {0x02, 0x00, 0x00, 0x00});  // id 2
  Put(&p30, {0x01, 0x00, 0x00, 0x00});  // parent 1
  Put(&p30, {0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
             0x00});                    // offset (1, 0, 0)
  Put(&p30, {0x01, 0x00, 0x00, 0x00});  // 1 marker
  Put(&p30, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
             0x3F});                    // (0, 0, 0.5)
  Put(&p30, {0x03, 0x00, 0x00, 0x00});  // label 3
  ASSERT_EQ(p30.size(), 4u + 51u);
  absl::StatusOr<ModelDefinitions> d =
      DecodeModelDefinitions(p30, Options(3, 0));
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_EQ(d->rigid_bodies.size(), 1u);
  EXPECT_EQ(d->rigid_bodies[0].parent_id, 1);
  EXPECT_TRUE(
      d->rigid_bodies[0].offset_parent.isApprox(Eigen::Vector3d(1, 0, 0)));
  EXPECT_EQ(d->rigid_bodies[0].markers[0].active_label, 3);
  EXPECT_TRUE(d->rigid_bodies[0].markers[0].name.empty());
  // The same bytes read as 4.0 expect marker names and run out.
  EXPECT_FALSE(DecodeModelDefinitions(p30, Options(4, 0)).ok());

  // 4.2: byte count, orientation after the offset, names.
  Bytes p42;
  Put(&p42, {0x05, 0x00, 0x37, 0x00});                          // 55 bytes
  Put(&p42, {0x01, 0x00, 0x00, 0x00});                          // 1 dataset
  Put(&p42, {0x01, 0x00, 0x00, 0x00, 0x2B, 0x00, 0x00, 0x00});  // RB, 43
  PutText(&p42, "rb");
  Put(&p42, {0x02, 0x00, 0x00, 0x00});  // id 2
  Put(&p42, {0xFF, 0xFF, 0xFF, 0xFF});  // parent -1
  Put(&p42, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
             0x00});  // offset 0
  Put(&p42, {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xF3, 0x04, 0x35,
             0x3F, 0xF3, 0x04, 0x35, 0x3F});  // 90 deg Z
  Put(&p42, {0x00, 0x00, 0x00, 0x00});        // 0 markers
  ASSERT_EQ(p42.size(), 4u + 55u);
  d = DecodeModelDefinitions(p42, Options(4, 2));
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_NEAR(d->rigid_bodies[0].q_parent_body.z(), std::sqrt(0.5), 1e-7);
  EXPECT_FALSE(DecodeModelDefinitions(p42, Options(4, 1)).ok());
}

TEST(ModelDefinitions, RejectsUnknownTypeBefore41AndBadSizes) {
  Bytes p;
  Put(&p, {0x05, 0x00, 0x0C, 0x00});
  Put(&p, {0x01, 0x00, 0x00, 0x00});  // 1 dataset
  Put(&p, {0x2A, 0x00, 0x00, 0x00});  // type 42
  Put(&p, {0x00, 0x00, 0x00, 0x00});
  EXPECT_THAT(DecodeModelDefinitions(p, Options(3, 1)).status().message(),
              HasSubstr("cannot be skipped"));

  Bytes q = ModelDefs41();
  // Marker set size (datagram offset 12) 13 -> 14.
  ASSERT_EQ(q[12], 0x0D);
  q[12] = 0x0E;
  absl::StatusOr<ModelDefinitions> d = DecodeModelDefinitions(q, Options(4, 1));
  ASSERT_FALSE(d.ok());
  EXPECT_THAT(d.status().message(), HasSubstr("dataset 0"));

  const Bytes full = ModelDefs41();
  for (size_t n = 0; n < full.size() - 4; ++n) {
    EXPECT_FALSE(DecodeModelDefinitions(Truncated(full, n), Options(4, 1)).ok())
        << n;
  }
}

// ---- encoder round trips (extra; the parser tests above stand alone) -------

Eigen::Quaterniond RandomUnit(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized();
}

TEST(RoundTrip, EncoderMatchesHandWrittenBytes) {
  // Parse the hand-written 4.1 frame, encode it again: same bytes.
  absl::StatusOr<FrameOfData> f = DecodeFrameOfData(Frame41(), Options(4, 1));
  ASSERT_TRUE(f.ok());
  // The untracked body came back as identity; restore the wire's zeros by
  // comparing everything but its 16 quaternion bytes.
  absl::StatusOr<std::vector<uint8_t>> again =
      EncodeFrameOfData(*f, Options(4, 1));
  ASSERT_TRUE(again.ok()) << again.status();
  Bytes want = Frame41();
  ASSERT_EQ(again->size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    if (i >= 67 && i < 83) continue;  // rigid body 3's quaternion
    EXPECT_EQ((*again)[i], want[i]) << "byte " << i;
  }
  absl::StatusOr<std::vector<uint8_t>> info = [] {
    absl::StatusOr<ServerInfo> s = DecodeServerInfo(ServerInfoPacket());
    return EncodeServerInfo(*s);
  }();
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(*info, ServerInfoPacket());
}

TEST(RoundTrip, RandomFramesAllVersionsAndAxes) {
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> u(-3, 3);
  const NatNetVersion versions[] = {
      {3, 0, 0, 0}, {3, 1, 0, 0}, {4, 0, 0, 0}, {4, 1, 0, 0}, {4, 2, 0, 0}};
  for (const NatNetVersion& v : versions) {
    for (UpAxis up : {UpAxis::kYUp, UpAxis::kZUp}) {
      CodecOptions o;
      o.version = v;
      o.up_axis = up;
      FrameOfData in;
      in.frame_number = rng() % 100000;
      for (int i = 0; i < 3; ++i) {
        RigidBody rb;
        rb.id = i + 1;
        rb.p_world = Eigen::Vector3d(u(rng), u(rng), u(rng));
        rb.q_world_body = RandomUnit(rng);
        rb.mean_marker_error = 1e-4 * (i + 1);
        rb.tracking_valid = true;
        rb.params = 1;
        in.rigid_bodies.push_back(rb);
      }
      MarkerSet ms{"set", {Eigen::Vector3d(u(rng), u(rng), u(rng))}};
      in.marker_sets.push_back(ms);
      in.other_markers_world.push_back(Eigen::Vector3d(u(rng), 0, 1));
      Skeleton sk;
      sk.id = 4;
      sk.bones.push_back(in.rigid_bodies[0]);
      in.skeletons.push_back(sk);
      LabeledMarker lm;
      lm.id = (3 << 16) | 9;
      lm.p_world = Eigen::Vector3d(u(rng), u(rng), u(rng));
      lm.size = 0.014;
      lm.params = 0x2A;
      lm.residual = 2e-4;
      in.labeled_markers.push_back(lm);
      in.force_plates.push_back(AnalogDevice{1, {{1.5f, 2.5f}, {}}});
      in.devices.push_back(AnalogDevice{2, {{-3.0f}}});
      if (v.AtLeast(4, 1)) {
        in.assets.push_back(Asset{8, {in.rigid_bodies[1]}, {lm}});
        in.precision_timestamp_secs = 17;
        in.precision_timestamp_frac_secs = 18;
      }
      in.timecode = 1;
      in.timecode_sub = 2;
      in.timestamp = 123.456;
      in.camera_mid_exposure_ticks = 1ull << 40;
      in.camera_data_received_ticks = (1ull << 40) + 5;
      in.transmit_ticks = (1ull << 40) + 9;
      in.params = 0x02;
      absl::StatusOr<std::vector<uint8_t>> bytes = EncodeFrameOfData(in, o);
      ASSERT_TRUE(bytes.ok()) << bytes.status();
      absl::StatusOr<FrameOfData> out = DecodeFrameOfData(*bytes, o);
      ASSERT_TRUE(out.ok()) << out.status();
      ASSERT_EQ(out->rigid_bodies.size(), 3u);
      for (int i = 0; i < 3; ++i) {
        // float32 on the wire: ~1e-7 relative.
        EXPECT_LT(
            (out->rigid_bodies[i].p_world - in.rigid_bodies[i].p_world).norm(),
            1e-6);
        EXPECT_LT(out->rigid_bodies[i].q_world_body.angularDistance(
                      in.rigid_bodies[i].q_world_body),
                  1e-6);
      }
      EXPECT_EQ(out->skeletons[0].bones[0].id, 1);
      EXPECT_EQ(out->labeled_markers[0].marker_id(), 9);
      EXPECT_NEAR(out->labeled_markers[0].residual, 2e-4, 1e-9);
      EXPECT_EQ(out->force_plates[0].channels[0][1], 2.5f);
      EXPECT_EQ(out->assets.size(), in.assets.size());
      EXPECT_EQ(out->precision_timestamp_frac_secs,
                in.precision_timestamp_frac_secs);
      EXPECT_EQ(out->transmit_ticks, in.transmit_ticks);
      EXPECT_DOUBLE_EQ(out->timestamp, 123.456);
      EXPECT_TRUE(out->models_changed());
    }
  }
}

TEST(RoundTrip, ModelDefinitionsAllTypes) {
  for (const NatNetVersion& v :
       {NatNetVersion{3, 1, 0, 0}, NatNetVersion{4, 1, 0, 0},
        NatNetVersion{4, 2, 0, 0}}) {
    CodecOptions o;
    o.version = v;
    ModelDefinitions in;
    in.marker_sets.push_back({"all", {"a", "b", "c"}});
    RigidBodyDescription rb;
    rb.name = "ee_body";
    rb.id = 3;
    rb.parent_id = -1;
    rb.offset_parent = Eigen::Vector3d(0.1, 0.2, 0.3);
    if (v.AtLeast(4, 2)) {
      rb.q_parent_body = Eigen::Quaterniond(0.5, 0.5, 0.5, 0.5);
    }
    rb.markers = {{Eigen::Vector3d(0.05, 0, 0), 1, v.major >= 4 ? "m1" : ""},
                  {Eigen::Vector3d(0, 0.05, 0), 2, v.major >= 4 ? "m2" : ""}};
    in.rigid_bodies.push_back(rb);
    in.skeletons.push_back({"skel", 5, {rb, rb}});
    ForcePlateDescription fp;
    fp.id = 1;
    fp.serial = "FP-1";
    fp.width = 0.4f;
    fp.calibration_matrix[13] = 2.0f;
    fp.channel_names = {"Fx", "Fy"};
    in.force_plates.push_back(fp);
    in.devices.push_back({2, "daq", "SN2", 1, 2, {"ai0"}});
    in.cameras.push_back(
        {"cam", Eigen::Vector3d(1, 2, 3), Eigen::Quaterniond(0, 1, 0, 0)});
    if (v.AtLeast(4, 1)) {
      in.assets.push_back({"asset",
                           1,
                           9,
                           {rb},
                           {{"mk", 4, Eigen::Vector3d(1, 1, 1), 0.01, 3}}});
    }
    absl::StatusOr<std::vector<uint8_t>> bytes = EncodeModelDefinitions(in, o);
    ASSERT_TRUE(bytes.ok()) << bytes.status();
    absl::StatusOr<ModelDefinitions> out = DecodeModelDefinitions(*bytes, o);
    ASSERT_TRUE(out.ok()) << out.status();
    EXPECT_EQ(out->marker_sets[0].marker_names.size(), 3u);
    EXPECT_EQ(out->rigid_bodies[0].name, "ee_body");
    EXPECT_TRUE(
        out->rigid_bodies[0].offset_parent.isApprox(rb.offset_parent, 1e-6));
    EXPECT_EQ(out->rigid_bodies[0].markers[1].name, rb.markers[1].name);
    EXPECT_TRUE(
        out->rigid_bodies[0].q_parent_body.isApprox(rb.q_parent_body, 1e-6));
    EXPECT_EQ(out->skeletons[0].bones.size(), 2u);
    EXPECT_EQ(out->force_plates[0].calibration_matrix[13], 2.0f);
    EXPECT_EQ(out->force_plates[0].channel_names[1], "Fy");
    EXPECT_EQ(out->devices[0].serial, "SN2");
    EXPECT_TRUE(
        out->cameras[0].p_world.isApprox(Eigen::Vector3d(1, 2, 3), 1e-6));
    EXPECT_LT(out->cameras[0].q_world_camera.angularDistance(
                  in.cameras[0].q_world_camera),
              1e-6);
    EXPECT_EQ(out->assets.size(), in.assets.size());
    EXPECT_EQ(out->skipped_unknown, 0);
  }
}

TEST(RoundTrip, ConnectAndLimits) {
  ConnectRequest req;
  req.sender = SenderInfo{"visforce", {0, 1, 0, 0}, {4, 1, 0, 0}};
  req.options = ConnectionOptions{false, {4, 1, 0, 0}};
  absl::StatusOr<std::vector<uint8_t>> bytes = EncodeConnect(req);
  ASSERT_TRUE(bytes.ok());
  EXPECT_EQ(bytes->size(), 4u + 269u);
  absl::StatusOr<ConnectRequest> back = DecodeConnect(*bytes);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->options->bitstream_version, (NatNetVersion{4, 1, 0, 0}));
  EXPECT_EQ(EncodeEmpty(MessageId::kKeepAlive),
            (std::vector<uint8_t>{0x0A, 0x00, 0x00, 0x00}));

  FrameOfData big;
  big.other_markers_world.resize(6000);  // 72 kB > 65535
  EXPECT_THAT(EncodeFrameOfData(big, Options(4, 1)).status().message(),
              HasSubstr("65535"));
  FrameOfData assets;
  assets.assets.resize(1);
  EXPECT_FALSE(EncodeFrameOfData(assets, Options(4, 0)).ok());
  FrameOfData nan_frame;
  nan_frame.rigid_bodies.resize(1);
  nan_frame.rigid_bodies[0].p_world.x() = std::nan("");
  EXPECT_THAT(
      std::string(
          EncodeFrameOfData(nan_frame, Options(3, 1)).status().message()),
      HasSubstr("not finite"));
  nan_frame.rigid_bodies[0].p_world.x() = 1e40;  // beyond float32
  EXPECT_FALSE(EncodeFrameOfData(nan_frame, Options(3, 1)).ok());
  ServerInfo long_name;
  long_name.sender.app_name = std::string(300, 'x');
  EXPECT_FALSE(EncodeServerInfo(long_name).ok());
}

}  // namespace
}  // namespace visforce::drivers::natnet
