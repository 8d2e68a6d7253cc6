// The item of this compute invocation. A dispatch over more items than one row of
// workgroups holds (maxComputeWorkGroupCount: 65,535 on lavapipe and many GPUs, 4.2M
// invocations of WORKGROUP_SIZE) is split into rows along y by `gpu::workgroups_for`; the
// invocations of the last row past the item count return early as usual.
#ifndef DISPATCH_GLSL
#define DISPATCH_GLSL
#include "bindings.glsl"

// Every compute stage declares local_size_x = WORKGROUP_SIZE (gl_WorkGroupSize is not yet
// known where this is included, before that declaration).
uint invocation_index() {
    return gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * (gl_NumWorkGroups.x * WORKGROUP_SIZE);
}

#endif
