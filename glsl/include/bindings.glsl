// Descriptor bindings and limits shared by every bake pass and by the Rust side
// (build.rs turns each `#define NAME value` into `shaders::shared::NAME`).
#ifndef BINDINGS_GLSL
#define BINDINGS_GLSL
#define BINDING_HEADS 0
#endif
