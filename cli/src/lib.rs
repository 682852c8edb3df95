//! Library parts of the `foundobj` package that its binaries and integration tests share.

pub mod netns;
pub mod process;
