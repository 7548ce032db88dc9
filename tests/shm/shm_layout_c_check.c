/* The layout as a C compiler sees it, for shm_layout_test: proves that the header compiles as
 * C11 and that C and C++ agree on every size and offset. */
#include <stddef.h>

#include "meshtalk/client.h"
#include "meshtalk/shm_layout.h"

size_t mt_test_c_layout(int which);
size_t mt_test_c_layout(int which) {
  switch (which) {
    case 0:
      return sizeof(mt_shm_header);
    case 1:
      return offsetof(mt_shm_header, latest_frame);
    case 2:
      return offsetof(mt_shm_header, futex_seq);
    case 3:
      return offsetof(mt_shm_header, reserved);
    case 4:
      return sizeof(mt_shm_slot);
    case 5:
      return sizeof(mt_frame_info);
    default:
      return 0;
  }
}
