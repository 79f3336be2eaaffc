//! Printable target sheets (SVG at exact physical scale, PDF): being written.
