//! Where a run's results came from: the coordinator as built (version, git commit, compiler, the
//! physics and regression crates, recorded by `build.rs`) and the machine and command line of a
//! session (read from the operating system where it tells: `/proc` and `/etc/os-release` on Linux).

use std::fs;

use results::{Build, Host, Provenance};

use crate::experiment::checkpoint::program_version;

/// The build facts of this binary.
pub fn build() -> Build {
    Build {
        program: Some(program_version()),
        commit: option_env!("PRECOG_BUILD_COMMIT").map(str::to_string),
        dirty: option_env!("PRECOG_BUILD_DIRTY").map(|d| d == "true"),
        rustc: option_env!("PRECOG_BUILD_RUSTC").map(str::to_string),
        rapier3d: option_env!("PRECOG_BUILD_RAPIER3D").map(str::to_string),
        symbolic_regression: option_env!("PRECOG_BUILD_SYMBOLIC_REGRESSION").map(str::to_string),
        physics: Some(sim_core::PHYSICS.to_string()),
    }
}

/// The machine and command line of this process.
pub fn host() -> Host {
    Host {
        // `args()` panics on an argument that is not UTF-8 (an `--out` path can be anything).
        command_line: redact(std::env::args_os().map(|a| a.to_string_lossy().into_owned())),
        hostname: first_line("/proc/sys/kernel/hostname")
            .or_else(|| first_line("/etc/hostname"))
            .or_else(|| std::env::var("HOSTNAME").ok().filter(|h| !h.is_empty())),
        os: Some(os()),
        cpu: fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| cpu_model(&t)),
        cores: std::thread::available_parallelism().ok().map(usize::from),
    }
}

/// The redaction of secret-bearing flags (`--token`), shared with every reader of a run
/// directory: see [`results::redact`].
pub use results::redact::{SECRET_FLAGS, redact};

/// Both, for this process.
pub fn current() -> Provenance {
    Provenance {
        build: build(),
        host: host(),
    }
}

fn first_line(path: &str) -> Option<String> {
    let text = fs::read_to_string(path).ok()?;
    let line = text.lines().next()?.trim();
    (!line.is_empty()).then(|| line.to_string())
}

/// `Debian GNU/Linux 12 (bookworm), linux 6.1.0 x86_64`: the distribution where
/// `/etc/os-release` names it, the kernel release where `/proc` gives it.
fn os() -> String {
    let mut parts = Vec::new();
    if let Some(name) = fs::read_to_string("/etc/os-release")
        .ok()
        .and_then(|t| pretty_name(&t))
    {
        parts.push(name);
    }
    let mut kernel = std::env::consts::OS.to_string();
    if let Some(release) = first_line("/proc/sys/kernel/osrelease") {
        kernel = format!("{kernel} {release}");
    }
    parts.push(format!("{kernel} {}", std::env::consts::ARCH));
    parts.join(", ")
}

/// `PRETTY_NAME` of an `os-release` file.
fn pretty_name(text: &str) -> Option<String> {
    text.lines()
        .find_map(|l| l.strip_prefix("PRETTY_NAME="))
        .map(|v| v.trim().trim_matches('"').to_string())
        .filter(|v| !v.is_empty())
}

/// The first `model name` of `/proc/cpuinfo` (x86), else its `Model` or `CPU part` line (Arm).
fn cpu_model(cpuinfo: &str) -> Option<String> {
    ["model name", "Model", "Hardware"].iter().find_map(|key| {
        cpuinfo.lines().find_map(|l| {
            let (k, v) = l.split_once(':')?;
            (k.trim() == *key && !v.trim().is_empty()).then(|| v.trim().to_string())
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_are_redacted_from_the_command_line() {
        let args = [
            "coordinator",
            "--token",
            "s3cret",
            "--token=s3cret",
            "--seed",
            "1",
        ];
        let out = redact(args.iter().map(|s| s.to_string()));
        assert_eq!(
            out,
            [
                "coordinator",
                "--token",
                "(redacted)",
                "--token=(redacted)",
                "--seed",
                "1"
            ]
        );
    }

    #[test]
    fn parses_cpuinfo_and_os_release() {
        let cpu = "processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Intel(R) Xeon(R) CPU @ 2.20GHz\n";
        assert_eq!(
            cpu_model(cpu).as_deref(),
            Some("Intel(R) Xeon(R) CPU @ 2.20GHz")
        );
        assert_eq!(cpu_model("processor : 0\n"), None);
        let release = "NAME=\"Debian GNU/Linux\"\nPRETTY_NAME=\"Debian GNU/Linux 12 (bookworm)\"\n";
        assert_eq!(
            pretty_name(release).as_deref(),
            Some("Debian GNU/Linux 12 (bookworm)")
        );
    }

    #[test]
    fn the_build_facts_come_from_the_build_script() {
        let b = build();
        assert_eq!(b.program, Some(program_version()));
        // Cargo.lock and rustc are always there when cargo builds this crate.
        for v in [&b.rapier3d, &b.symbolic_regression] {
            let v = v.as_deref().expect("read from Cargo.lock");
            assert!(v.split('.').all(|p| !p.is_empty()), "{v}");
        }
        assert!(b.rustc.as_deref().is_some_and(|r| r.starts_with("rustc ")));
        let h = host();
        assert!(!h.command_line.is_empty());
        assert!(h.cores.is_some_and(|c| c > 0));
    }
}
