/* cpmpc_daqp_names.h - DAQP's external names, each prefixed cpmpc_daqp_ (daqp only).
 *
 * Written by workbench.codegen (template). DAQP's C sources (daqp/, unchanged) define their
 * functions with short global names (setup_daqp, update_M, ...) that another library of the
 * robot's program may define too. Every source that includes a DAQP header or source includes
 * this first (cpmpc_daqp.c, cpmpc.c, cpmpc_warm.h and the generated cpmpc_gen.c), so that
 * the library defines and calls them as cpmpc_daqp_<name>: no symbol of libcpmpc.a is outside
 * the cpmpc_ prefix (tests/test_codegen.py checks it with nm on every kind of package).
 */
#ifndef CPMPC_DAQP_NAMES_H
#define CPMPC_DAQP_NAMES_H
#define activate_constraints       cpmpc_daqp_activate_constraints
#define add_constraint             cpmpc_daqp_add_constraint
#define add_infeasible             cpmpc_daqp_add_infeasible
#define add_upper_lower            cpmpc_daqp_add_upper_lower
#define allocate_daqp_settings     cpmpc_daqp_allocate_daqp_settings
#define allocate_daqp_workspace    cpmpc_daqp_allocate_daqp_workspace
#define compute_CSP                cpmpc_daqp_compute_CSP
#define compute_primal_and_fval    cpmpc_daqp_compute_primal_and_fval
#define compute_singular_direction cpmpc_daqp_compute_singular_direction
#define daqp_bnb                   cpmpc_daqp_daqp_bnb
#define daqp_default_settings      cpmpc_daqp_daqp_default_settings
#define daqp_extract_result        cpmpc_daqp_daqp_extract_result
#define daqp_ldp                   cpmpc_daqp_daqp_ldp
#define daqp_prox                  cpmpc_daqp_daqp_prox
#define daqp_quadprog              cpmpc_daqp_daqp_quadprog
#define daqp_solve                 cpmpc_daqp_daqp_solve
#define deactivate_constraints     cpmpc_daqp_deactivate_constraints
#define free_daqp_bnb              cpmpc_daqp_free_daqp_bnb
#define free_daqp_ldp              cpmpc_daqp_free_daqp_ldp
#define free_daqp_workspace        cpmpc_daqp_free_daqp_workspace
#define get_branch_id              cpmpc_daqp_get_branch_id
#define ldp2qp_solution            cpmpc_daqp_ldp2qp_solution
#define node_cleanup_workspace     cpmpc_daqp_node_cleanup_workspace
#define normalize_M                cpmpc_daqp_normalize_M
#define normalize_Rinv             cpmpc_daqp_normalize_Rinv
#define pivot_last                 cpmpc_daqp_pivot_last
#define process_node               cpmpc_daqp_process_node
#define remove_blocking            cpmpc_daqp_remove_blocking
#define remove_constraint          cpmpc_daqp_remove_constraint
#define reset_daqp_workspace       cpmpc_daqp_reset_daqp_workspace
#define save_warmstart             cpmpc_daqp_save_warmstart
#define setup_daqp                 cpmpc_daqp_setup_daqp
#define setup_daqp_bnb             cpmpc_daqp_setup_daqp_bnb
#define setup_daqp_ldp             cpmpc_daqp_setup_daqp_ldp
#define spawn_children             cpmpc_daqp_spawn_children
#define update_LDL_add             cpmpc_daqp_update_LDL_add
#define update_LDL_remove          cpmpc_daqp_update_LDL_remove
#define update_M                   cpmpc_daqp_update_M
#define update_Rinv                cpmpc_daqp_update_Rinv
#define update_d                   cpmpc_daqp_update_d
#define update_ldp                 cpmpc_daqp_update_ldp
#define update_v                   cpmpc_daqp_update_v
#define warmstart_node             cpmpc_daqp_warmstart_node
#define warmstart_workspace        cpmpc_daqp_warmstart_workspace
#endif
