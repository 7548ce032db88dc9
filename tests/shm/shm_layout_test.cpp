// Pins the segment layout of ABI version 2: any change here must bump MT_SHM_ABI_VERSION.
#include "meshtalk/shm_layout.h"

#include <gtest/gtest.h>

#include <cstddef>

#include "meshtalk/client.h"

extern "C" size_t mt_test_c_layout(int which);

namespace {

TEST(ShmLayout, HeaderFieldsSitAtTheirAbiOffsets) {
  EXPECT_EQ(MT_SHM_ABI_VERSION, 2u);
  EXPECT_EQ(MT_SHM_MIN_READ_ABI_VERSION, 1u);
  EXPECT_EQ(sizeof(mt_shm_header), 256u);
  EXPECT_EQ(offsetof(mt_shm_header, magic), 0u);
  EXPECT_EQ(offsetof(mt_shm_header, abi_version), 8u);
  EXPECT_EQ(offsetof(mt_shm_header, header_size), 12u);
  EXPECT_EQ(offsetof(mt_shm_header, slot_size), 16u);
  EXPECT_EQ(offsetof(mt_shm_header, slot_count), 20u);
  EXPECT_EQ(offsetof(mt_shm_header, segment_size), 24u);
  EXPECT_EQ(offsetof(mt_shm_header, vertex_count), 32u);
  EXPECT_EQ(offsetof(mt_shm_header, triangle_count), 36u);
  EXPECT_EQ(offsetof(mt_shm_header, fps_num), 40u);
  EXPECT_EQ(offsetof(mt_shm_header, fps_den), 44u);
  EXPECT_EQ(offsetof(mt_shm_header, topology_offset), 48u);
  EXPECT_EQ(offsetof(mt_shm_header, slots_offset), 56u);
  EXPECT_EQ(offsetof(mt_shm_header, writer_generation), 64u);
  EXPECT_EQ(offsetof(mt_shm_header, writer_pid), 72u);
  EXPECT_EQ(offsetof(mt_shm_header, state), 76u);
  EXPECT_EQ(offsetof(mt_shm_header, latest_frame), 80u);
  EXPECT_EQ(offsetof(mt_shm_header, futex_seq), 88u);
  EXPECT_EQ(offsetof(mt_shm_header, frames_published), 96u);
  EXPECT_EQ(offsetof(mt_shm_header, frames_dropped), 104u);
  EXPECT_EQ(offsetof(mt_shm_header, audio_overruns), 112u);
  EXPECT_EQ(offsetof(mt_shm_header, latency_p50_us), 120u);
  EXPECT_EQ(offsetof(mt_shm_header, latency_p99_us), 124u);
  EXPECT_EQ(offsetof(mt_shm_header, weight_count), 128u);  // ABI 2; reserved (zero) in ABI 1
  EXPECT_EQ(offsetof(mt_shm_header, weight_names_size), 132u);
  EXPECT_EQ(offsetof(mt_shm_header, weight_names_offset), 136u);
  EXPECT_EQ(offsetof(mt_shm_header, reserved), 144u);
}

TEST(ShmLayout, SlotHeaderIsOneCacheLine) {
  EXPECT_EQ(sizeof(mt_shm_slot), 64u);
  EXPECT_EQ(offsetof(mt_shm_slot, seq), 0u);
  EXPECT_EQ(offsetof(mt_shm_slot, frame_number), 8u);
  EXPECT_EQ(offsetof(mt_shm_slot, capture_ns), 16u);
  EXPECT_EQ(offsetof(mt_shm_slot, publish_ns), 24u);
  EXPECT_EQ(offsetof(mt_shm_slot, flags), 32u);
}

TEST(ShmLayout, ConstantsAreFixed) {
  EXPECT_EQ(MT_SHM_MAGIC, 0x4D48534B4C41544DULL);  // "MTALKSHM"
  EXPECT_EQ(MT_SHM_STATE_INITIALISING, 0u);
  EXPECT_EQ(MT_SHM_STATE_LIVE, 1u);
  EXPECT_EQ(MT_SHM_STATE_CLOSED, 2u);
  EXPECT_EQ(MT_SHM_FLAG_SPEECH, 1u);
  EXPECT_EQ(MT_SHM_FLAG_SILENCE, 2u);
  EXPECT_EQ(MT_SHM_FLAG_MUTED, 4u);
  EXPECT_EQ(MT_SHM_FLAG_DEGRADED, 8u);
}

TEST(ShmLayout, SlotSizeIsPaddedTo64Bytes) {
  EXPECT_EQ(mt_shm_slot_size_for(1, 0), 128u);        // 64 + 12 → 128
  EXPECT_EQ(mt_shm_slot_size_for(6706, 0), 80576u);   // 64 + 80472 → 80536 → 80576
  EXPECT_EQ(mt_shm_slot_size_for(6706, 52), 80768u);  // 64 + 80472 + 208 → 80744 → 80768
  EXPECT_EQ(mt_shm_slot_size_for(6706, 52) % 64, 0u);
}

TEST(ShmLayout, CAndCppAgree) {
  EXPECT_EQ(mt_test_c_layout(0), sizeof(mt_shm_header));
  EXPECT_EQ(mt_test_c_layout(1), offsetof(mt_shm_header, latest_frame));
  EXPECT_EQ(mt_test_c_layout(2), offsetof(mt_shm_header, futex_seq));
  EXPECT_EQ(mt_test_c_layout(3), offsetof(mt_shm_header, reserved));
  EXPECT_EQ(mt_test_c_layout(4), sizeof(mt_shm_slot));
  EXPECT_EQ(mt_test_c_layout(5), sizeof(mt_frame_info));
}

TEST(ShmLayout, NameRules) {
  EXPECT_EQ(mt_shm_name_problem("/meshtalk"), nullptr);
  EXPECT_NE(mt_shm_name_problem(nullptr), nullptr);
  EXPECT_NE(mt_shm_name_problem("meshtalk"), nullptr);
  EXPECT_NE(mt_shm_name_problem("/"), nullptr);
  EXPECT_NE(mt_shm_name_problem("/a/b"), nullptr);
  EXPECT_NE(mt_shm_name_problem("/.."), nullptr);
  EXPECT_NE(mt_shm_name_problem(("/" + std::string(251, 'x')).c_str()), nullptr);
  EXPECT_EQ(mt_shm_name_problem(("/" + std::string(250, 'x')).c_str()), nullptr);
}

}  // namespace
