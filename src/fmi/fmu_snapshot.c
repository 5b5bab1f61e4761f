/* FMU state snapshots and their serialization.
 *
 * A snapshot is a header plus a copy of the model's flat data struct. The
 * serialized form adds a trailing FNV-1a checksum; the header carries a magic
 * number, a format version, the GUID and the sizes, so a state from another
 * build, a truncated buffer or a corrupted one is rejected instead of loaded.
 */
#include <stdint.h>
#include <string.h>

#include "fmu_internal.h"

#define STATE_ACCESS PHASE_USABLE

static size_t snapshot_size(const FmuModel *m) { return sizeof(FmuSnapshotHeader) + m->data_size; }

static void fill_snapshot(FmuInstance *inst, unsigned char *buf)
{
    FmuSnapshotHeader h;
    memset(&h, 0, sizeof h);
    h.magic = FMU_STATE_MAGIC;
    h.format = FMU_STATE_FORMAT;
    h.phase = (unsigned)inst->phase;
    fmu_guid(h.guid);
    h.data_size = inst->model->data_size;
    h.time = inst->view.time;
    h.tolerance = inst->view.tolerance;
    h.start_time = inst->view.start_time;
    h.stop_time = inst->view.stop_time;
    h.last_successful_time = inst->last_successful_time;
    h.tolerance_defined = inst->view.tolerance_defined;
    h.stop_time_defined = inst->view.stop_time_defined;
    memcpy(buf, &h, sizeof h);
    memcpy(buf + sizeof h, inst->data, inst->model->data_size);
}

/* Validates a snapshot; NULL when fine, else the reason. */
static const char *check_snapshot(const unsigned char *buf)
{
    FmuSnapshotHeader h;
    char guid[40];
    memcpy(&h, buf, sizeof h);
    if (h.magic != FMU_STATE_MAGIC) return "not an FMU state of this toolchain (bad magic number)";
    if (h.format != FMU_STATE_FORMAT) return "unsupported FMU state format version";
    fmu_guid(guid);
    if (h.guid[sizeof h.guid - 1] != '\0' || strcmp(h.guid, guid) != 0)
        return "FMU state belongs to a different model or build (GUID)";
    if (h.data_size != fmu_model.data_size) return "FMU state has the wrong data size";
    /* a state taken in the error state (FMI 2.0 allows it) restores the error state: only fmi2Reset then */
    if (!(h.phase & PHASE_USABLE)) return "FMU state has an invalid call-sequence state";
    return NULL;
}

static fmi2Status restore(FmuInstance *inst, const unsigned char *buf)
{
    FmuSnapshotHeader h;
    FmuStatus s = FMU_OK;
    memcpy(&h, buf, sizeof h);
    memcpy(inst->data, buf + sizeof h, inst->model->data_size);
    inst->view.time = h.time;
    inst->view.tolerance = h.tolerance;
    inst->view.start_time = h.start_time;
    inst->view.stop_time = h.stop_time;
    inst->view.tolerance_defined = h.tolerance_defined;
    inst->view.stop_time_defined = h.stop_time_defined;
    inst->last_successful_time = h.last_successful_time;
    inst->phase = (FmuPhase)h.phase;
    if (inst->model->state_restored) s = inst->model->state_restored(inst);
    if (s > FMU_WARNING) {
        inst->phase = PHASE_ERROR;
        return fmu_fail(inst);
    }
    return (fmi2Status)s;
}

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    FmuInstance *inst = c;
    unsigned char *buf;
    if (!fmu_allowed(inst, "fmi2GetFMUstate", STATE_ACCESS)) return fmu_fail(inst);
    if (!FMUstate) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2GetFMUstate: FMUstate is NULL");
        return fmu_fail(inst);
    }
    buf = *FMUstate; /* an existing state may be overwritten in place */
    if (!buf) buf = fmu_calloc(inst, 1, snapshot_size(inst->model));
    if (!buf) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2GetFMUstate: out of memory");
        return fmu_fail(inst);
    }
    fill_snapshot(inst, buf);
    *FMUstate = buf;
    if (inst->model->state_saved) inst->model->state_saved(inst);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    FmuInstance *inst = c;
    const char *why;
    if (!fmu_allowed(inst, "fmi2SetFMUstate", STATE_ACCESS)) return fmu_fail(inst);
    if (!FMUstate) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2SetFMUstate: FMUstate is NULL");
        return fmu_fail(inst);
    }
    why = check_snapshot(FMUstate);
    if (why) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2SetFMUstate: %s", why);
        return fmu_fail(inst);
    }
    return restore(inst, FMUstate);
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    FmuInstance *inst = c;
    if (!fmu_allowed(inst, "fmi2FreeFMUstate", STATE_ACCESS)) return fmu_fail(inst);
    if (!FMUstate) return fmi2OK;
    fmu_free(inst, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    FmuInstance *inst = c;
    if (!fmu_allowed(inst, "fmi2SerializedFMUstateSize", STATE_ACCESS)) return fmu_fail(inst);
    if (!FMUstate || !size) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2SerializedFMUstateSize: FMUstate or size is NULL");
        return fmu_fail(inst);
    }
    *size = snapshot_size(inst->model) + sizeof(uint64_t);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                             size_t size)
{
    FmuInstance *inst = c;
    size_t n;
    uint64_t sum;
    if (!fmu_allowed(inst, "fmi2SerializeFMUstate", STATE_ACCESS)) return fmu_fail(inst);
    n = snapshot_size(inst->model);
    if (!FMUstate || !serializedState || size < n + sizeof sum) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2SerializeFMUstate: need a state and a buffer of %lu bytes (got %lu)",
                (unsigned long)(n + sizeof sum), (unsigned long)size);
        return fmu_fail(inst);
    }
    memcpy(serializedState, FMUstate, n);
    sum = fmu_fnv1a(FMU_FNV_BASIS, serializedState, n);
    memcpy(serializedState + n, &sum, sizeof sum);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate)
{
    FmuInstance *inst = c;
    size_t n;
    uint64_t sum;
    const char *why;
    unsigned char *buf;
    if (!fmu_allowed(inst, "fmi2DeSerializeFMUstate", STATE_ACCESS)) return fmu_fail(inst);
    n = snapshot_size(inst->model);
    if (!serializedState || !FMUstate) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2DeSerializeFMUstate: serializedState or FMUstate is NULL");
        return fmu_fail(inst);
    }
    if (size != n + sizeof sum) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR,
                "fmi2DeSerializeFMUstate: serialized state has %lu bytes, expected %lu (truncated or from another "
                "build)",
                (unsigned long)size, (unsigned long)(n + sizeof sum));
        return fmu_fail(inst);
    }
    memcpy(&sum, serializedState + n, sizeof sum);
    if (sum != fmu_fnv1a(FMU_FNV_BASIS, serializedState, n)) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2DeSerializeFMUstate: checksum mismatch (corrupted state)");
        return fmu_fail(inst);
    }
    why = check_snapshot((const unsigned char *)serializedState);
    if (why) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2DeSerializeFMUstate: %s", why);
        return fmu_fail(inst);
    }
    buf = fmu_calloc(inst, 1, n);
    if (!buf) {
        fmu_log(inst, FMU_ERROR, LOG_STATUS_ERROR, "fmi2DeSerializeFMUstate: out of memory");
        return fmu_fail(inst);
    }
    memcpy(buf, serializedState, n);
    *FMUstate = buf;
    return fmi2OK;
}
