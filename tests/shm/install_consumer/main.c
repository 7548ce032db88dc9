/* Compiles against the installed <meshtalk/client.h> as strict C11 and links the installed
 * libmeshtalk-client. Exits 0 when the library answers as documented. */
#include <meshtalk/client.h>
#include <stdio.h>
#include <string.h>

int main(void) {
  char err[256];
  mt_client* client = NULL;
  int rc = mt_client_open("/meshtalk-install-test-absent", &client, err, sizeof err);
  if (rc != MT_CLIENT_E_NOENT || client != NULL || strstr(err, "no segment") == NULL) {
    fprintf(stderr, "unexpected: %d (%s) %s\n", rc, mt_client_strerror(rc), err);
    return 1;
  }
  printf("ABI %u: %s\n", MT_SHM_ABI_VERSION, err);
  mt_client_close(client);
  return 0;
}
