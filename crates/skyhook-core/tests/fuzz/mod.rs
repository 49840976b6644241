//! Shared by the fuzz test and the fuzz example.
#![allow(dead_code)]

mod natnet;
pub use natnet::*;
