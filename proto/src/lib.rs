//! The precog wire format, generated from `precog.proto` at build time, and its exact conversion
//! to and from the `sim-core` types ([`convert`]), and the digests that stand for the paths a
//! summary result leaves out ([`digest`]).

pub mod convert;
pub mod digest;

/// Version of the wire format; a worker whose version differs is refused at connect.
pub const WIRE_VERSION: u32 = 3;

/// Call metadata key carrying the worker's [`WIRE_VERSION`].
pub const WIRE_VERSION_HEADER: &str = "precog-wire-version";

/// Call metadata key carrying the shared token as `Bearer <token>`.
pub const AUTHORIZATION_HEADER: &str = "authorization";

/// Generated messages and service stubs of `precog.v1`.
#[allow(missing_debug_implementations, clippy::all)]
pub mod v1 {
    tonic::include_proto!("precog.v1");
}
