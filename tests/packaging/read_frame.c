/* Reads frames from a running meshtalkd through the installed libmeshtalk-client: built by
 * scripts/package.sh against the installed libmeshtalk-client-dev (once with pkg-config, once
 * with find_package(MeshtalkClient)) and run inside the root the packages were installed in.
 *   read_frame SEGMENT FRAMES
 * Waits for FRAMES new frames (5 s each at most), checks each (finite positions, the weights'
 * names), and prints one JSON line. Exit 0 when every frame was read and sane. */
#include <math.h>
#include <meshtalk/client.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int fail(const char* what, int rc, const mt_client* client) {
  fprintf(stderr, "read_frame: %s: %s (%s)\n", what, mt_client_strerror(rc),
          client != NULL ? mt_client_last_error(client) : "");
  return 1;
}

int main(int argc, char** argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: read_frame SEGMENT FRAMES\n");
    return 2;
  }
  const long frames = strtol(argv[2], NULL, 10);
  char err[256];
  mt_client* client = NULL;
  int rc = mt_client_open(argv[1], &client, err, sizeof err);
  if (rc != MT_CLIENT_OK) {
    fprintf(stderr, "read_frame: open %s: %s\n", argv[1], err);
    return 1;
  }
  const uint32_t vertices = mt_client_vertex_count(client);
  const uint32_t weights = mt_client_weight_count(client);
  float* positions = malloc(sizeof(float) * 3 * vertices);
  float* values = malloc(sizeof(float) * (weights > 0 ? weights : 1));
  if (positions == NULL || values == NULL) return fail("malloc", MT_CLIENT_E_NOMEM, client);
  int jaw = -1;
  for (uint32_t i = 0; i < weights; ++i)
    if (strcmp(mt_client_weight_name(client, i), "jawOpen") == 0) jaw = (int)i;

  uint64_t last = MT_CLIENT_ANY_FRAME;
  uint64_t first = 0;
  float jaw_max = 0.0f;
  for (long n = 0; n < frames; ++n) {
    mt_frame_info info;
    rc = mt_client_wait_frame(client, last, 5000, positions, 3 * (size_t)vertices, values, weights,
                              &info);
    if (rc != MT_CLIENT_OK) return fail("wait for a frame", rc, client);
    if (n == 0) first = info.frame_number;
    last = info.frame_number;
    for (size_t i = 0; i < 3 * (size_t)vertices; ++i)
      if (!isfinite(positions[i])) return fail("a position is not finite", MT_CLIENT_E_IO, client);
    if (jaw >= 0 && values[jaw] > jaw_max) jaw_max = values[jaw];
  }
  uint32_t num = 0, den = 0;
  mt_client_fps(client, &num, &den);
  printf(
      "{\"segment\": \"%s\", \"vertices\": %u, \"triangles\": %u, \"weights\": %u, "
      "\"fps\": %.2f, \"writer_pid\": %d, \"first_frame\": %llu, \"last_frame\": %llu, "
      "\"jaw_open_max\": %.3f}\n",
      mt_client_name(client), vertices, mt_client_triangle_count(client), weights,
      den != 0 ? (double)num / den : 0.0, (int)mt_client_writer_pid(client),
      (unsigned long long)first, (unsigned long long)last, (double)jaw_max);
  free(positions);
  free(values);
  mt_client_close(client);
  return jaw >= 0 ? 0 : fail("no jawOpen weight in the segment", MT_CLIENT_E_INVALID, NULL);
}
