/* cpmpc_daqp.c - DAQP (MIT, daqp/LICENSE) compiled from its unchanged C sources in daqp/.
 *
 * Written by workbench.codegen (template). One translation unit includes every DAQP source, so
 * that any C99 compiler builds the package for any target with no flags of its own (no
 * prebuilt library, no -no-pie). DAQP allocates its workspace with malloc/calloc/free on every
 * QP set-up (CasADi's generated call runs setup_daqp / free_daqp_* on each solve); the macros
 * below send those calls, in DAQP's code only, to the bump allocator on the static arena of
 * cpmpc.c, so the step never touches the heap. The C library headers DAQP uses are included
 * first, so their declarations keep the real names. DAQP's own global names are prefixed
 * (cpmpc_daqp_names.h), so they meet no other library's in the robot's program.
 * DAQP is built without PROFILING (no clock calls inside the solver: its times are not used).
 */
#include <stddef.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>
#include <math.h>

void* cpmpc_daqp_malloc(size_t n);
void* cpmpc_daqp_calloc(size_t k, size_t n);
void* cpmpc_daqp_realloc(void* p, size_t n);
void cpmpc_daqp_free(void* p);
#define malloc(n) cpmpc_daqp_malloc(n)
#define calloc(k, n) cpmpc_daqp_calloc(k, n)
#define realloc(p, n) cpmpc_daqp_realloc(p, n)
#define free(p) cpmpc_daqp_free(p)

/* DAQP's external names defined as cpmpc_daqp_<name> (cpmpc_daqp_names.h); and the parameters
 * that DAQP's functions take and leave unused (setup_daqp's setup_time without PROFILING) do
 * not warn under -Wall -Wextra */
#include "cpmpc_daqp_names.h"
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
#include "daqp/api.c"
#include "daqp/auxiliary.c"
#include "daqp/bnb.c"
#include "daqp/daqp.c"
#include "daqp/daqp_prox.c"
#include "daqp/factorization.c"
#include "daqp/utils.c"
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif
