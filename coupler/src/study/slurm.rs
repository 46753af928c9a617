//! The Slurm executor: the designs not done become one job array (`sbatch`), one task per
//! design, each task the same process the local executor starts (`valsalva study FILE --out
//! DIR --design $SLURM_ARRAY_TASK_ID`), so that the results land in the same
//! `designs/design-NNN/result.json` and the same table gathers them.
//!
//! ```toml
//! [slurm]                      # in the study file; every entry optional
//! cpus_per_task = 2            # the fluid's threads (RAYON_NUM_THREADS is set to it)
//! mem = "4G"                   # per design
//! time = "02:00:00"            # per design
//! partition = "compute"
//! max_parallel = 36            # the array's %N: tasks running at once
//! extra = ["--account=valves"] # further sbatch options, as given
//! ```
//!
//! `valsalva study FILE --out DIR --executor slurm` writes `DIR/slurm/study.sbatch` (kept:
//! what was submitted), submits it and, with `--wait`, waits for the array to end and writes
//! the table; without, it returns with the job id, and `valsalva study FILE --out DIR
//! --collect` writes the table later. A task that ends without a result (killed by Slurm for
//! its time or memory) leaves its design not done, with the task's log in
//! `DIR/slurm/design-NNN.out`.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

use super::Study;
use super::space::DesignPoint;
use crate::CouplerError;

/// `[slurm]` of a study file.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmSpec {
    /// CPUs per design.
    pub cpus_per_task: usize,
    /// Memory per design (sbatch's `--mem`).
    pub mem: String,
    /// Time limit per design (sbatch's `--time`).
    pub time: String,
    /// The partition (default: the cluster's).
    pub partition: Option<String>,
    /// Tasks at once (the array's `%N`; default: no limit).
    pub max_parallel: Option<usize>,
    /// Further sbatch options.
    pub extra: Vec<String>,
}

impl Default for SlurmSpec {
    fn default() -> Self {
        Self {
            cpus_per_task: 2,
            mem: "4G".into(),
            time: "02:00:00".into(),
            partition: None,
            max_parallel: None,
            extra: Vec::new(),
        }
    }
}

/// The array's index list, runs collapsed: `0-3,7,9-10`.
pub fn array_indices(ids: &[usize]) -> String {
    let mut ids = ids.to_vec();
    ids.sort_unstable();
    ids.dedup();
    let mut parts = Vec::new();
    let mut k = 0;
    while k < ids.len() {
        let start = ids[k];
        while k + 1 < ids.len() && ids[k + 1] == ids[k] + 1 {
            k += 1;
        }
        parts.push(if ids[k] == start {
            start.to_string()
        } else {
            format!("{start}-{}", ids[k])
        });
        k += 1;
    }
    parts.join(",")
}

/// Single-quotes `s` for the shell.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The batch script of the array of `designs` (absolute paths throughout: a task may start
/// in another directory).
pub fn script(
    study: &Study,
    out: &Path,
    designs: &[DesignPoint],
    exe: &Path,
    bin_dir: Option<&Path>,
) -> String {
    let spec = &study.slurm;
    let ids: Vec<usize> = designs.iter().map(|d| d.id).collect();
    let logs = out.join("slurm");
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name=valsalva-{}\n", study.info.name);
    let limit = spec.max_parallel.map_or(String::new(), |n| format!("%{n}"));
    s += &format!("#SBATCH --array={}{limit}\n", array_indices(&ids));
    s += &format!("#SBATCH --cpus-per-task={}\n", spec.cpus_per_task);
    s += &format!("#SBATCH --mem={}\n", spec.mem);
    s += &format!("#SBATCH --time={}\n", spec.time);
    s += &format!("#SBATCH --output={}/design-%3a.out\n", logs.display());
    if let Some(p) = &spec.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    for e in &spec.extra {
        s += &format!("#SBATCH {e}\n");
    }
    s += "# One design per task: the same process as the local executor's.\n";
    s += "export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}\n";
    let bins = bin_dir.map_or(String::new(), |b| {
        format!(" --bin-dir {}", quote(&absolute(b).display().to_string()))
    });
    s += &format!(
        "exec {} study {} --out {} --design \"$SLURM_ARRAY_TASK_ID\"{bins}\n",
        quote(&exe.display().to_string()),
        quote(&study.file.display().to_string()),
        quote(&out.display().to_string())
    );
    s
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Submits the designs of `study` not done to Slurm as one array; with `wait`, waits for it
/// to end (`sbatch --wait`). Returns the job id, or `None` when every design is done.
///
/// # Errors
/// [`CouplerError::Spawn`] when `sbatch` cannot be run or refuses the script (its message);
/// output errors.
pub fn submit(
    study: &Study,
    out: &Path,
    todo: &[DesignPoint],
    exe: &Path,
    bin_dir: Option<&Path>,
    wait: bool,
) -> Result<Option<String>, CouplerError> {
    if todo.is_empty() {
        return Ok(None);
    }
    let out = absolute(out);
    let mut study = study.clone();
    study.file = absolute(&study.file);
    let dir = out.join("slurm");
    let io = |p: &Path, e: std::io::Error| CouplerError::Output {
        path: p.display().to_string(),
        detail: e.to_string(),
    };
    std::fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
    for d in todo {
        let dd = study.design_dir(&out, d);
        std::fs::create_dir_all(&dd).map_err(|e| io(&dd, e))?;
    }
    let path = dir.join("study.sbatch");
    std::fs::write(&path, script(&study, &out, todo, &absolute(exe), bin_dir))
        .map_err(|e| io(&path, e))?;
    let mut cmd = Command::new("sbatch");
    cmd.arg("--parsable");
    if wait {
        cmd.arg("--wait");
    }
    let o = cmd.arg(&path).output().map_err(|e| CouplerError::Spawn {
        participant: "study (Slurm)".into(),
        program: "sbatch".into(),
        detail: format!("{e} (is Slurm installed? scripts/slurm-localhost.sh sets up one node)"),
    })?;
    let stdout = String::from_utf8_lossy(&o.stdout);
    let job = stdout
        .lines()
        .next()
        .unwrap_or("")
        .split(';')
        .next()
        .unwrap_or("")
        .trim();
    // With --wait, sbatch's exit code is the array's: a failed task is the table's business.
    if job.is_empty() || (!o.status.success() && !wait) {
        return Err(CouplerError::Spawn {
            participant: "study (Slurm)".into(),
            program: "sbatch".into(),
            detail: format!(
                "refused {}: {}",
                path.display(),
                String::from_utf8_lossy(&o.stderr).trim()
            ),
        });
    }
    let job = job.to_owned();
    std::fs::write(dir.join("job"), format!("{job}\n")).map_err(|e| io(&dir.join("job"), e))?;
    Ok(Some(job))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_indices_collapse_runs() {
        assert_eq!(array_indices(&[0, 1, 2, 3, 7, 9, 10]), "0-3,7,9-10");
        assert_eq!(array_indices(&[5]), "5");
        assert_eq!(array_indices(&[4, 2, 3, 3]), "2-4");
    }

    /// The script of the shipped study with its `[slurm]` (one CPU, 2G and 1.5 h a design):
    /// one task per design, the same command as a local design process, absolute paths,
    /// quoted.
    #[test]
    fn the_script_runs_one_design_per_task() {
        let cases = Path::new(env!("CARGO_MANIFEST_DIR")).join("../cases");
        let mut s = Study::load(&cases.join("study/paper-36.toml")).unwrap();
        s.slurm.max_parallel = Some(8);
        s.slurm.extra = vec!["--account=valves".into()];
        let todo: Vec<DesignPoint> = s.designs.iter().filter(|d| d.id != 5).cloned().collect();
        let t = script(
            &s,
            Path::new("/scratch/it's"),
            &todo,
            Path::new("/opt/valsalva"),
            Some(Path::new("/opt/bin")),
        );
        assert!(t.contains("#SBATCH --array=0-4,6-35%8\n"), "{t}");
        assert!(
            t.contains("#SBATCH --cpus-per-task=1\n#SBATCH --mem=2G\n#SBATCH --time=01:30:00\n"),
            "{t}"
        );
        assert!(
            t.contains("#SBATCH --output=/scratch/it's/slurm/design-%3a.out\n"),
            "{t}"
        );
        assert!(t.contains("#SBATCH --account=valves\n"), "{t}");
        assert!(
            t.contains(
                "--out '/scratch/it'\\''s' --design \"$SLURM_ARRAY_TASK_ID\" --bin-dir '/opt/bin'\n"
            ),
            "{t}"
        );
        assert!(t.starts_with("#!/bin/bash\n") && t.contains("exec '/opt/valsalva' study '"));
    }
}
