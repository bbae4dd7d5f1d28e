/* The simulator's binding description (sim.h "Bindings"): every parameter struct a binding
 * mirrors, field by field with its offsetof and sizeof, and the named constants (enum
 * values, limits, return codes) it mirrors.  The tables are written once, here, from the
 * headers themselves, so a header change shows up in them; the Python binding
 * (src/qbilateral/sim/_native.py) compares its ctypes mirror with them when it loads the
 * core and refuses a mismatch.  Constant tables only: no state, no allocation. */
#include "qbilateral/sim.h"

#include <stddef.h>

/* A struct row (field NULL: its sizeof) and one row per field. */
#define ABI_STRUCT(S) {#S, NULL, (int64_t)0, (int64_t)sizeof(S)}
#define ABI_FIELD(S, f) {#S, #f, (int64_t)offsetof(S, f), (int64_t)sizeof(((S *)0)->f)}

static const qb_abi_field ABI_FIELDS[] = {
    ABI_STRUCT(qb_sim_params),
    ABI_FIELD(qb_sim_params, ts),
    ABI_FIELD(qb_sim_params, n_samples),
    ABI_FIELD(qb_sim_params, substeps),
    ABI_FIELD(qb_sim_params, integrator),
    ABI_FIELD(qb_sim_params, log_every),
    ABI_FIELD(qb_sim_params, rotor),
    ABI_FIELD(qb_sim_params, theta0),
    ABI_FIELD(qb_sim_params, omega0),
    ABI_FIELD(qb_sim_params, actuator),
    ABI_FIELD(qb_sim_params, encoder),
    ABI_FIELD(qb_sim_params, accel),
    ABI_FIELD(qb_sim_params, ff_coulomb),
    ABI_FIELD(qb_sim_params, ff_model),
    ABI_FIELD(qb_sim_params, pd_cutoff),
    ABI_FIELD(qb_sim_params, op),
    ABI_FIELD(qb_sim_params, env),
    ABI_FIELD(qb_sim_params, link),
    ABI_FIELD(qb_sim_params, rfob_cutoff),
    ABI_FIELD(qb_sim_params, nominal_inertia),
    ABI_FIELD(qb_sim_params, nominal_damping),
    ABI_FIELD(qb_sim_params, ctrl),
    ABI_FIELD(qb_sim_params, seed),
    ABI_FIELD(qb_sim_params, rtol),
    ABI_FIELD(qb_sim_params, atol),
    ABI_FIELD(qb_sim_params, plant),
    ABI_FIELD(qb_sim_params, log_mask),

    ABI_STRUCT(qb_rotor_params),
    ABI_FIELD(qb_rotor_params, inertia),
    ABI_FIELD(qb_rotor_params, damping),
    ABI_FIELD(qb_rotor_params, coulomb),
    ABI_FIELD(qb_rotor_params, coulomb_velocity),
    ABI_FIELD(qb_rotor_params, friction_model),

    ABI_STRUCT(qb_plant_params),
    ABI_FIELD(qb_plant_params, n),
    ABI_FIELD(qb_plant_params, A),
    ABI_FIELD(qb_plant_params, B),
    ABI_FIELD(qb_plant_params, C),
    ABI_FIELD(qb_plant_params, D),
    ABI_FIELD(qb_plant_params, x0),
    ABI_FIELD(qb_plant_params, coulomb),
    ABI_FIELD(qb_plant_params, coulomb_velocity),
    ABI_FIELD(qb_plant_params, friction_model),
    ABI_FIELD(qb_plant_params, friction_row),
    ABI_FIELD(qb_plant_params, contact_inertia),

    ABI_STRUCT(qb_actuator_params),
    ABI_FIELD(qb_actuator_params, delay_samples),
    ABI_FIELD(qb_actuator_params, lag_cutoff),
    ABI_FIELD(qb_actuator_params, torque_limit),

    ABI_STRUCT(qb_encoder_params),
    ABI_FIELD(qb_encoder_params, q),

    ABI_STRUCT(qb_accel_params),
    ABI_FIELD(qb_accel_params, radius),
    ABI_FIELD(qb_accel_params, noise_density_g),
    ABI_FIELD(qb_accel_params, bias_g),
    ABI_FIELD(qb_accel_params, bias_drift_g),
    ABI_FIELD(qb_accel_params, bandwidth_hz),
    ABI_FIELD(qb_accel_params, range_g),
    ABI_FIELD(qb_accel_params, adc_bits),
    ABI_FIELD(qb_accel_params, gravity),
    ABI_FIELD(qb_accel_params, phi0),
    ABI_FIELD(qb_accel_params, absent),

    ABI_STRUCT(qb_signal_params),
    ABI_FIELD(qb_signal_params, type),
    ABI_FIELD(qb_signal_params, n_sines),
    ABI_FIELD(qb_signal_params, amplitude),
    ABI_FIELD(qb_signal_params, omega),
    ABI_FIELD(qb_signal_params, phase),
    ABI_FIELD(qb_signal_params, offset),
    ABI_FIELD(qb_signal_params, x0),
    ABI_FIELD(qb_signal_params, x1),
    ABI_FIELD(qb_signal_params, t_approach),
    ABI_FIELD(qb_signal_params, t_hold),
    ABI_FIELD(qb_signal_params, t_release),
    ABI_FIELD(qb_signal_params, t_rest),
    ABI_FIELD(qb_signal_params, series_t),
    ABI_FIELD(qb_signal_params, series_x),
    ABI_FIELD(qb_signal_params, series_n),

    ABI_STRUCT(qb_operator_params),
    ABI_FIELD(qb_operator_params, stiffness),
    ABI_FIELD(qb_operator_params, damping),
    ABI_FIELD(qb_operator_params, inertia),
    ABI_FIELD(qb_operator_params, damping_intended),
    ABI_FIELD(qb_operator_params, motion),
    ABI_FIELD(qb_operator_params, torque),

    ABI_STRUCT(qb_env_params),
    ABI_FIELD(qb_env_params, type),
    ABI_FIELD(qb_env_params, no_pull),
    ABI_FIELD(qb_env_params, position),
    ABI_FIELD(qb_env_params, stiffness),
    ABI_FIELD(qb_env_params, damping),
    ABI_FIELD(qb_env_params, exponent),

    ABI_STRUCT(qb_channel_params),
    ABI_FIELD(qb_channel_params, delay_samples),
    ABI_FIELD(qb_channel_params, loss_probability),

    ABI_STRUCT(qb_controller_params),
    ABI_FIELD(qb_controller_params, n_states),
    ABI_FIELD(qb_controller_params, n_in),
    ABI_FIELD(qb_controller_params, A),
    ABI_FIELD(qb_controller_params, B),
    ABI_FIELD(qb_controller_params, C),
    ABI_FIELD(qb_controller_params, D),
    ABI_FIELD(qb_controller_params, L),
};

#define ABI_CONST(name) {#name, (int64_t)(name)}

static const qb_abi_const ABI_CONSTS[] = {
    ABI_CONST(QB_OK),
    ABI_CONST(QB_EINVAL),
    ABI_CONST(QB_EDIVERGED),
    ABI_CONST(QB_ESIZE),
    ABI_CONST(QB_ESTEPS),
    ABI_CONST(QB_ODE_MAX_STEPS),
    ABI_CONST(QB_SIM_N_STATS),
    ABI_CONST(QB_LOG_N_SIGNALS),
    ABI_CONST(QB_SIGNAL_MAX_SINES),
    ABI_CONST(QB_PLANT_MAX_STATES),
    ABI_CONST(QB_INTEGRATOR_RK4),
    ABI_CONST(QB_INTEGRATOR_SEMI_IMPLICIT_EULER),
    ABI_CONST(QB_INTEGRATOR_ADAPTIVE),
    ABI_CONST(QB_SIGNAL_ZERO),
    ABI_CONST(QB_SIGNAL_SINES),
    ABI_CONST(QB_SIGNAL_PRESS),
    ABI_CONST(QB_SIGNAL_SERIES),
    ABI_CONST(QB_ENV_NONE),
    ABI_CONST(QB_ENV_KELVIN_VOIGT),
    ABI_CONST(QB_ENV_HUNT_CROSSLEY),
    ABI_CONST(QB_ENV_N_TYPES), /* so that a kind added in C and not in Python is seen */
    ABI_CONST(QB_FRICTION_TANH),
    ABI_CONST(QB_FRICTION_LINEAR_SATURATED),
};

const qb_abi_field *qb_sim_abi_field(int i)
{
    return i >= 0 && i < (int)(sizeof ABI_FIELDS / sizeof ABI_FIELDS[0]) ? &ABI_FIELDS[i] : NULL;
}

const qb_abi_const *qb_sim_abi_const(int i)
{
    return i >= 0 && i < (int)(sizeof ABI_CONSTS / sizeof ABI_CONSTS[0]) ? &ABI_CONSTS[i] : NULL;
}

int qb_sim_abi(int64_t *sizes, int n)
{
    const int64_t all[11] = {(int64_t)sizeof(qb_sim_params),      (int64_t)sizeof(qb_rotor_params),
                             (int64_t)sizeof(qb_actuator_params), (int64_t)sizeof(qb_encoder_params),
                             (int64_t)sizeof(qb_accel_params),    (int64_t)sizeof(qb_signal_params),
                             (int64_t)sizeof(qb_operator_params), (int64_t)sizeof(qb_env_params),
                             (int64_t)sizeof(qb_channel_params),  (int64_t)sizeof(qb_controller_params),
                             (int64_t)sizeof(qb_plant_params)};
    int i;
    for (i = 0; i < n && i < 11; ++i)
        sizes[i] = all[i];
    return i;
}
