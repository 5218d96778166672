/* vectors.h - reading the test vectors file (test and bench programs only; uses malloc). */
#ifndef CPMPC_VECTORS_H
#define CPMPC_VECTORS_H
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "cpmpc.h"

/* one vector: inputs, the Python solution P (interleaved) and its status */
typedef struct {
  double xi[2], p_prev[2], xi_ref[2 * CPMPC_NP], con_a[2 * CPMPC_NR], con_lb[CPMPC_NR],
      con_ub[CPMPC_NR], P[2 * CPMPC_M], status;
} cpmpc_vector;

/* file: "CPMPCV1\0", int32 n, M, NP, NR, then n records of doubles in the struct's order */
static cpmpc_vector* cpmpc_read_vectors(const char* path, int* n) {
  FILE* f = fopen(path, "rb");
  char magic[8];
  int hdr[4];
  cpmpc_vector* v;
  if (!f) { fprintf(stderr, "cannot open %s\n", path); return 0; }
  if (fread(magic, 1, 8, f) != 8 || memcmp(magic, "CPMPCV1", 8) != 0 ||
      fread(hdr, sizeof(int), 4, f) != 4) {
    fprintf(stderr, "%s: not a test vectors file\n", path); fclose(f); return 0;
  }
  if (hdr[1] != CPMPC_M || hdr[2] != CPMPC_NP || hdr[3] != CPMPC_NR) {
    fprintf(stderr, "%s: vectors of another design (M=%d NP=%d NR=%d)\n", path, hdr[1], hdr[2],
            hdr[3]);
    fclose(f); return 0;
  }
  *n = hdr[0];
  v = (cpmpc_vector*)malloc(sizeof(cpmpc_vector) * (size_t)(*n > 0 ? *n : 1));
  if (!v || fread(v, sizeof(cpmpc_vector), (size_t)*n, f) != (size_t)*n) {
    fprintf(stderr, "%s: truncated\n", path); fclose(f); free(v); return 0;
  }
  fclose(f);
  return v;
}
#endif
