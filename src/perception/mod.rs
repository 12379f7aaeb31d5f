//! Perception: the pose proxy of a segmented cloud (paper §II-B), point-to-point ICP and its
//! k-d tree correspondences, and the particle filter of UAR-PF.

pub mod icp;
pub mod kdtree;
pub mod pf;
pub mod proxy;
