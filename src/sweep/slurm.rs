//! Slurm job arrays: OUT/sweep.sbatch with one array task per unfinished run. Task i reads
//! line i+1 of OUT/runs.txt (the run ids in runs.json order), `cd`s into `OUT/<id>`, sends its
//! own output to `OUT/<id>/slurm-%A_%a.out` and runs the same command as the local runner,
//! with the run's output also in `OUT/<id>/run.log`. With `[slurm] ntasks` above 1 each array
//! task holds that many tasks and launches its run with `srun` (one run over several MPI
//! processes); with one task the run is the bare command, as in a local sweep.

use super::spec::Sweep;
use crate::error::{Error, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The sbatch file name inside OUT.
pub const SBATCH_FILE: &str = "sweep.sbatch";

/// A written job script.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmScript {
    pub path: PathBuf,
    /// Array indices (positions in runs.json) it covers.
    pub indices: Vec<usize>,
}

/// Compress sorted indices to Slurm's array syntax: `0-3,5,7-9`.
pub fn array_spec(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        let mut end = start;
        while i + 1 < indices.len() && indices[i + 1] == end + 1 {
            i += 1;
            end = indices[i];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    parts.join(",")
}

/// Single-quote for bash.
fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The job script text. `out` must be absolute (tasks start in the submit directory, which
/// may differ); `exe` is an absolute path or a name looked up on PATH.
pub fn sbatch_script(sweep: &Sweep, out: &Path, indices: &[usize], exe: &str) -> String {
    let c = &sweep.slurm;
    let cpus = c.cpus_per_task.unwrap_or(1);
    let ntasks = c.tasks_per_run();
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "# Written by `itzdem sweep --slurm` from {}.",
        sweep.source.display()
    );
    let _ = writeln!(
        s,
        "# Submit with: sbatch {}",
        out.join(SBATCH_FILE).display()
    );
    let _ = writeln!(s, "#SBATCH --job-name=itzdem-sweep");
    let _ = writeln!(s, "#SBATCH --array={}", array_spec(indices));
    let _ = writeln!(s, "#SBATCH --cpus-per-task={cpus}");
    let _ = writeln!(s, "#SBATCH --ntasks={ntasks}");
    if let Some(n) = c.nodes {
        let _ = writeln!(s, "#SBATCH --nodes={n}");
    }
    if let Some(t) = &c.time {
        let _ = writeln!(s, "#SBATCH --time={t}");
    }
    if let Some(p) = &c.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    if let Some(a) = &c.account {
        let _ = writeln!(s, "#SBATCH --account={a}");
    }
    for e in &c.extra_sbatch {
        let _ = writeln!(s, "#SBATCH {e}");
    }
    // Until the task knows its id, its output goes next to runs.json.
    let _ = writeln!(
        s,
        "#SBATCH --output={}",
        out.join("slurm-%A_%a.out").display()
    );
    s.push_str("set -euo pipefail\n");
    for m in &c.modules {
        let _ = writeln!(s, "module load {m}");
    }
    let _ = writeln!(s, "OUT={}", sh_quote(&out.display().to_string()));
    let _ = writeln!(s, "EXE={}", sh_quote(exe));
    s.push_str(
        r#"ID="$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" "$OUT/runs.txt")"
if [ -z "$ID" ]; then
  echo "itzdem sweep: no run at index $SLURM_ARRAY_TASK_ID in $OUT/runs.txt" >&2
  exit 2
fi
cd "$OUT/$ID"
exec >"slurm-${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}.out" 2>&1
early="$OUT/slurm-${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}.out"
[ -s "$early" ] || rm -f "$early"
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"
echo "itzdem sweep: run $ID (task $SLURM_ARRAY_TASK_ID of job $SLURM_ARRAY_JOB_ID) on $(hostname)"
start=$(date +%s)
set +e
"#,
    );
    // srun does not inherit --cpus-per-task from sbatch since Slurm 22.05: name it again.
    if ntasks > 1 {
        let _ = write!(s, "srun --ntasks={ntasks} --cpus-per-task={cpus} ");
    }
    s.push_str(
        r#""$EXE" run "$OUT/$ID/pipeline.toml" --out "$OUT/$ID" --quiet 2>&1 | tee run.log
code=${PIPESTATUS[0]}
set -e
echo "itzdem sweep: run $ID exit code $code after $(( $(date +%s) - start )) s"
exit "$code"
"#,
    );
    s
}

/// Write OUT/sweep.sbatch for the unfinished runs; None when every run is finished.
pub fn write_sbatch(sweep: &Sweep, out: &Path, exe: &str) -> Result<Option<SlurmScript>> {
    let out = std::path::absolute(out).map_err(|e| Error::io(out, e))?;
    let indices = sweep.pending(&out);
    let path = out.join(SBATCH_FILE);
    if indices.is_empty() {
        let _ = std::fs::remove_file(&path);
        return Ok(None);
    }
    let text = sbatch_script(sweep, &out, &indices, exe);
    std::fs::write(&path, text).map_err(|e| Error::io(&path, e))?;
    Ok(Some(SlurmScript { path, indices }))
}

/// `sbatch --parsable SCRIPT`; returns the job id.
pub fn submit(script: &Path) -> Result<String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(script)
        .output()
        .map_err(|e| Error::Other(format!("sbatch: cannot start ({e}); is Slurm installed?")))?;
    if !out.status.success() {
        return Err(Error::Other(format!(
            "sbatch {}: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    // --parsable prints "jobid" or "jobid;cluster".
    let id = text.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(Error::Other(format!("sbatch printed no job id: {text:?}")));
    }
    Ok(id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_ranges() {
        assert_eq!(array_spec(&[0, 1, 2, 3]), "0-3");
        assert_eq!(array_spec(&[0, 1, 2, 3, 5, 7, 8, 9]), "0-3,5,7-9");
        assert_eq!(array_spec(&[4]), "4");
        assert_eq!(array_spec(&[]), "");
    }

    #[test]
    fn quoting() {
        assert_eq!(sh_quote("a b"), "'a b'");
        assert_eq!(sh_quote("it's"), r"'it'\''s'");
    }

    #[test]
    fn script_has_options_and_only_pending_runs() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipelines");
        let sweep = Sweep::from_toml(
            r#"
            base = "small.toml"
            [axes]
            seeds = [1, 2, 3]
            [slurm]
            cpus_per_task = 4
            time = "02:00:00"
            partition = "short"
            account = "proj42"
            extra_sbatch = ["--mem=4G", "--qos=low"]
            modules = ["gcc/13"]
            "#,
            "s.toml",
            &dir,
        )
        .unwrap();
        let out = crate::sweep::tempdir("sbatch");
        sweep.write_layout(&out).unwrap();
        let d0 = out.join(&sweep.runs[0].id);
        std::fs::write(d0.join("run.mcap"), b"x").unwrap();
        std::fs::write(d0.join("report.json"), b"{}").unwrap();
        let s = write_sbatch(&sweep, &out, "/opt/bin/itzdem")
            .unwrap()
            .unwrap();
        assert_eq!(s.indices, [1, 2]);
        let text = std::fs::read_to_string(&s.path).unwrap();
        for line in [
            "#SBATCH --array=1-2",
            "#SBATCH --cpus-per-task=4",
            "#SBATCH --time=02:00:00",
            "#SBATCH --partition=short",
            "#SBATCH --account=proj42",
            "#SBATCH --mem=4G",
            "#SBATCH --qos=low",
            "module load gcc/13",
            "EXE='/opt/bin/itzdem'",
            "\"$EXE\" run \"$OUT/$ID/pipeline.toml\" --out \"$OUT/$ID\" --quiet 2>&1 | tee run.log",
        ] {
            assert!(
                text.lines().any(|l| l == line),
                "missing {line:?} in\n{text}"
            );
        }
        assert!(text.contains(&format!("OUT='{}'", out.display())));
        // #SBATCH lines must precede the first command or sbatch ignores them.
        let lines: Vec<&str> = text.lines().collect();
        let first_cmd = lines.iter().position(|l| l.starts_with("set ")).unwrap();
        let last_sbatch = lines
            .iter()
            .rposition(|l| l.starts_with("#SBATCH"))
            .unwrap();
        assert!(last_sbatch < first_cmd);
        // All finished: no script.
        for r in &sweep.runs[1..] {
            let d = out.join(&r.id);
            std::fs::write(d.join("run.mcap"), b"x").unwrap();
            std::fs::write(d.join("report.json"), b"{}").unwrap();
        }
        assert_eq!(write_sbatch(&sweep, &out, "itzdem").unwrap(), None);
        assert!(!out.join(SBATCH_FILE).exists());
        std::fs::remove_dir_all(&out).unwrap();
    }

    /// A sweep of three seeds with every `[slurm]` key of the one-task script set; `extra` adds
    /// lines to the table.
    fn sweep_with(extra: &str) -> Sweep {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pipelines");
        let text = format!(
            "base = \"small.toml\"\n[axes]\nseeds = [1, 2, 3]\n[slurm]\ncpus_per_task = 4\n\
             time = \"02:00:00\"\npartition = \"short\"\naccount = \"proj42\"\n\
             extra_sbatch = [\"--mem=4G\"]\nmodules = [\"gcc/13\"]\n{extra}"
        );
        Sweep::from_toml(&text, "s.toml", &dir).unwrap()
    }

    /// The one-task script, byte for byte: runs without `ntasks` must not change.
    #[test]
    fn one_task_script_is_pinned() {
        let expected = r#"#!/bin/bash
# Written by `itzdem sweep --slurm` from s.toml.
# Submit with: sbatch /scratch/sw/sweep.sbatch
#SBATCH --job-name=itzdem-sweep
#SBATCH --array=0-2
#SBATCH --cpus-per-task=4
#SBATCH --ntasks=1
#SBATCH --time=02:00:00
#SBATCH --partition=short
#SBATCH --account=proj42
#SBATCH --mem=4G
#SBATCH --output=/scratch/sw/slurm-%A_%a.out
set -euo pipefail
module load gcc/13
OUT='/scratch/sw'
EXE='/opt/bin/itzdem'
ID="$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" "$OUT/runs.txt")"
if [ -z "$ID" ]; then
  echo "itzdem sweep: no run at index $SLURM_ARRAY_TASK_ID in $OUT/runs.txt" >&2
  exit 2
fi
cd "$OUT/$ID"
exec >"slurm-${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}.out" 2>&1
early="$OUT/slurm-${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}.out"
[ -s "$early" ] || rm -f "$early"
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"
echo "itzdem sweep: run $ID (task $SLURM_ARRAY_TASK_ID of job $SLURM_ARRAY_JOB_ID) on $(hostname)"
start=$(date +%s)
set +e
"$EXE" run "$OUT/$ID/pipeline.toml" --out "$OUT/$ID" --quiet 2>&1 | tee run.log
code=${PIPESTATUS[0]}
set -e
echo "itzdem sweep: run $ID exit code $code after $(( $(date +%s) - start )) s"
exit "$code"
"#;
        let out = Path::new("/scratch/sw");
        let script =
            |extra: &str| sbatch_script(&sweep_with(extra), out, &[0, 1, 2], "/opt/bin/itzdem");
        assert_eq!(script(""), expected);
        assert_eq!(script("ntasks = 1\n"), expected);
    }

    /// The lines of `text` that start with `prefix`.
    fn lines_with<'a>(text: &'a str, prefix: &str) -> Vec<&'a str> {
        text.lines().filter(|l| l.starts_with(prefix)).collect()
    }

    /// The line that starts the run, and the script's other lines.
    fn split_launch(text: &str) -> (&str, Vec<&str>) {
        let launch: Vec<&str> = text
            .lines()
            .filter(|l| l.contains(r#" run "$OUT/$ID/pipeline.toml""#))
            .collect();
        assert_eq!(launch.len(), 1, "one launch line expected in\n{text}");
        let rest = text.lines().filter(|l| *l != launch[0]).collect();
        (launch[0], rest)
    }

    #[test]
    fn several_tasks_per_run_launch_with_srun() {
        let out = crate::sweep::tempdir("sbatch-ntasks");
        let sweep = sweep_with("ntasks = 8\nnodes = 2\n");
        sweep.write_layout(&out).unwrap();
        let s = write_sbatch(&sweep, &out, "/opt/bin/itzdem")
            .unwrap()
            .unwrap();
        let text = std::fs::read_to_string(&s.path).unwrap();
        assert_eq!(
            lines_with(&text, "#SBATCH --ntasks"),
            ["#SBATCH --ntasks=8"]
        );
        assert_eq!(lines_with(&text, "#SBATCH --nodes"), ["#SBATCH --nodes=2"]);
        // Per task, not per run.
        assert_eq!(
            lines_with(&text, "#SBATCH --cpus-per-task"),
            ["#SBATCH --cpus-per-task=4"]
        );
        let (launch, rest) = split_launch(&text);
        assert_eq!(
            launch,
            r#"srun --ntasks=8 --cpus-per-task=4 "$EXE" run "$OUT/$ID/pipeline.toml" --out "$OUT/$ID" --quiet 2>&1 | tee run.log"#
        );
        assert!(
            rest.contains(&r#"export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}""#),
            "{text}"
        );
        // Everything else is the one-task script's, in its order.
        let one = sbatch_script(&sweep_with(""), &out, &s.indices, "/opt/bin/itzdem");
        let (one_launch, one_rest) = split_launch(&one);
        assert_eq!(
            format!("srun --ntasks=8 --cpus-per-task=4 {one_launch}"),
            launch
        );
        let without_nodes: Vec<&str> = rest
            .iter()
            .copied()
            .filter(|l| *l != "#SBATCH --nodes=2")
            .map(|l| {
                if l == "#SBATCH --ntasks=8" {
                    "#SBATCH --ntasks=1"
                } else {
                    l
                }
            })
            .collect();
        assert_eq!(without_nodes, one_rest);
        // #SBATCH lines must precede the first command or sbatch ignores them.
        let lines: Vec<&str> = text.lines().collect();
        let first_cmd = lines.iter().position(|l| l.starts_with("set ")).unwrap();
        let last_sbatch = lines
            .iter()
            .rposition(|l| l.starts_with("#SBATCH"))
            .unwrap();
        assert!(last_sbatch < first_cmd);
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn nodes_only_when_set() {
        let out = Path::new("/scratch/sw");
        let script = |extra: &str| sbatch_script(&sweep_with(extra), out, &[0], "itzdem");
        let text = script("ntasks = 3\n");
        assert_eq!(
            lines_with(&text, "#SBATCH --ntasks"),
            ["#SBATCH --ntasks=3"]
        );
        assert!(lines_with(&text, "#SBATCH --nodes").is_empty(), "{text}");
        assert!(
            split_launch(&text)
                .0
                .starts_with("srun --ntasks=3 --cpus-per-task=4 \"$EXE\" run ")
        );
        // One task on the one node asked for: the bare command still.
        let text = script("ntasks = 1\nnodes = 1\n");
        assert_eq!(lines_with(&text, "#SBATCH --nodes"), ["#SBATCH --nodes=1"]);
        assert!(split_launch(&text).0.starts_with("\"$EXE\" run "), "{text}");
        assert!(!text.contains("srun"), "{text}");
    }

    /// Runs the written script with stand-ins for `srun` and the executable: the run gets the
    /// same arguments under srun as without, and the task's exit code is the run's.
    #[cfg(unix)]
    #[test]
    fn written_script_runs_its_run_through_srun() {
        use std::os::unix::fs::PermissionsExt;
        let exec = |path: &Path, body: &str| {
            std::fs::write(path, format!("#!/bin/bash\n{body}")).unwrap();
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).unwrap();
        };
        for (extra, srun_args) in [
            ("", None),
            ("ntasks = 2\n", Some("--ntasks=2 --cpus-per-task=4")),
        ] {
            let out = crate::sweep::tempdir(&format!("sbatch-exec{}", extra.len()));
            let bin = out.join("bin");
            std::fs::create_dir_all(&bin).unwrap();
            // srun: note its options, run the command after them.
            exec(
                &bin.join("srun"),
                "opts=()\nwhile [[ $1 == --* ]]; do opts+=(\"$1\"); shift; done\n\
                 echo \"${opts[*]}\" > srun.args\nexec \"$@\"\n",
            );
            exec(&bin.join("module"), "exit 0\n");
            let exe = out.join("fake-run");
            exec(
                &exe,
                "echo \"$* threads=$RAYON_NUM_THREADS\" > run.args\nexit 3\n",
            );
            let sweep = sweep_with(extra);
            sweep.write_layout(&out).unwrap();
            let s = write_sbatch(&sweep, &out, &exe.display().to_string())
                .unwrap()
                .unwrap();
            let path = std::env::var("PATH").unwrap_or_default();
            let status = std::process::Command::new("bash")
                .arg(&s.path)
                .env("PATH", format!("{}:{path}", bin.display()))
                .env("SLURM_ARRAY_TASK_ID", "1")
                .env("SLURM_ARRAY_JOB_ID", "77")
                .env("SLURM_CPUS_PER_TASK", "4")
                .status()
                .unwrap();
            assert_eq!(status.code(), Some(3), "{extra}");
            let dir = out.join(&sweep.runs[1].id);
            let read = |f: &str| std::fs::read_to_string(dir.join(f)).ok();
            let d = dir.display();
            assert_eq!(
                read("run.args").as_deref(),
                Some(format!("run {d}/pipeline.toml --out {d} --quiet threads=4\n").as_str()),
                "{extra}"
            );
            assert_eq!(read("srun.args"), srun_args.map(|a| format!("{a}\n")));
            let log = read("slurm-77_1.out").unwrap();
            assert!(log.contains("exit code 3"), "{log}");
            std::fs::remove_dir_all(&out).unwrap();
        }
    }
}
