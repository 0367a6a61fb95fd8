//! libtorch for `tch`: found through `LIBTORCH`, or installed once from PyPI into
//! `target/libtorch` (no manual step, no Python at build time).
//!
//! tch 0.26 needs PyTorch 2.13.0. The CPU set is `pip install --no-deps torch==2.13.0
//! nvidia-cuda-runtime nvidia-cuda-cupti` (about 1.2 GB: the cu130 `libtorch_cpu.so` needs
//! `libcudart.so.13` and `libcupti.so.13`, and finds them through its own rpath). With
//! `HRL_TORCH_CUDA=1` the full wheel set (CUDA, cuDNN, NCCL; about 4.7 GB) goes into
//! `target/libtorch-cuda` instead, and `hrl-learn`'s build script keeps `libtorch_cuda.so` in
//! the link. The install goes into a temporary folder that is renamed into place when pip has
//! succeeded, so an interrupted install is redone, never half-used.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The PyTorch version tch 0.26 is built against.
pub(crate) const TORCH_VERSION: &str = "2.13.0";
/// The CUDA runtime wheels the CPU install needs (the versions tested with it).
const CPU_EXTRA_WHEELS: [&str; 2] = ["nvidia-cuda-runtime==13.5.37", "nvidia-cuda-cupti==13.5.76"];

/// Whether the CUDA build of libtorch is asked for (`HRL_TORCH_CUDA=1`).
pub(crate) fn cuda_requested() -> bool {
    std::env::var("HRL_TORCH_CUDA").is_ok_and(|v| v == "1")
}

/// The project-local install's folder (`target/libtorch`, or `target/libtorch-cuda`); the
/// `torch` folder to point `LIBTORCH` at is its `site/torch`, and the CPU one is what
/// `.cargo/config.toml` (`[env]`) points `LIBTORCH` at for plain cargo commands.
fn project_local(root: &Path, cuda: bool) -> PathBuf {
    root.join("target")
        .join(if cuda { "libtorch-cuda" } else { "libtorch" })
}

/// The user's own libtorch: `LIBTORCH` unless it is the project-local CPU install that
/// `.cargo/config.toml` names (cargo hands that to xtask too, so it is not the user's choice,
/// and it may not be installed yet).
fn user_libtorch(libtorch: Option<OsString>, root: &Path) -> Option<PathBuf> {
    let dir = PathBuf::from(libtorch?);
    let default = project_local(root, false).join("site").join("torch");
    let same = dir == default
        || matches!((dir.canonicalize(), default.canonicalize()), (Ok(a), Ok(b)) if a == b);
    (!same).then_some(dir)
}

/// The `torch` folder to point `LIBTORCH` at: the user's `LIBTORCH` when set (checked), else
/// the project-local install, made first if missing.
pub(crate) fn provision(root: &Path) -> Result<PathBuf, String> {
    if let Some(dir) = user_libtorch(std::env::var_os("LIBTORCH"), root) {
        check_install(&dir).map_err(|e| format!("LIBTORCH={}: {e}", dir.display()))?;
        return Ok(dir);
    }
    let cuda = cuda_requested();
    let base = project_local(root, cuda);
    let torch = base.join("site").join("torch");
    if check_install(&torch).is_ok() {
        return Ok(torch);
    }
    install(&base, cuda)?;
    check_install(&torch).map_err(|e| format!("after installing into {}: {e}", base.display()))?;
    Ok(torch)
}

/// Checks that `torch_dir` holds libtorch of the right version.
fn check_install(torch_dir: &Path) -> Result<(), String> {
    let lib = torch_dir.join("lib").join("libtorch_cpu.so");
    if !lib.is_file() {
        return Err(format!("{} is missing", lib.display()));
    }
    // The wheel has no build-version file; its version.py says e.g. `__version__ = '2.13.0+cu130'`.
    let version_py = torch_dir.join("version.py");
    let text = std::fs::read_to_string(&version_py)
        .map_err(|e| format!("cannot read {}: {e}", version_py.display()))?;
    let version = text
        .lines()
        .find_map(|l| l.strip_prefix("__version__ = "))
        .map(|v| v.trim().trim_matches('\'').trim_matches('"').to_owned())
        .ok_or_else(|| format!("{} names no __version__", version_py.display()))?;
    if version.split('+').next() != Some(TORCH_VERSION) {
        return Err(format!(
            "libtorch {version} found, tch 0.26 needs {TORCH_VERSION}"
        ));
    }
    Ok(())
}

/// Installs the wheels into `base/site` with pip.
fn install(base: &Path, cuda: bool) -> Result<(), String> {
    let python = ["python3", "python"]
        .into_iter()
        .find(|p| {
            Command::new(p)
                .args(["-m", "pip", "--version"])
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .ok_or(
            "libtorch is needed and not installed, and no `python3 -m pip` was found to \
                install it: install Python 3 with pip, or set LIBTORCH to a libtorch 2.13.0 folder",
        )?;
    let staging = base.join("site.partial");
    let site = base.join("site");
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir_all(&staging)
        .map_err(|e| format!("cannot create {}: {e}", staging.display()))?;
    let mut command = Command::new(python);
    command
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
        ])
        .arg("--target")
        .arg(&staging)
        .arg(format!("torch=={TORCH_VERSION}"));
    if !cuda {
        command.arg("--no-deps").args(CPU_EXTRA_WHEELS);
    }
    eprintln!(
        "xtask: installing libtorch {TORCH_VERSION} ({}) from PyPI into {} (once; about {})",
        if cuda { "CUDA" } else { "CPU" },
        site.display(),
        if cuda { "4.7 GB" } else { "1.2 GB" }
    );
    let status = command
        .status()
        .map_err(|e| format!("cannot run {python} -m pip: {e}"))?;
    if !status.success() {
        return Err(format!(
            "pip failed ({status}) installing torch=={TORCH_VERSION} into {}",
            staging.display()
        ));
    }
    let _ = std::fs::remove_dir_all(&site);
    std::fs::rename(&staging, &site).map_err(|e| {
        format!(
            "cannot move {} to {}: {e}",
            staging.display(),
            site.display()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_without_libtorch_or_of_another_version_is_rejected() {
        let dir = std::env::temp_dir().join(format!("xtask-libtorch-{}", std::process::id()));
        let torch = dir.join("torch");
        std::fs::create_dir_all(torch.join("lib")).unwrap_or_default();
        assert!(
            check_install(&torch)
                .unwrap_err()
                .contains("libtorch_cpu.so")
        );
        std::fs::write(torch.join("lib").join("libtorch_cpu.so"), b"").unwrap_or_default();
        std::fs::write(torch.join("version.py"), "__version__ = '2.12.1+cpu'\n")
            .unwrap_or_default();
        assert!(check_install(&torch).unwrap_err().contains("2.12.1"));
        std::fs::write(torch.join("version.py"), "__version__ = '2.13.0+cu130'\n")
            .unwrap_or_default();
        assert_eq!(check_install(&torch), Ok(()));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_configured_project_local_libtorch_is_not_taken_for_the_users() {
        let root = Path::new("/work/hrl");
        assert_eq!(user_libtorch(None, root), None);
        // What `.cargo/config.toml` sets: xtask installs it (or the CUDA set) itself.
        let configured = OsString::from("/work/hrl/target/libtorch/site/torch");
        assert_eq!(user_libtorch(Some(configured), root), None);
        let own = OsString::from("/opt/libtorch");
        assert_eq!(
            user_libtorch(Some(own), root),
            Some(PathBuf::from("/opt/libtorch"))
        );
    }
}
