// Live Link Face packets (mt/outputs/livelink.h) and the non-blocking UDP destination.
#include <gtest/gtest.h>

#include <cstring>
#include <optional>

#include "../support/livelink_parser.h"
#include "../support/udp_receiver.h"
#include "mt/inference/arkit.h"
#include "mt/outputs/livelink.h"
#include "mt/outputs/udp.h"

namespace mt::outputs {
namespace {

using mt::testing::parse_livelink;
using mt::testing::UdpReceiver;

std::vector<std::string> arkit_names() {
  return {inference::kArkitShapeNames.begin(), inference::kArkitShapeNames.end()};
}

TEST(LiveLinkPacket, ReadsBackFieldByFieldWithTheParserOfTheDescription) {
  LiveLinkFrame f;
  f.device_id = "meshtalkd@test";
  f.subject = "meshtalk";
  f.frame = 1234567;
  f.subframe = 0.25f;
  f.fps_num = 30;
  for (std::size_t i = 0; i < kLiveLinkValues; ++i) f.values[i] = static_cast<float>(i) / 100.0f;
  std::vector<uint8_t> packet = {1, 2, 3};  // cleared first
  encode_livelink(f, packet);

  EXPECT_EQ(packet.size(), 1 + 4 + 14 + 4 + 8 + 16 + 1 + 61 * 4);
  const auto p = parse_livelink(packet);
  ASSERT_TRUE(p.has_value());
  EXPECT_EQ(p->version, 6);
  EXPECT_EQ(p->device_id, "meshtalkd@test");
  EXPECT_EQ(p->subject, "meshtalk");
  EXPECT_EQ(p->frame, 1234567);
  EXPECT_EQ(p->subframe, 0.25f);
  EXPECT_EQ(p->fps_num, 30);
  EXPECT_EQ(p->fps_den, 1);
  ASSERT_EQ(p->values.size(), 61u);
  for (std::size_t i = 0; i < 61; ++i) EXPECT_EQ(p->values[i], f.values[i]) << i;
  // Big-endian on the wire: jawOpen (index 17) = 0.17f starts at its most significant byte.
  const std::size_t jaw = 1 + 4 + 14 + 4 + 8 + 16 + 1 + 17 * 4;
  uint32_t bits = 0;
  const float v = 0.17f;
  std::memcpy(&bits, &v, 4);
  EXPECT_EQ(packet[jaw], bits >> 24);
}

TEST(LiveLinkPacket, StartsWithTheBytesPyLiveLinkFaceSends) {
  // PyLiveLinkFace: a little-endian uint32 6, then "$" and a 36-character UUID, then the
  // big-endian name length: the same bytes as version 6 and a big-endian length 36.
  LiveLinkFrame f;
  f.device_id = "0f1e2d3c-4b5a-6978-8796-a5b4c3d2e1f0";
  f.subject = "Python_LiveLinkFace";
  std::vector<uint8_t> packet = {1, 2, 3};  // cleared first
  encode_livelink(f, packet);
  const uint8_t expected[] = {6, 0, 0, 0, '$', '0', 'f', '1'};
  EXPECT_EQ(std::memcmp(packet.data(), expected, sizeof expected), 0);
  EXPECT_EQ(packet[41], 0);  // the name length, big-endian, after 4 + 37 bytes
  EXPECT_EQ(packet[44], 19);
}

TEST(LiveLinkSender, SendsTheArkitWeightsInTheirPlacesToTheReceiver) {
  UdpReceiver rx;
  auto dest = UdpDestination::open("127.0.0.1", rx.port(), "output.livelink");
  ASSERT_TRUE(dest.ok()) << dest.error().message();
  // The weights as a segment would give them: ARKit's 52 in their order but for two swapped,
  // and one name Live Link does not know.
  std::vector<std::string> names = arkit_names();
  std::swap(names[0], names[17]);  // jawOpen first, eyeBlinkLeft at 17
  names.push_back("viseme_aa");
  auto sender = LiveLinkSender::create(std::move(*dest), "meshtalk", 30, names);
  ASSERT_TRUE(sender.ok()) << sender.error().message();
  std::vector<float> w(names.size(), 0.0f);
  w[0] = 0.6f;   // jawOpen
  w[17] = 0.9f;  // eyeBlinkLeft
  w[51] = 0.3f;  // tongueOut
  w[52] = 0.5f;  // viseme_aa: not sent
  ASSERT_TRUE((*sender)->send(42, w));

  const auto got = rx.receive();
  ASSERT_TRUE(got.has_value());
  const auto p = parse_livelink(*got);
  ASSERT_TRUE(p.has_value());
  EXPECT_EQ(p->subject, "meshtalk");
  EXPECT_EQ(p->frame, 42);
  EXPECT_EQ(p->fps_num, 30);
  EXPECT_NE(p->device_id.find("meshtalkd@"), std::string::npos);
  ASSERT_EQ(p->values.size(), 61u);
  EXPECT_EQ(p->values[17], 0.6f);  // jawOpen's place
  EXPECT_EQ(p->values[0], 0.9f);   // eyeBlinkLeft's
  EXPECT_EQ(p->values[51], 0.3f);
  for (std::size_t i = 52; i < 61; ++i) EXPECT_EQ(p->values[i], 0.0f) << "head and eye rotations";
  EXPECT_EQ((*sender)->destination().sent(), 1u);
}

TEST(LiveLinkSender, FramesWithoutArkitWeightsAreRefused) {
  auto dest = UdpDestination::open("127.0.0.1", 11111, "output.livelink");
  ASSERT_TRUE(dest.ok());
  auto sender = LiveLinkSender::create(std::move(*dest), "meshtalk", 30, {});
  ASSERT_FALSE(sender.ok());
  EXPECT_NE(sender.error().message().find("no ARKit blendshape weights"), std::string::npos);
}

TEST(UdpDestination, AClosedPortCountsDropsAndNeverWaits) {
  int port = 0;
  {
    UdpReceiver gone;  // a port that was free a moment ago, closed now
    port = gone.port();
  }
  auto dest = UdpDestination::open("127.0.0.1", port, "output.livelink");
  ASSERT_TRUE(dest.ok());
  const std::vector<uint8_t> datagram(300, 7);
  for (int i = 0; i < 20; ++i) (void)dest->send(datagram);
  // The first datagrams leave; the ICMP "port unreachable" they cause fails later sends.
  EXPECT_GT(dest->dropped(), 0u);
  EXPECT_EQ(dest->sent() + dest->dropped(), 20u);
}

TEST(UdpDestination, AnAddressNobodyHasCountsEveryDatagramAndNeverWaits) {
  // TEST-NET-1 (RFC 5737): without a route the kernel refuses at once (ENETUNREACH); with one
  // the datagrams leave and are lost on the way. Either way each send returns at once.
  auto dest = UdpDestination::open("192.0.2.1", 9000, "output.osc");
  ASSERT_TRUE(dest.ok()) << dest.error().message();
  const std::vector<uint8_t> datagram(300, 7);
  for (int i = 0; i < 200; ++i) (void)dest->send(datagram);
  EXPECT_EQ(dest->sent() + dest->dropped(), 200u);
}

TEST(UdpDestination, BadPortsAndAddressesAreRefusedNamingThem) {
  auto port = UdpDestination::open("127.0.0.1", 70000, "output.livelink");
  ASSERT_FALSE(port.ok());
  EXPECT_NE(port.error().message().find("port 70000"), std::string::npos);
  auto host = UdpDestination::open("no-such-host.invalid", 11111, "output.livelink");
  ASSERT_FALSE(host.ok());
  EXPECT_NE(host.error().message().find("'no-such-host.invalid' does not resolve"),
            std::string::npos);
  auto v6 = UdpDestination::open("::1", 9, "output.livelink");
  if (v6.ok()) {
    EXPECT_EQ(v6->description(), "[::1]:9");
  }
}

}  // namespace
}  // namespace mt::outputs
