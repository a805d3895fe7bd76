/* c_thread_host.c: a C host that starts two FMUs at the same moment from two threads.
 *
 *   c_thread_host DIR_A ID_A GUID_A DIR_B ID_B GUID_B
 *
 * Each thread loads binaries/linux64/<ID>.so of its unzipped FMU; both wait at a barrier, then
 * instantiate at once (the first instantiations in the process: Python is not running yet),
 * initialize and make one step; both wait again, then free at once. Prints "A B" (1 if that
 * thread's FMU did everything with fmi2OK, else 0). Log messages go to stderr. Exit status 0
 * if both did.
 */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%d %s %s] %s\n", (int)status, instance ? instance : "",
            category ? category : "", message ? message : "");
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
static pthread_barrier_t barrier;

typedef struct {
    const char *dir, *id, *guid;
    int ok;
} Job;

static void *run(void *arg) {
    Job *job = (Job *)arg;
    char path[4096], resources[4200], name[64];
    fmi2Component c = NULL;
    void *lib;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *leave;
    fmi2DoStepTYPE *step;
    fmi2FreeInstanceTYPE *release;

    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", job->dir, job->id);
    snprintf(resources, sizeof resources, "file://%s/resources", job->dir);
    snprintf(name, sizeof name, "thread_%s", job->id);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) fprintf(stderr, "dlopen: %s\n", dlerror());
    *(void **)&instantiate = lib ? dlsym(lib, "fmi2Instantiate") : NULL;
    *(void **)&setup = lib ? dlsym(lib, "fmi2SetupExperiment") : NULL;
    *(void **)&enter = lib ? dlsym(lib, "fmi2EnterInitializationMode") : NULL;
    *(void **)&leave = lib ? dlsym(lib, "fmi2ExitInitializationMode") : NULL;
    *(void **)&step = lib ? dlsym(lib, "fmi2DoStep") : NULL;
    *(void **)&release = lib ? dlsym(lib, "fmi2FreeInstance") : NULL;
    pthread_barrier_wait(&barrier);             /* both instantiate at once */
    if (instantiate && setup && enter && leave && step && release) {
        c = instantiate(name, fmi2CoSimulation, job->guid, resources, &callbacks, fmi2False,
                        fmi2False);
        job->ok = c && setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK &&
                  enter(c) == fmi2OK && leave(c) == fmi2OK &&
                  step(c, 0.0, 0.01, fmi2True) == fmi2OK;
    }
    pthread_barrier_wait(&barrier);             /* both free at once */
    if (c) release(c);
    return NULL;
}

int main(int argc, char **argv) {
    Job a, b;
    pthread_t ta, tb;
    if (argc != 7) {
        fprintf(stderr, "usage: c_thread_host DIR_A ID_A GUID_A DIR_B ID_B GUID_B\n");
        return 2;
    }
    a.dir = argv[1]; a.id = argv[2]; a.guid = argv[3]; a.ok = 0;
    b.dir = argv[4]; b.id = argv[5]; b.guid = argv[6]; b.ok = 0;
    pthread_barrier_init(&barrier, NULL, 2);
    if (pthread_create(&ta, NULL, run, &a) || pthread_create(&tb, NULL, run, &b)) return 2;
    pthread_join(ta, NULL);
    pthread_join(tb, NULL);
    printf("%d %d\n", a.ok, b.ok);
    return a.ok && b.ok ? 0 : 1;
}
