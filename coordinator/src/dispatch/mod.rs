//! Dispatch: the task queue, the embedded evaluation slots, and the
//! gRPC service and its connections that remote workers pull tasks through.

pub mod auth;
pub mod connections;
pub mod dispatcher;
pub mod local;
pub mod message_budget;
pub mod scheduler;
pub mod service;
pub mod tls_dates;
