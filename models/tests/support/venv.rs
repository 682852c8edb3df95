//! Where `scripts/setup.sh` put things: the virtual environment whose torch wheel provides
//! libtorch. Its python runs the PyTorch statements that tests and benches compare against.
// Included (`#[path]`) by the test and bench targets that compare against PyTorch.

use std::path::PathBuf;

/// The setup venv's python. `LIBTORCH` (set by `scripts/env.sh`, else the value recorded at
/// build time) is `<venv>/lib/pythonX.Y/site-packages/torch`; `None` when it is unknown or
/// does not have that shape.
pub fn venv_python() -> Option<PathBuf> {
    let libtorch = std::env::var("LIBTORCH")
        .ok()
        .or_else(|| option_env!("LIBTORCH").map(str::to_string))?;
    let venv = PathBuf::from(libtorch).ancestors().nth(4)?.to_path_buf();
    Some(venv.join("bin").join("python"))
}
