//! Perception: the pose proxy of a segmented cloud (paper §II-B), point-to-point ICP and its
//! k-d tree correspondences, the particle filter of UAR-PF and its constant-velocity
//! twin of `uar-pf-cv`.

pub mod icp;
pub mod kdtree;
pub mod pf;
pub mod pf_cv;
pub mod proxy;
