//! The simulated world: the Franka Panda's kinematics, the scene (table, cube, gripper, arm
//! links), the quasi-static contact model, the conveyor, the pinhole depth camera, its raycaster and sensor
//! model, the camera stream's frame times, and the counter-keyed random numbers and
//! reproducible maths they share with WGSL.

pub mod camera;
pub mod contact;
pub mod conveyor;
pub mod fastmath;
pub mod raycast;
pub mod rng;
pub mod robot;
pub mod scene;
pub mod sensor;
pub mod stream;
