/* cpmpc_arena.h - DAQP without the heap (included by cpmpc.c and cpmpc_adapt.c, daqp only)
 *
 * CasADi's generated DAQP call runs setup_daqp / free_daqp_* on every solve, which malloc and
 * free the DAQP workspace. cpmpc_daqp.c compiles DAQP's sources with malloc/calloc/realloc/
 * free defined (preprocessor) to the functions below: a bump allocator on an arena of
 * CPMPC_DAQP_ARENA bytes. The arena is part of a controller's context (cpmpc_ctx): the
 * including step points arena_now at the arena of the context of the call in progress
 * (arena_top, arena_high, arena_overflow, arena_base below are that arena's) and rewinds it
 * (arena_top = arena_base) before each QP set-up. arena_high is the high-water mark, arena_overflow set when a request
 * did not fit. */
#ifndef CPMPC_ARENA_H
#define CPMPC_ARENA_H
#include <stddef.h>
#include <string.h>
typedef struct {
  union { double d; long long l; void* p; unsigned char b[CPMPC_DAQP_ARENA]; } mem;
  size_t top, high;     /* first free byte; most ever used [bytes] */
  size_t base;          /* below it: the persistent workspaces (the includer's ARENA_KEEP) */
  int overflow;         /* 1 once a request did not fit */
} cpmpc_arena;
static cpmpc_arena* arena_now = 0;  /* the arena of the context of the call in progress */
#define arena_top (arena_now->top)
#define arena_high (arena_now->high)
#define arena_overflow (arena_now->overflow)
#define arena_base (arena_now->base)
void* cpmpc_daqp_malloc(size_t n) {
  size_t a = (arena_top + 15) & ~(size_t)15;
  if (a + n > sizeof arena_now->mem.b) { arena_overflow = 1; return 0; }
  arena_top = a + n;
  if (arena_top > arena_high) arena_high = arena_top;
  return arena_now->mem.b + a;
}
void* cpmpc_daqp_calloc(size_t k, size_t n) {
  unsigned char* p = (unsigned char*)cpmpc_daqp_malloc(k * n);
  if (p) memset(p, 0, k * n);
  return p;
}
void* cpmpc_daqp_realloc(void* old, size_t n) {
  void* p = cpmpc_daqp_malloc(n);  /* DAQP does not realloc; kept for completeness */
  if (p && old) memcpy(p, old, n);
  return p;
}
void cpmpc_daqp_free(void* p) { (void)p; }
#endif
