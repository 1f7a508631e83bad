//! Black-box tests of the HTTP API: each test starts the service on a random port
//! with a fresh store and talks HTTP. One binary keeps linking time down.

mod admin;
mod auth_matrix;
mod console;
mod cps;
mod durability;
mod exposure;
mod health;
mod helpers;
mod janusgraph;
mod limits;
mod memory;
mod openapi;
mod robot;
mod training;
mod validation;
