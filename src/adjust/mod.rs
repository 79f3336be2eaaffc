//! `adjust`: being written.
