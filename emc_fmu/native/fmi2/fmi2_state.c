/* fmi2_state.c: FMU state of a native EMC FMU: get, set, free, serialise, deserialise.
 *
 * A state is a copy of the instance's fmu_state block: the variable values, the model's core
 * (its random generator included), the expected next communication point and any failure; so
 * restoring it and stepping on gives exactly the run that was interrupted. A serialised state
 * is that block's bytes. It starts with a magic number, a format version, its size and this
 * FMU's guid, which fmi2DeSerializeFMUstate checks: bytes of another FMU, another build or
 * another platform are refused with fmi2Error, never trusted.
 */
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_layer.h"

/* Is s a state of this FMU? (it was made by fmi2GetFMUstate or fmi2DeSerializeFMUstate) */
static int is_ours(const fmu_state *s) {
    return s->magic == STATE_MAGIC && s->version == STATE_VERSION && s->size == state_bytes()
           && strncmp(s->guid, MODEL_GUID, sizeof s->guid) == 0;
}

/* Are these bytes a state serialised by this FMU? (read through a copy: they may be unaligned) */
static int bytes_are_ours(const fmi2Byte *bytes, size_t size) {
    fmu_state head;
    if (size != state_bytes()) return 0;
    memcpy(&head, bytes, offsetof(fmu_state, real));
    return is_ours(&head);
}

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    fmu_state *copy;
    ENTER(0);
    if (!FMUstate) return refuse(c, fmi2Error, "fmi2GetFMUstate with FMUstate = NULL");
    copy = (fmu_state *)*FMUstate;
    if (copy && !is_ours(copy))
        return refuse(c, fmi2Error, "fmi2GetFMUstate: *FMUstate = %p is not a state of this FMU"
                      " (pass NULL for a new one, or a state fmi2GetFMUstate returned)",
                      (void *)copy);
    if (!copy && !(copy = (fmu_state *)malloc(state_bytes())))
        return refuse(c, fmi2Error, "fmi2GetFMUstate: out of memory");
    memcpy(copy, c->s, state_bytes());
    *FMUstate = copy;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    ENTER(0);
    if (!FMUstate) return refuse(c, fmi2Error, "fmi2SetFMUstate with FMUstate = NULL");
    if (!is_ours((const fmu_state *)FMUstate))
        return refuse(c, fmi2Error, "setFMUstate refused: FMUstate = %p is not a state of this"
                      " FMU", (void *)FMUstate);
    memcpy(c->s, FMUstate, state_bytes());
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    ENTER(0);
    if (!FMUstate || !*FMUstate) return fmi2OK;     /* nothing to free */
    if (!is_ours((const fmu_state *)*FMUstate))
        return refuse(c, fmi2Error, "fmi2FreeFMUstate: *FMUstate = %p is not a state of this FMU",
                      *FMUstate);
    ((fmu_state *)*FMUstate)->magic = 0;            /* a second free is refused, not a crash */
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate,
                                                  size_t *size) {
    ENTER(0);
    if (!FMUstate || !size)
        return refuse(c, fmi2Error, "fmi2SerializedFMUstateSize with a NULL FMUstate or size");
    if (!is_ours((const fmu_state *)FMUstate))
        return refuse(c, fmi2Error, "fmi2SerializedFMUstateSize: FMUstate = %p is not a state of"
                      " this FMU", (void *)FMUstate);
    *size = state_bytes();
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate,
                                             fmi2Byte serializedState[], size_t size) {
    ENTER(0);
    if (!FMUstate || !serializedState)
        return refuse(c, fmi2Error, "fmi2SerializeFMUstate with a NULL FMUstate or buffer");
    if (!is_ours((const fmu_state *)FMUstate))
        return refuse(c, fmi2Error, "fmi2SerializeFMUstate: FMUstate = %p is not a state of this"
                      " FMU", (void *)FMUstate);
    if (size < state_bytes())
        return refuse(c, fmi2Error, "fmi2SerializeFMUstate: size = %lu: expected at least %lu"
                      " bytes (fmi2SerializedFMUstateSize)", (unsigned long)size,
                      (unsigned long)state_bytes());
    memcpy(serializedState, FMUstate, state_bytes());
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component component,
                                               const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate) {
    fmu_state *copy;
    ENTER(0);
    if (!FMUstate || (size > 0 && !serializedState))
        return refuse(c, fmi2Error, "fmi2DeSerializeFMUstate with a NULL buffer or FMUstate");
    if (!bytes_are_ours(serializedState, size))
        return refuse(c, fmi2Error, "fmi2DeSerializeFMUstate: the %lu bytes are not a serialised"
                      " state of this FMU (expected %lu bytes serialised by this FMU, guid %s)",
                      (unsigned long)size, (unsigned long)state_bytes(), MODEL_GUID);
    if (*FMUstate && !is_ours((const fmu_state *)*FMUstate))
        return refuse(c, fmi2Error, "fmi2DeSerializeFMUstate: *FMUstate = %p is not a state of"
                      " this FMU", *FMUstate);
    copy = (fmu_state *)*FMUstate;
    if (!copy && !(copy = (fmu_state *)malloc(state_bytes())))
        return refuse(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, serializedState, state_bytes());
    *FMUstate = copy;
    return fmi2OK;
}
