/* A C user of the installed H-NMPC solver: one RTI step from hover on the
 * static instance, and the same on an instance in the consumer's memory. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "h_nmpc_solver.h"

int main(void) {
  double x[H_NMPC_NX] = {0, 0, 0, 0, 0, 0}, u[H_NMPC_NU], v[H_NMPC_NU];
  if (h_nmpc_init() != NMPC_SUCCESS || h_nmpc_preparation() != NMPC_SUCCESS) return 1;
  if (h_nmpc_feedback(x, u) != NMPC_SUCCESS) return 2;
  for (int i = 0; i < H_NMPC_NU; ++i) {
    if (!isfinite(u[i])) return 3;
  }
  const size_t align = h_nmpc_alignof(), size = (h_nmpc_sizeof() + align - 1) / align * align;
  void* mem = aligned_alloc(align, size);
  h_nmpc_solver* s = h_nmpc_create(mem, size);
  if (s == NULL) return 4;
  if (h_nmpc_solver_preparation(s) != NMPC_SUCCESS || h_nmpc_solver_feedback(s, x, v) != NMPC_SUCCESS) return 5;
  if (memcmp(u, v, sizeof u) != 0) return 6;
  h_nmpc_destroy(s);
  free(mem);
  printf("u0 = %g %g %g %g\n", u[0], u[1], u[2], u[3]);
  return 0;
}
