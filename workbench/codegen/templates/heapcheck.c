/* heapcheck.c - malloc interposer (LD_PRELOAD) counting allocations while armed (glibc). */
#include <stddef.h>
extern void* __libc_malloc(size_t);
extern void* __libc_calloc(size_t, size_t);
extern void* __libc_realloc(void*, size_t);
extern void __libc_free(void*);
static volatile int armed = 0;
static volatile long count = 0;
void cpmpc_heapcheck_arm(int on) { armed = on; }
long cpmpc_heapcheck_count(void) { return count; }
void* malloc(size_t n) { if (armed) count++; return __libc_malloc(n); }
void* calloc(size_t a, size_t b) { if (armed) count++; return __libc_calloc(a, b); }
void* realloc(void* p, size_t n) { if (armed) count++; return __libc_realloc(p, n); }
void free(void* p) { __libc_free(p); }
