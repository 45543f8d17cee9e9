/*
 * CPointMass-v0: a maple env plugin in plain C, written against
 * env_plugins/abi/include/maple_env.h alone.
 *
 * A point mass on a plane, pushed by a force towards a goal (goal_x, goal_y).
 *   observation: [x, y, vx, vy]
 *   action:      force [fx, fy] in [-1, 1]^2 (the host clips it)
 *   dynamics:    v += DT * (f - DAMPING * v), p += DT * v
 *   reward:      distance + ctrl = -|p - goal| - 0.01 |f|^2
 *   task params: goal_x, goal_y in [-1, 1] (default 1, 0)
 *   reset:       position uniform in [-0.1, 0.1]^2 from the seed (SplitMix64), v = 0
 *   time limit:  100 steps (counted and enforced by the host)
 *
 * Build: cc -O2 -shared -fPIC -I env_plugins/abi/include \
 *           env_plugins/examples/c_point_mass/point_mass.c -o libmaple_env_c_point_mass.so
 */
#include "maple_env.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define DT 0.1
#define DAMPING 0.5
#define CTRL_COST 0.01

struct MapleEnv {
    double goal[2];
    double pos[2];
    double vel[2];
    int started;
    char last_error[256];
};

static const double act_low[2] = {-1.0, -1.0};
static const double act_high[2] = {1.0, 1.0};
static const MapleTaskParam task_params[2] = {
    {"goal_x", -1.0, 1.0, 1.0},
    {"goal_y", -1.0, 1.0, 0.0},
};
static const char *const reward_terms[2] = {"distance", "ctrl"};

static const MapleEnvDesc envs[1] = {{
    .struct_size = sizeof(MapleEnvDesc),
    .obs_dim = 4,
    .act_dim = 2,
    .n_task_params = 2,
    .n_reward_terms = 2,
    .max_episode_steps = 100,
    .id = "CPointMass-v0",
    .description = "point mass pushed to a goal (goal_x, goal_y); a plugin written in C",
    .act_low = act_low,
    .act_high = act_high,
    .task_params = task_params,
    .reward_terms = reward_terms,
}};

/* Copies msg into a host buffer of len bytes, NUL-terminated and cut to fit. */
static void write_msg(char *buf, size_t len, const char *msg) {
    if (buf != NULL && len > 0) {
        snprintf(buf, len, "%s", msg);
    }
}

static int32_t pm_create(uint32_t env_index, const double *params, uint32_t n_params,
                         const char *options, MapleEnv **out, char *err, size_t err_len) {
    if (env_index != 0) {
        write_msg(err, err_len, "CPointMass: no such env index");
        return MAPLE_ERR_INVALID_ARGUMENT;
    }
    if (n_params != 2) {
        write_msg(err, err_len, "CPointMass-v0 takes 2 task parameters (goal_x, goal_y)");
        return MAPLE_ERR_INVALID_ARGUMENT;
    }
    if (options != NULL) {
        write_msg(err, err_len, "CPointMass-v0 takes no options");
        return MAPLE_ERR_INVALID_ARGUMENT;
    }
    for (uint32_t i = 0; i < 2; i++) {
        /* !(a <= b) also catches NaN. */
        if (!(params[i] >= task_params[i].low && params[i] <= task_params[i].high)) {
            char msg[128];
            snprintf(msg, sizeof msg, "task parameter %s = %g is outside [-1, 1]",
                     task_params[i].name, params[i]);
            write_msg(err, err_len, msg);
            return MAPLE_ERR_INVALID_ARGUMENT;
        }
    }
    MapleEnv *env = calloc(1, sizeof *env);
    if (env == NULL) {
        write_msg(err, err_len, "out of memory");
        return MAPLE_ERR_INTERNAL;
    }
    env->goal[0] = params[0];
    env->goal[1] = params[1];
    *out = env;
    return MAPLE_OK;
}

/* SplitMix64: the seed alone determines the stream. */
static uint64_t splitmix64(uint64_t *state) {
    uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double uniform(uint64_t *state, double lo, double hi) {
    return lo + (hi - lo) * (double)(splitmix64(state) >> 11) * (1.0 / 9007199254740992.0);
}

static void observe(const MapleEnv *env, double *obs) {
    obs[0] = env->pos[0];
    obs[1] = env->pos[1];
    obs[2] = env->vel[0];
    obs[3] = env->vel[1];
}

static int32_t pm_reset(MapleEnv *env, uint64_t seed, double *obs) {
    uint64_t state = seed;
    env->pos[0] = uniform(&state, -0.1, 0.1);
    env->pos[1] = uniform(&state, -0.1, 0.1);
    env->vel[0] = env->vel[1] = 0.0;
    env->started = 1;
    observe(env, obs);
    return MAPLE_OK;
}

static int32_t pm_step(MapleEnv *env, const double *action, double *obs, double *reward,
                       double *terms, uint32_t *flags) {
    if (!env->started) {
        snprintf(env->last_error, sizeof env->last_error, "step before reset");
        return MAPLE_ERR_INVALID_ARGUMENT;
    }
    for (int i = 0; i < 2; i++) {
        env->vel[i] += DT * (action[i] - DAMPING * env->vel[i]);
        env->pos[i] += DT * env->vel[i];
    }
    double dx = env->pos[0] - env->goal[0], dy = env->pos[1] - env->goal[1];
    double distance = -sqrt(dx * dx + dy * dy);
    double ctrl = -CTRL_COST * (action[0] * action[0] + action[1] * action[1]);
    observe(env, obs);
    *reward = distance + ctrl;
    if (terms != NULL) {
        terms[0] = distance;
        terms[1] = ctrl;
    }
    *flags = 0; /* never terminates; the host truncates at max_episode_steps */
    return MAPLE_OK;
}

static void pm_destroy(MapleEnv *env) { free(env); }

static size_t pm_last_error(const MapleEnv *env, char *buf, size_t len) {
    write_msg(buf, len, env->last_error);
    return strlen(env->last_error);
}

static const MapleEnvPlugin plugin = {
    .abi_major = MAPLE_ENV_ABI_MAJOR,
    .abi_minor = MAPLE_ENV_ABI_MINOR,
    .table_size = sizeof(MapleEnvPlugin),
    .env_desc_size = sizeof(MapleEnvDesc),
    .task_param_size = sizeof(MapleTaskParam),
    .n_envs = 1,
    .name = "c-point-mass",
    .version = "1.0.0",
    .envs = envs,
    .create = pm_create,
    .reset = pm_reset,
    .step = pm_step,
    .destroy = pm_destroy,
    .last_error = pm_last_error,
};

const MapleEnvPlugin *maple_env_entry(void) { return &plugin; }
