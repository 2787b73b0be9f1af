//! The end-to-end tests, one module per subject, linked into one test program: each program
//! that links the daemon and the client is some 50 MB and a link of its own, and eleven of them
//! made a cold CI build's disk and time grow for no test's benefit.
//!
//! Tests that listen on loopback each have their own port, unique within this program; the
//! ones that measure real time hold `secv_tests::REALTIME`, so none shares the CPU with another.

mod acl;
mod attack;
mod control_offline;
mod controllers;
mod fleet;
mod hostile;
mod hosts;
mod laws;
mod scenarios;
mod sensors;
mod serve;
mod split_mu;
mod tape;
