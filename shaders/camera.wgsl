// The camera as the kernels see it (the WGSL twin of raycast::CameraPod): axes and centre
// in the world frame (m), intrinsics (px), valid depth range (m). Prepended to the kernels
// that need it (by src/backend/gpu/raycast.rs and sense.rs).

struct Camera {
    axis_x: vec4<f32>,
    axis_y: vec4<f32>,
    axis_z: vec4<f32>,
    pos: vec4<f32>,
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    width: u32,
    height: u32,
    near: f32,
    far: f32,
}

