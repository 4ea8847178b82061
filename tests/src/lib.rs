//! Helpers for the end-to-end tests: locate the real binaries and run them.
