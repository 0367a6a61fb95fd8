//! How xtask invokes cargo: which binary, from which directory, with which environment.

use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Everything a task needs to spawn cargo the same way every time.
///
/// Every cargo process that xtask starts is built by [`Toolchain::cargo`], so this type is the
/// single place that decides the binary (the `cargo` that runs xtask itself, from the `CARGO`
/// environment variable), the working directory (the workspace root) and any extra environment
/// variables.
///
/// # libtorch
///
/// [`Toolchain::with_libtorch`] provisions libtorch ([`crate::libtorch::provision`]: the user's
/// `LIBTORCH`, or a project-local install under `target/libtorch`, made on first use) and puts
/// `LIBTORCH` onto the environment of every cargo command, so that `test`, `clippy`, `run`, ...
/// all build `tch` against the same libtorch. No `LD_LIBRARY_PATH` is set: binaries find
/// libtorch through the rpath that `hrl-learn`'s build script (and its dependents') add.
#[derive(Debug, Clone)]
pub(crate) struct Toolchain {
    /// The cargo binary to run.
    cargo: OsString,
    /// The workspace root; every command runs from here.
    root: PathBuf,
    /// Extra environment variables set on every cargo command (`LIBTORCH`, and
    /// `HRL_TORCH_CUDA` when asked for).
    env: Vec<(OsString, OsString)>,
}

impl Toolchain {
    /// Finds cargo and the workspace root, and prepares the environment for cargo commands.
    ///
    /// Cargo is taken from the `CARGO` environment variable (set by `cargo run`, so it is the same
    /// toolchain that runs xtask), falling back to `cargo` on `PATH`. The workspace root is the
    /// parent of this crate's manifest directory.
    pub(crate) fn discover() -> Result<Self, String> {
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| OsString::from("cargo"));
        let manifest_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        let root = manifest_dir
            .parent()
            .ok_or_else(|| {
                format!(
                    "cannot find the workspace root: `{}` has no parent directory",
                    manifest_dir.display()
                )
            })?
            .to_path_buf();
        Ok(Self {
            cargo,
            root,
            env: Vec::new(),
        })
    }

    /// Provisions libtorch (installing it on first use) and sets `LIBTORCH` (and
    /// `HRL_TORCH_CUDA` when asked for) on every later cargo command.
    pub(crate) fn with_libtorch(mut self) -> Result<Self, String> {
        let torch = crate::libtorch::provision(&self.root)?;
        self.env
            .push((OsString::from("LIBTORCH"), torch.into_os_string()));
        if crate::libtorch::cuda_requested() {
            self.env.push(("HRL_TORCH_CUDA".into(), "1".into()));
        }
        Ok(self)
    }

    /// The workspace root, where every command runs.
    pub(crate) fn root(&self) -> &Path {
        &self.root
    }

    /// The extra environment variables set on every cargo command.
    pub(crate) fn env(&self) -> &[(OsString, OsString)] {
        &self.env
    }

    /// A `cargo <args>` command, run from the workspace root with the extra environment set.
    pub(crate) fn cargo<I, S>(&self, args: I) -> Command
    where
        I: IntoIterator<Item = S>,
        S: AsRef<OsStr>,
    {
        let mut command = Command::new(&self.cargo);
        command.args(args).current_dir(&self.root);
        command.envs(self.env.iter().map(|(key, value)| (key, value)));
        command
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_is_the_workspace_root() {
        let toolchain = Toolchain::discover();
        assert!(toolchain.is_ok(), "{toolchain:?}");
        if let Ok(toolchain) = toolchain {
            let manifest = toolchain.root().join("Cargo.toml");
            let text = std::fs::read_to_string(&manifest).unwrap_or_default();
            assert!(
                text.contains("[workspace]"),
                "{} is no workspace",
                manifest.display()
            );
        }
    }

    #[test]
    fn cargo_command_runs_from_the_root() {
        if let Ok(toolchain) = Toolchain::discover() {
            let command = toolchain.cargo(["test", "--workspace"]);
            assert_eq!(command.get_current_dir(), Some(toolchain.root()));
            let args: Vec<_> = command.get_args().collect();
            assert_eq!(args, ["test", "--workspace"]);
        }
    }
}
