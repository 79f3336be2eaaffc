//! `targets`: being written.
