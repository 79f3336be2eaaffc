//! `pos`: being written.
