//! The server's integration tests, one module per subject, linked into one test program.
//!
//! Each program that links the daemon (zenoh, Rerun, plotters) is some 50 MB and a link of its
//! own; eleven of them made a cold CI build's disk and time grow for no test's benefit. The tests
//! that must own their process stay programs of their own: `no_alloc` (its global allocator
//! counts every allocation), and `cli` and `golden`, which only run the built binary.
//!
//! Tests that listen on loopback each have their own port, unique within this program.

mod common;
mod fleet;
mod ground;
mod heightmap;
mod hostile;
mod load_transfer;
mod manoeuvres;
mod physics;
mod record;
mod reference;
mod shutdown;
mod tape;
mod validation;
