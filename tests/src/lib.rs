//! foundobj's cross-process test suites live in `tests/`: each starts the real `foundobj`,
//! `reward-server`, `learner` and `actor` binaries (built by `cargo test --workspace`) and
//! checks what a user or an operator would see — distributed runs and their faults, crash
//! safety, multi-host runs across network namespaces, load, security, the README's
//! walkthroughs.
