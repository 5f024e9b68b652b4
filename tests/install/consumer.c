/* A C user of the installed H-NMPC solver: one RTI step from hover. */
#include <math.h>
#include <stdio.h>

#include "h_nmpc_solver.h"

int main(void) {
  double x[H_NMPC_NX] = {0, 0, 0, 0, 0, 0}, u[H_NMPC_NU];
  if (h_nmpc_init() != NMPC_SUCCESS || h_nmpc_preparation() != NMPC_SUCCESS) return 1;
  if (h_nmpc_feedback(x, u) != NMPC_SUCCESS) return 2;
  for (int i = 0; i < H_NMPC_NU; ++i) {
    if (!isfinite(u[i])) return 3;
  }
  printf("u0 = %g %g %g %g\n", u[0], u[1], u[2], u[3]);
  return 0;
}
