//! Project automation for the `hrl` workspace, following the
//! [cargo-xtask](https://github.com/matklad/cargo-xtask) convention.
//!
//! The alias in `.cargo/config.toml` makes `cargo xtask <task>` run this binary:
//!
//! ```text
//! cargo xtask test [ARGS...]   cargo test --workspace --release [ARGS...]; without ARGS, then
//!                              the release checks (RELEASE_TESTS, CLI_CHECKS: the training test, the
//!                              tutorial examples, the CLI end to end)
//! cargo xtask demo [ARGS...]   cargo run --release --example predator_prey [ARGS...]
//! cargo xtask ci               cargo fmt --all -- --check
//!                              cargo clippy --workspace --all-targets -- -D warnings
//!                              cargo doc --workspace --no-deps
//!                              cargo test --workspace --release
//!                              (where mpirun is on the PATH) the MPI equivalence test
//! ```
//!
//! Extra arguments are appended verbatim to the cargo command, so `cargo xtask test -- --nocapture`
//! runs `cargo test --workspace --release -- --nocapture`. Every command is printed before it runs, from the
//! workspace root; the exit code of the first failing command is xtask's exit code.
//!
//! How cargo is invoked (binary, directory, environment) is decided in one place,
//! [`toolchain::Toolchain`], which also provisions libtorch for `tch` ([`libtorch`]): on first
//! use it installs PyTorch 2.13.0's libtorch from PyPI into `target/libtorch`.
#![warn(missing_docs)]

mod libtorch;
mod toolchain;

use std::ffi::OsString;
use std::process::ExitCode;

use toolchain::Toolchain;

/// The usage message printed by `--help` and on a usage error.
const USAGE: &str = "\
Usage: cargo xtask <TASK> [ARGS...]

Tasks:
  test [ARGS...]   run all tests, in release (one build for the tests and the programs):
                   cargo test --workspace --release, then the training test, the tutorial
                   examples and the CLI end to end (tiny budgets, into target/xtask-smoke);
                   with ARGS only cargo test --workspace --release [ARGS...]
  demo [ARGS...]   the predator-prey example (a short ROI-guided training run, evaluation
                   and a rendered episode): cargo run --release --example predator_prey [ARGS...]
  ci               what CI runs: cargo fmt --all -- --check,
                   cargo clippy --workspace --all-targets -- -D warnings,
                   cargo doc --workspace --no-deps, then `test`, then (where mpirun
                   is on the PATH) the MPI equivalence test: cargo test --release
                   --workspace --features hrl-learn/mpi --test mpi_equivalence
  help             print this message (also -h, --help)

ARGS are appended verbatim to the cargo command; put program or test-harness arguments
after `--`, e.g. `cargo xtask test -- --nocapture` or `cargo xtask demo -- --help`.";

/// A task xtask knows how to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Task {
    /// `cargo xtask test`.
    Test,
    /// `cargo xtask demo`.
    Demo,
    /// `cargo xtask ci`.
    Ci,
}

impl Task {
    /// Looks a task up by its command-line name.
    fn from_name(name: &str) -> Option<Self> {
        match name {
            "test" => Some(Self::Test),
            "demo" => Some(Self::Demo),
            "ci" => Some(Self::Ci),
            _ => None,
        }
    }

    /// The command-line name of the task.
    fn name(self) -> &'static str {
        match self {
            Self::Test => "test",
            Self::Demo => "demo",
            Self::Ci => "ci",
        }
    }

    /// Whether the task accepts extra arguments to pass through.
    fn takes_args(self) -> bool {
        !matches!(self, Self::Ci)
    }

    /// The cargo argument lists the task runs, in order; `extra` is appended to the main one
    /// (`cargo test --workspace --release` for `test`, the `run` for `demo`).
    fn steps(self, extra: &[OsString]) -> Vec<Vec<OsString>> {
        // `cargo test --workspace --release`, then (unless arguments narrow it down) the
        // release checks. Everything in the release profile, so that the workspace and its
        // dependencies are compiled once, not once for the tests and once for the programs
        // (issue 21: a fresh clone's `cargo xtask test` was mostly two full builds).
        let test = |extra: &[OsString]| {
            let mut steps = vec![with_extra(&["test", "--workspace", "--release"], extra)];
            if extra.is_empty() {
                steps.extend(release_checks());
            }
            steps
        };
        match self {
            Self::Test => test(extra),
            Self::Demo => vec![with_extra(
                &["run", "--release", "--example", "predator_prey"],
                extra,
            )],
            Self::Ci => vec![
                with_extra(&["fmt", "--all", "--", "--check"], &[]),
                with_extra(
                    &[
                        "clippy",
                        "--workspace",
                        "--all-targets",
                        "--",
                        "-D",
                        "warnings",
                    ],
                    &[],
                ),
                with_extra(&["doc", "--workspace", "--no-deps"], &[]),
            ]
            .into_iter()
            .chain(test(extra))
            .chain(mpirun_on_path().then(mpi_equivalence))
            .collect(),
        }
    }
}

/// The MPI equivalence test (issue 25: two ranks give one process's rollouts and first
/// update), which starts `mpirun -np 2` itself; `ci` runs it last, where `mpirun` is on the
/// `PATH` (`.ci/run` installs Open MPI where it can). `--workspace` with the feature named by
/// package: the same selection of every other dependency as the test run before it.
fn mpi_equivalence() -> Vec<OsString> {
    with_extra(
        &[
            "test",
            "--release",
            "--workspace",
            "--features",
            "hrl-learn/mpi",
            "--test",
            "mpi_equivalence",
        ],
        &[],
    )
}

/// Whether an `mpirun` is on the `PATH`.
fn mpirun_on_path() -> bool {
    std::env::var_os("PATH")
        .is_some_and(|path| std::env::split_paths(&path).any(|dir| dir.join("mpirun").is_file()))
}

/// Where the CLI checks of [`CLI_CHECKS`] write (cleared before they run).
const SMOKE_DIR: &str = "target/xtask-smoke";

/// The release-only tests `cargo xtask test` runs after `cargo test --workspace --release` when given no
/// arguments: the training test (minutes even in release) and the two tutorial examples.
const RELEASE_TESTS: &[&[&str]] = &[
    // `--workspace`, not `-p hrl-learn`: the same package selection as the main test run,
    // so the same features of every dependency and nothing compiled a second time.
    &[
        "test",
        "--release",
        "--workspace",
        "--test",
        "predator_prey_training",
        "--",
        "--ignored",
    ],
    &[
        "run",
        "--release",
        "--example",
        "custom_roi",
        "--",
        "--episodes",
        "4",
    ],
    &[
        "run",
        "--release",
        "--example",
        "coverage",
        "--",
        "--episodes",
        "4",
    ],
    &[
        "run",
        "--release",
        "--example",
        "pads",
        "--",
        "eval",
        "--episodes",
        "4",
    ],
];

/// How the predator–prey CLI is run; [`CLI_CHECKS`] are its arguments.
const CLI: &[&str] = &["run", "--release", "--example", "predator_prey", "--"];

/// The CLI end to end, after [`RELEASE_TESTS`], on tiny budgets into [`SMOKE_DIR`]: train with
/// an experiment file, eval, train with the `hrl` preset (decisions held 4 steps), export,
/// eval of the export and of a committed checkpoint of `results/checkpoints` (with a settings
/// override), render, reproduce (training under the default `hrl` preset, then evaluating
/// only, then training ROI-guided under the `fast` preset).
const CLI_CHECKS: &[&[&str]] = &[
    &[
        "train",
        "--config",
        "examples/configs/train_roi_annulus.toml",
        "--steps",
        "8000",
        "--out",
        "target/xtask-smoke/annulus",
        "--eval-episodes",
        "8",
    ],
    &[
        "eval",
        "--policy",
        "target/xtask-smoke/annulus/checkpoint",
        "--episodes",
        "8",
        "--json",
        "target/xtask-smoke/annulus/eval.json",
    ],
    &[
        "train",
        "--preset",
        "hrl",
        "--scheme",
        "roi",
        "--layout",
        "3",
        "--steps",
        "8000",
        "--out",
        "target/xtask-smoke/hrl",
        "--eval-episodes",
        "8",
    ],
    &[
        "export",
        "--checkpoint",
        "target/xtask-smoke/annulus/checkpoint",
        "--out",
        "target/xtask-smoke/annulus-policy",
    ],
    &[
        "eval",
        "--policy",
        "target/xtask-smoke/annulus-policy",
        "--episodes",
        "8",
    ],
    &[
        "eval",
        "--policy",
        "results/checkpoints/roi-layout3",
        "--episodes",
        "8",
        "--random-roi",
        "--settings",
        "examples/configs/mpc_w_obs_1000.toml",
    ],
    &[
        "render",
        "--policy",
        "target/xtask-smoke/annulus/checkpoint",
        "--out",
        "target/xtask-smoke/render",
    ],
    &[
        "reproduce",
        "--steps",
        "8000",
        "--episodes",
        "8",
        "--layouts",
        "3",
        "--out",
        "target/xtask-smoke/reproduce",
    ],
    &[
        "reproduce",
        "--evaluate-only",
        "--episodes",
        "8",
        "--out",
        "target/xtask-smoke/reproduce",
    ],
    &[
        "reproduce",
        "--preset",
        "fast",
        "--schemes",
        "roi",
        "--layouts",
        "2",
        "--steps",
        "8000",
        "--episodes",
        "8",
        "--out",
        "target/xtask-smoke/reproduce-fast",
    ],
];

/// The cargo argument lists of [`RELEASE_TESTS`] then [`CLI_CHECKS`], in order.
fn release_checks() -> Vec<Vec<OsString>> {
    let cli_args = |check: &[&str]| check.iter().map(OsString::from).collect::<Vec<_>>();
    RELEASE_TESTS
        .iter()
        .map(|check| with_extra(check, &[]))
        .chain(
            CLI_CHECKS
                .iter()
                .map(|check| with_extra(CLI, &cli_args(check))),
        )
        .collect()
}

/// `base` followed by `extra`, as owned arguments.
fn with_extra(base: &[&str], extra: &[OsString]) -> Vec<OsString> {
    base.iter()
        .map(OsString::from)
        .chain(extra.iter().cloned())
        .collect()
}

/// What the command line asks for.
#[derive(Debug, PartialEq, Eq)]
enum Invocation {
    /// Print the usage message and succeed.
    Help,
    /// Run a task with extra arguments for its cargo command.
    Run {
        /// The task.
        task: Task,
        /// Arguments appended verbatim to the task's (last) cargo command.
        extra: Vec<OsString>,
    },
}

/// Parses the command line (without the program name); the error is a one-line message.
fn parse(args: impl IntoIterator<Item = OsString>) -> Result<Invocation, String> {
    let mut args = args.into_iter();
    let Some(first) = args.next() else {
        return Err("no task given".to_owned());
    };
    let name = first.to_string_lossy();
    if matches!(name.as_ref(), "help" | "-h" | "--help") {
        return Ok(Invocation::Help);
    }
    let task = Task::from_name(&name).ok_or_else(|| format!("unknown task `{name}`"))?;
    let extra: Vec<OsString> = args.collect();
    if extra
        .first()
        .is_some_and(|arg| arg == "-h" || arg == "--help")
    {
        return Ok(Invocation::Help);
    }
    if !task.takes_args() && !extra.is_empty() {
        return Err(format!(
            "`{}` takes no arguments, got `{}`",
            task.name(),
            display_args(&extra)
        ));
    }
    Ok(Invocation::Run { task, extra })
}

/// Arguments joined by spaces for display (lossy for non-UTF-8 arguments).
fn display_args(args: &[OsString]) -> String {
    args.iter()
        .map(|arg| arg.to_string_lossy())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The exit code for a failed child: its own code where it fits in a byte, else 1.
fn failure_code(code: Option<i32>) -> u8 {
    code.and_then(|code| u8::try_from(code).ok())
        .filter(|&code| code != 0)
        .unwrap_or(1)
}

/// Runs the steps of `task` in order, stopping at the first failure.
fn run(toolchain: &Toolchain, task: Task, extra: &[OsString]) -> ExitCode {
    let steps = task.steps(extra);
    let total = steps.len();
    // The CLI checks write fresh runs (`train` refuses a folder that holds one).
    let smoke = toolchain.root().join(SMOKE_DIR);
    if steps
        .iter()
        .flatten()
        .any(|arg| arg.to_str().is_some_and(|arg| arg.starts_with(SMOKE_DIR)))
        && let Err(error) = std::fs::remove_dir_all(&smoke)
        && error.kind() != std::io::ErrorKind::NotFound
    {
        eprintln!(
            "xtask {}: error: could not clear {}: {error}",
            task.name(),
            smoke.display()
        );
        return ExitCode::FAILURE;
    }
    for (index, args) in steps.iter().enumerate() {
        let shown = format!("cargo {}", display_args(args));
        let env: String = toolchain
            .env()
            .iter()
            .map(|(key, value)| format!("{}={} ", key.to_string_lossy(), value.to_string_lossy()))
            .collect();
        eprintln!(
            "xtask {} [{}/{total}]: {env}{shown}    (in {})",
            task.name(),
            index + 1,
            toolchain.root().display()
        );
        let status = match toolchain.cargo(args).status() {
            Ok(status) => status,
            Err(error) => {
                eprintln!(
                    "xtask {}: error: could not start `{shown}`: {error}",
                    task.name()
                );
                return ExitCode::FAILURE;
            }
        };
        if !status.success() {
            let code = failure_code(status.code());
            eprintln!(
                "xtask {}: error: `{shown}` failed ({status}); stopped at step {}/{total}",
                task.name(),
                index + 1
            );
            return ExitCode::from(code);
        }
    }
    eprintln!("xtask {}: all {total} step(s) succeeded", task.name());
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    match parse(std::env::args_os().skip(1)) {
        Ok(Invocation::Help) => {
            println!("{USAGE}");
            ExitCode::SUCCESS
        }
        Ok(Invocation::Run { task, extra }) => {
            match Toolchain::discover().and_then(Toolchain::with_libtorch) {
                Ok(toolchain) => run(&toolchain, task, &extra),
                Err(error) => {
                    eprintln!("xtask: error: {error}");
                    ExitCode::FAILURE
                }
            }
        }
        Err(error) => {
            eprintln!("xtask: error: {error}\n\n{USAGE}");
            ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(list: &[&str]) -> Vec<OsString> {
        list.iter().map(OsString::from).collect()
    }

    #[test]
    fn help_flags_print_usage() {
        for flag in ["help", "-h", "--help"] {
            assert_eq!(parse(args(&[flag])), Ok(Invocation::Help));
        }
        assert_eq!(parse(args(&["test", "--help"])), Ok(Invocation::Help));
    }

    #[test]
    fn missing_or_unknown_task_is_an_error() {
        assert!(parse(args(&[])).is_err());
        let error = parse(args(&["bogus"]));
        assert_eq!(error, Err("unknown task `bogus`".to_owned()));
        assert!(parse(args(&["ci", "--release"])).is_err());
    }

    #[test]
    fn extra_args_pass_through_verbatim() {
        let parsed = parse(args(&["test", "-p", "hrl-core", "--", "--nocapture"]));
        let Ok(Invocation::Run { task, extra }) = parsed else {
            panic!("expected a task, got {parsed:?}");
        };
        assert_eq!(task, Task::Test);
        assert_eq!(
            task.steps(&extra),
            vec![args(&[
                "test",
                "--workspace",
                "--release",
                "-p",
                "hrl-core",
                "--",
                "--nocapture"
            ]),]
        );
        // `demo -- --help` reaches the example, not xtask's usage.
        assert!(matches!(
            parse(args(&["demo", "--", "--help"])),
            Ok(Invocation::Run {
                task: Task::Demo,
                ..
            })
        ));
    }

    #[test]
    fn ci_runs_fmt_clippy_doc_then_test() {
        assert_eq!(
            Task::Ci.steps(&[]),
            vec![
                args(&["fmt", "--all", "--", "--check"]),
                args(&[
                    "clippy",
                    "--workspace",
                    "--all-targets",
                    "--",
                    "-D",
                    "warnings"
                ]),
                args(&["doc", "--workspace", "--no-deps"]),
                args(&["test", "--workspace", "--release"]),
            ]
            .into_iter()
            .chain(release_checks())
            .chain(mpirun_on_path().then(mpi_equivalence))
            .collect::<Vec<_>>()
        );
        let test = Task::Test.steps(&[]);
        assert_eq!(test.len(), 1 + RELEASE_TESTS.len() + CLI_CHECKS.len());
        assert!(
            test.iter()
                .any(|step| step.contains(&OsString::from("predator_prey_training"))),
            "the training test runs in release"
        );
        assert_eq!(
            test.last().map(|step| step[..CLI.len()].to_vec()),
            Some(args(CLI)),
            "the CLI checks run the predator_prey example"
        );
        assert_eq!(
            test[1 + RELEASE_TESTS.len()][..CLI.len() + 3],
            args(&[
                "run",
                "--release",
                "--example",
                "predator_prey",
                "--",
                "train",
                "--config",
                "examples/configs/train_roi_annulus.toml"
            ])[..],
        );
        assert_eq!(
            Task::Demo.steps(&[]),
            vec![args(&["run", "--release", "--example", "predator_prey"])]
        );
    }

    #[test]
    fn failure_code_is_never_zero() {
        assert_eq!(failure_code(Some(101)), 101);
        assert_eq!(failure_code(Some(0)), 1);
        assert_eq!(failure_code(Some(256)), 1);
        assert_eq!(failure_code(None), 1);
    }
}
