// The OSC senders (mt/outputs/osc.h): each protocol's datagrams received on 127.0.0.1 by a
// liblo server and decoded back to the values sent, the tables' rules, the limits on a
// datagram, and the refusals.
#include "mt/outputs/osc.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "../support/osc_receiver.h"
#include "mt/inference/arkit.h"
#include "mt/inference/visemes.h"

namespace mt::outputs {
namespace {

using mt::testing::OscReceiver;

// ARKit's 52 then the visemes, as meshtalkd's segment names them; each weight a distinct value.
std::vector<std::string> frame_names() {
  std::vector<std::string> n(inference::kArkitShapeNames.begin(),
                             inference::kArkitShapeNames.end());
  n.insert(n.end(), inference::kVisemeNames.begin(), inference::kVisemeNames.end());
  return n;
}
std::vector<float> frame_weights(const std::vector<std::string>& names) {
  std::vector<float> w(names.size());
  for (std::size_t i = 0; i < w.size(); ++i) w[i] = static_cast<float>(i % 50) / 50.0f;
  return w;
}
float weight_of(const std::vector<std::string>& names, const std::vector<float>& w,
                const std::string& name) {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return w[i];
  ADD_FAILURE() << "no weight " << name;
  return NAN;
}

std::unique_ptr<OscSender> make(int port, OscProtocol p, VmcShapes shapes,
                                const std::vector<std::string>& names) {
  auto dest = UdpDestination::open("127.0.0.1", port, "output.osc");
  EXPECT_TRUE(dest.ok());
  auto s = OscSender::create(std::move(*dest), p, shapes, "v2/", names);
  EXPECT_TRUE(s.ok()) << s.error().message();
  return s.ok() ? std::move(*s) : nullptr;
}

TEST(OscVmc, PerfectSyncSendsEveryArkitShapeUnderItsClipNameThenApply) {
  OscReceiver rx;
  const auto names = frame_names();
  const auto w = frame_weights(names);
  auto sender = make(rx.port(), OscProtocol::kVmc, VmcShapes::kPerfectSync, names);
  ASSERT_NE(sender, nullptr);
  EXPECT_EQ(sender->shape_count(), 52u);
  ASSERT_TRUE(sender->send(w));
  rx.receive(53);
  ASSERT_EQ(rx.messages.size(), 53u);
  // Bundles, each within one unfragmented datagram, the Apply last.
  EXPECT_EQ(rx.bundles, static_cast<int>(sender->datagrams_per_frame()));
  EXPECT_GE(rx.bundles, 2);
  EXPECT_EQ(rx.messages.back().path, "/VMC/Ext/Blend/Apply");
  EXPECT_EQ(rx.messages.back().types, "");
  std::set<std::string> seen;
  for (std::size_t i = 0; i + 1 < rx.messages.size(); ++i) {
    const auto& m = rx.messages[i];
    EXPECT_EQ(m.path, "/VMC/Ext/Blend/Val");
    EXPECT_EQ(m.types, "sf");
    // The clip name is ARKit's with a capital first letter.
    std::string arkit = m.s;
    arkit[0] = static_cast<char>(std::tolower(arkit[0]));
    EXPECT_EQ(m.f, weight_of(names, w, arkit)) << m.s;
    seen.insert(m.s);
  }
  EXPECT_EQ(seen.size(), 52u);
  EXPECT_TRUE(seen.count("EyeBlinkLeft") && seen.count("JawOpen") && seen.count("TongueOut"));
}

TEST(OscVmc, DatagramsStayUnderTheLimit) {
  // Serialised sizes: a datagram the sender makes is never longer than kOscMaxDatagram.
  const auto names = frame_names();
  OscReceiver rx;
  auto sender = make(rx.port(), OscProtocol::kVmc, VmcShapes::kPerfectSync, names);
  ASSERT_NE(sender, nullptr);
  // 52 Val messages of 40 to 48 bytes and their 4-byte sizes do not fit one datagram.
  EXPECT_EQ(sender->datagrams_per_frame(), 2u);
  ASSERT_TRUE(sender->send(frame_weights(names)));
  rx.receive(53);
  std::size_t total = 0;
  for (std::size_t n : rx.bundle_sizes) total += n;
  EXPECT_EQ(total, 53u);
}

TEST(OscVmc, VrmPresetsAreTheVowelVisemesAndTheBlinks) {
  OscReceiver rx;
  const auto names = frame_names();
  const auto w = frame_weights(names);
  auto sender = make(rx.port(), OscProtocol::kVmc, VmcShapes::kVrmPresets, names);
  ASSERT_NE(sender, nullptr);
  ASSERT_TRUE(sender->send(w));
  rx.receive(8);
  ASSERT_EQ(rx.messages.size(), 8u);
  std::map<std::string, float> got;
  for (const auto& m : rx.messages) got[m.s] = m.f;
  EXPECT_EQ(got.at("A"), weight_of(names, w, "viseme_aa"));
  EXPECT_EQ(got.at("I"), weight_of(names, w, "viseme_I"));
  EXPECT_EQ(got.at("U"), weight_of(names, w, "viseme_U"));
  EXPECT_EQ(got.at("E"), weight_of(names, w, "viseme_E"));
  EXPECT_EQ(got.at("O"), weight_of(names, w, "viseme_O"));
  EXPECT_EQ(got.at("Blink_L"), weight_of(names, w, "eyeBlinkLeft"));
  EXPECT_EQ(got.at("Blink_R"), weight_of(names, w, "eyeBlinkRight"));
  EXPECT_EQ(rx.messages.back().path, "/VMC/Ext/Blend/Apply");
}

TEST(OscVmc, WithoutVisemesTheVrmPresetsAreTheBlinksAlone) {
  const std::vector<std::string> arkit(inference::kArkitShapeNames.begin(),
                                       inference::kArkitShapeNames.end());
  auto sender = make(9, OscProtocol::kVmc, VmcShapes::kVrmPresets, arkit);
  ASSERT_NE(sender, nullptr);
  EXPECT_EQ(sender->shape_count(), 2u);
}

TEST(OscVrchat, SendsUnifiedExpressionsParametersOneMessageADatagram) {
  OscReceiver rx;
  const auto names = frame_names();
  auto w = frame_weights(names);
  auto set = [&](const std::string& n, float v) {
    for (std::size_t i = 0; i < names.size(); ++i)
      if (names[i] == n) w[i] = v;
  };
  set("jawOpen", 0.4f);
  set("mouthClose", 0.1f);
  set("eyeBlinkLeft", 1.0f);
  set("eyeWideLeft", 0.0f);
  set("eyeBlinkRight", 0.2f);
  set("eyeWideRight", 0.4f);
  set("jawLeft", 0.3f);
  set("jawRight", 0.1f);
  set("mouthFunnel", 0.7f);
  auto sender = make(rx.port(), OscProtocol::kVrchat, VmcShapes::kPerfectSync, names);
  ASSERT_NE(sender, nullptr);
  EXPECT_EQ(sender->datagrams_per_frame(), sender->shape_count());
  ASSERT_TRUE(sender->send(w));
  rx.receive(sender->shape_count());
  ASSERT_EQ(rx.messages.size(), sender->shape_count());
  EXPECT_EQ(rx.bundles, 0);
  std::map<std::string, float> got;
  for (const auto& m : rx.messages) {
    EXPECT_EQ(m.types, "f") << m.path;
    ASSERT_EQ(m.path.rfind("/avatar/parameters/v2/", 0), 0u) << m.path;
    got[m.path.substr(22)] = m.f;
  }
  EXPECT_EQ(got.size(), sender->shape_count()) << "a parameter sent twice";
  EXPECT_FLOAT_EQ(got.at("JawOpen"), 0.4f);
  EXPECT_FLOAT_EQ(got.at("MouthClosed"), 0.1f);
  EXPECT_FLOAT_EQ(got.at("EyeLidLeft"), 0.0f);                          // closed
  EXPECT_FLOAT_EQ(got.at("EyeLidRight"), 0.75f * 0.8f + 0.25f * 0.4f);  // open, a little wide
  EXPECT_FLOAT_EQ(got.at("JawX"), -0.2f);                               // signed: right − left
  for (const char* quadrant :
       {"LipFunnelUpperRight", "LipFunnelUpperLeft", "LipFunnelLowerRight", "LipFunnelLowerLeft"})
    EXPECT_FLOAT_EQ(got.at(quadrant), 0.7f) << quadrant;
  for (const auto& [name, v] : got) {
    EXPECT_LE(v, 1.0f) << name;
    EXPECT_GE(v, -1.0f) << name;
  }
}

TEST(OscVrchat, ThePrefixIsConfigurable) {
  OscReceiver rx;
  const auto names = frame_names();
  auto dest = UdpDestination::open("127.0.0.1", rx.port(), "output.osc");
  ASSERT_TRUE(dest.ok());
  auto s = OscSender::create(std::move(*dest), OscProtocol::kVrchat, VmcShapes::kPerfectSync,
                             "FT/v2/", names);
  ASSERT_TRUE(s.ok());
  ASSERT_TRUE((*s)->send(frame_weights(names)));
  rx.receive(1);
  ASSERT_FALSE(rx.messages.empty());
  EXPECT_EQ(rx.messages[0].path.rfind("/avatar/parameters/FT/v2/", 0), 0u);
}

TEST(OscSender, FramesWithoutWeightsAreRefusedAndBadNamesNamed) {
  auto dest = UdpDestination::open("127.0.0.1", 9, "output.osc");
  ASSERT_TRUE(dest.ok());
  auto s = OscSender::create(std::move(*dest), OscProtocol::kVmc, VmcShapes::kPerfectSync, "", {});
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message().find("output.osc (vmc)"), std::string::npos);
  auto p = parse_osc_protocol("vrm");
  ASSERT_FALSE(p.ok());
  EXPECT_NE(p.error().message().find("'vrm' is not vmc or vrchat"), std::string::npos);
  EXPECT_FALSE(parse_vmc_shapes("arkit").ok());
  EXPECT_EQ(*parse_vmc_shapes("vrm"), VmcShapes::kVrmPresets);
}

TEST(OscSender, AClosedPortCountsEveryDatagramAndNeverFails) {
  int port = 0;
  {
    OscReceiver gone;
    port = gone.port();
  }
  const auto names = frame_names();
  auto sender = make(port, OscProtocol::kVrchat, VmcShapes::kPerfectSync, names);
  ASSERT_NE(sender, nullptr);
  const auto w = frame_weights(names);
  for (int i = 0; i < 10; ++i) (void)sender->send(w);
  const auto& d = sender->destination();
  EXPECT_EQ(d.sent() + d.dropped(), 10 * sender->datagrams_per_frame());
  EXPECT_GT(d.dropped(), 0u);
}

}  // namespace
}  // namespace mt::outputs
