//! PLY reading and writing.
