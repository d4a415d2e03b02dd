#![doc = include_str!("../README.md")]

pub mod checks;
pub mod config;
pub mod controller;
pub mod force_loop;
pub mod ipc;
pub mod link;
pub mod log;
pub mod realtime;
pub mod record;
pub mod replay;
pub mod runner;
pub mod sim_backend;
pub mod supervisor;
pub mod tick;
