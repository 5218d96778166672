/* vectors.h - reading the test vectors file (test and bench programs only; uses malloc). */
#ifndef CPMPC_VECTORS_H
#define CPMPC_VECTORS_H
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "cpmpc.h"

/* one vector: the inputs of a tick, the Python solution P, D (interleaved) and its status */
typedef struct {
  cpmpc_adapt_input in;
#ifdef CPMPC_TIMING
  cpmpc_timing_input tin;         /* location_timing: the timing parameters of the tick */
#endif
  double P[2 * CPMPC_M], D[2 * CPMPC_K], status;
#ifdef CPMPC_TIMING
  double r, timing, iterations;   /* the Python touchdown (NaN: not moved), timing result, QPs */
#endif
} cpmpc_vector;

#ifdef CPMPC_TIMING
#define CPMPC_VECTORS_MAGIC "CPMPCT1"
#define CPMPC_VECTORS_HDR 6
#else
#define CPMPC_VECTORS_MAGIC "CPMPCA1"
#define CPMPC_VECTORS_HDR 5
#endif

/* file: "CPMPCA1\0", int32 n, M, NP, NR, K (location_timing: "CPMPCT1\0", the same and NTX),
 * then n records of doubles in the struct's order */
static cpmpc_vector* cpmpc_read_vectors(const char* path, int* n) {
  FILE* f = fopen(path, "rb");
  char magic[8];
  int hdr[6] = {0, 0, 0, 0, 0, 0};
  cpmpc_vector* v;
  if (!f) { fprintf(stderr, "cannot open %s\n", path); return 0; }
  if (fread(magic, 1, 8, f) != 8 || memcmp(magic, CPMPC_VECTORS_MAGIC, 8) != 0 ||
      fread(hdr, sizeof(int), CPMPC_VECTORS_HDR, f) != CPMPC_VECTORS_HDR) {
    fprintf(stderr, "%s: not a test vectors file of an adapting design\n", path);
    fclose(f); return 0;
  }
  if (hdr[1] != CPMPC_M || hdr[2] != CPMPC_NP || hdr[3] != CPMPC_NR || hdr[4] != CPMPC_K
#ifdef CPMPC_TIMING
      || hdr[5] != CPMPC_NTX
#endif
      ) {
    fprintf(stderr, "%s: vectors of another design (M=%d NP=%d NR=%d K=%d)\n", path, hdr[1],
            hdr[2], hdr[3], hdr[4]);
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
