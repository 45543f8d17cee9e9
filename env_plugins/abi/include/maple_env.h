/*
 * maple_env.h: the environment plugin ABI of maple, version 1.0.
 *
 * This header is the whole contract between maple (the host) and an
 * environment plugin (a shared library written in C, C++, Rust, Zig, ...).
 * A plugin needs nothing but this file. See env_plugins/abi/README.md for the
 * rules in prose; the comments here are normative.
 *
 * SECURITY: a plugin is native code that runs inside the maple process with
 * the user's rights. Load only plugins you trust.
 *
 * Versioning:
 *   - MAPLE_ENV_ABI_MAJOR changes when any existing field or function changes
 *     meaning or layout. The host refuses a plugin whose major differs.
 *   - MAPLE_ENV_ABI_MINOR changes when fields are appended at the end of a
 *     struct. Fields are only ever appended; the *_size fields let the host
 *     know which fields a plugin filled in.
 *   - An env id carries its own version ("PointGoal-v0") and never changes
 *     meaning; a changed MDP gets a new id.
 *
 * Ownership: the host owns every buffer passed to a function (observation,
 * action, reward terms, error message). The plugin owns its static tables
 * (every pointer reachable from the entry table must stay valid while the
 * library is loaded; the host never unloads a plugin) and its instances.
 *
 * Threading: create() may be called from many threads at once. One instance
 * is used by one thread at a time (the host may move it between threads
 * between calls). Different instances may be stepped concurrently.
 *
 * Errors: every function returning int32_t returns MAPLE_OK or an error code.
 * After an error from reset()/step(), last_error() copies a message into a
 * host buffer. create() writes its message directly into `err`.
 * No exception, panic or longjmp may cross this boundary.
 */
#ifndef MAPLE_ENV_H
#define MAPLE_ENV_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define MAPLE_ENV_ABI_MAJOR 1u
#define MAPLE_ENV_ABI_MINOR 0u

/* The one symbol a plugin exports: `const MapleEnvPlugin *maple_env_entry(void)`. */
#define MAPLE_ENV_ENTRY_SYMBOL "maple_env_entry"

/* Return codes. */
#define MAPLE_OK 0
/* An argument is invalid: wrong count, out of bounds, NaN task parameter, bad options. */
#define MAPLE_ERR_INVALID_ARGUMENT 1
/* The simulation failed (diverged, internal error). The instance must be reset before the next step. */
#define MAPLE_ERR_SIMULATION 2
/* A bug in the plugin (a caught panic or exception). The instance should be destroyed. */
#define MAPLE_ERR_INTERNAL 3

/* Bits of the `flags` output of step(). */
/* The MDP reached a terminal state (task failure or success): do not bootstrap. */
#define MAPLE_STEP_TERMINATED 1u
/* The episode was cut for a reason outside the MDP (time limit): bootstrap. */
#define MAPLE_STEP_TRUNCATED 2u

/* One task parameter: a real number the task distribution varies. */
typedef struct MapleTaskParam {
    const char *name;        /* UTF-8, NUL-terminated, unique within the env */
    double low;              /* default distribution: uniform on [low, high] */
    double high;             /* low <= default_value <= high */
    double default_value;    /* the value of the unmodified env */
} MapleTaskParam;

/* One environment a plugin offers. */
typedef struct MapleEnvDesc {
    uint32_t struct_size;            /* sizeof(MapleEnvDesc) as the plugin was compiled */
    uint32_t obs_dim;                /* observation length, >= 1 */
    uint32_t act_dim;                /* action length, >= 1 */
    uint32_t n_task_params;          /* length of task_params, may be 0 */
    uint32_t n_reward_terms;         /* length of reward_terms, may be 0 */
    uint32_t max_episode_steps;      /* the time limit; the host truncates there */
    const char *id;                  /* versioned id, e.g. "PointGoal-v0" */
    const char *description;         /* one line, UTF-8 */
    const double *act_low;           /* act_dim entries, finite, act_low[i] < act_high[i] */
    const double *act_high;          /* act_dim entries */
    const MapleTaskParam *task_params;  /* n_task_params entries (NULL if 0) */
    const char *const *reward_terms; /* n_reward_terms names (NULL if 0) */
} MapleEnvDesc;

/* An env instance, opaque to the host. */
typedef struct MapleEnv MapleEnv;

/* The table returned by the entry symbol. It starts with the ABI version and its own size. */
typedef struct MapleEnvPlugin {
    uint32_t abi_major;          /* MAPLE_ENV_ABI_MAJOR */
    uint32_t abi_minor;          /* MAPLE_ENV_ABI_MINOR */
    uint32_t table_size;         /* sizeof(MapleEnvPlugin) */
    uint32_t env_desc_size;      /* sizeof(MapleEnvDesc); must equal envs[i].struct_size */
    uint32_t task_param_size;    /* sizeof(MapleTaskParam) */
    uint32_t n_envs;             /* length of envs, >= 1 */
    const char *name;            /* plugin name, UTF-8 */
    const char *version;         /* plugin version, UTF-8 */
    const MapleEnvDesc *envs;    /* n_envs entries */

    /*
     * Create an instance of envs[env_index] for the given task parameters.
     * `options` is NULL or a NUL-terminated UTF-8 string whose meaning the
     * plugin defines (e.g. a JSON task-distribution override); a plugin that
     * takes none must refuse a non-NULL value. With NULL options there are
     * exactly envs[env_index].n_task_params values, in the declared order;
     * with options, the options define how many and what they mean. On success writes *out and returns MAPLE_OK.
     * On failure writes a NUL-terminated message of at most err_len bytes
     * into err and returns an error code. Thread-safe.
     */
    int32_t (*create)(uint32_t env_index, const double *task_params, uint32_t n_task_params,
                      const char *options, MapleEnv **out, char *err, size_t err_len);

    /*
     * Start an episode. The seed fully determines the initial state (the same
     * seed gives the same initial observation). Writes obs_dim values into obs.
     */
    int32_t (*reset)(MapleEnv *env, uint64_t seed, double *obs);

    /*
     * Apply act_dim action values (the host clips them into the declared
     * bounds first). Writes obs_dim values into obs, the scalar reward into
     * *reward, n_reward_terms values into reward_terms (NULL if there are
     * none), and MAPLE_STEP_* bits into *flags. Observation and reward must
     * be finite; the host treats a non-finite value as an error of the plugin.
     */
    int32_t (*step)(MapleEnv *env, const double *action, double *obs, double *reward,
                    double *reward_terms, uint32_t *flags);

    /* Destroy an instance. Never fails. */
    void (*destroy)(MapleEnv *env);

    /*
     * Copy the message of the instance's last error, NUL-terminated and cut
     * to len bytes, into buf. Returns the full message length (without NUL).
     */
    size_t (*last_error)(const MapleEnv *env, char *buf, size_t len);
} MapleEnvPlugin;

/* The entry symbol. Must be cheap and return the same static table every call. */
const MapleEnvPlugin *maple_env_entry(void);

#ifdef __cplusplus
}
#endif

#endif /* MAPLE_ENV_H */
