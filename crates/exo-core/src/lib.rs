#![doc = include_str!("../README.md")]

pub mod arm_ik;
pub mod bounded_file;
pub mod cocontraction;
pub mod dh;
pub mod dynamics;
pub mod fatigue;
pub mod force_control;
pub mod imu;
pub mod kinematics;
pub mod knee;
pub mod model;
pub mod pipeline;
pub mod scaling;
pub mod signal;
