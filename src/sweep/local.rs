//! Local runner: `jobs` child processes at a time, each `EXE run OUT/<id>/pipeline.toml --out
//! OUT/<id> --quiet` with stdout and stderr in `OUT/<id>/run.log` and RAYON_NUM_THREADS set so
//! that jobs x threads stays within the cores. Finished runs are skipped.

use super::spec::Sweep;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Instant;

/// How to run a sweep locally.
#[derive(Debug, Clone)]
pub struct LocalOptions {
    /// Runs at a time; clamped to [1, cores].
    pub jobs: usize,
    /// The executable to call as `EXE run ...` (normally `std::env::current_exe()`).
    pub exe: PathBuf,
    /// Cores to share among the jobs (default: `available_parallelism`).
    pub cores: Option<usize>,
}

/// What happened to one run.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Already finished before this call.
    Skipped,
    Finished {
        seconds: f64,
    },
    /// Exit code (None if killed by a signal) and the run's log.
    Failed {
        code: Option<i32>,
        log: PathBuf,
        reason: String,
    },
}

/// Per-run outcomes, in run order.
#[derive(Debug, Clone)]
pub struct LocalSummary {
    pub outcomes: Vec<(String, Outcome)>,
    pub jobs: usize,
    pub threads_per_run: usize,
}

impl LocalSummary {
    /// The runs that failed, with their logs.
    pub fn failed(&self) -> Vec<(&str, &Outcome)> {
        self.outcomes
            .iter()
            .filter(|(_, o)| matches!(o, Outcome::Failed { .. }))
            .map(|(id, o)| (id.as_str(), o))
            .collect()
    }
}

/// Jobs and threads per job for `jobs` requested on `cores` cores: jobs x threads <= cores.
pub fn share_cores(jobs: usize, cores: usize) -> (usize, usize) {
    let cores = cores.max(1);
    let jobs = jobs.clamp(1, cores);
    (jobs, cores / jobs)
}

/// Run every unfinished run of `sweep` under `out` (whose layout must be written). `progress`
/// receives one line per event (started, finished in X s, failed ... see LOG).
pub fn run_local(
    sweep: &Sweep,
    out: &Path,
    opts: &LocalOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<LocalSummary> {
    let cores = opts
        .cores
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let (jobs, threads) = share_cores(opts.jobs, cores);
    let total = sweep.runs.len();
    let mut outcomes: Vec<Option<Outcome>> = vec![None; total];
    let mut queue = Vec::new();
    for r in &sweep.runs {
        if super::is_finished(&out.join(&r.id)) {
            outcomes[r.index] = Some(Outcome::Skipped);
        } else {
            queue.push(r.index);
        }
    }
    progress(&format!(
        "sweep: {} runs, {} finished already, {} to run, {jobs} at a time x {threads} threads",
        total,
        total - queue.len(),
        queue.len()
    ));
    queue.reverse(); // pop() takes them in run order
    let queue = Arc::new(Mutex::new(queue));
    let (tx, rx) = mpsc::channel::<Event>();
    let workers: Vec<_> = (0..jobs.min(total.max(1)))
        .map(|_| {
            let queue = Arc::clone(&queue);
            let tx = tx.clone();
            let exe = opts.exe.clone();
            let out = out.to_path_buf();
            let ids: Vec<String> = sweep.runs.iter().map(|r| r.id.clone()).collect();
            std::thread::spawn(move || {
                loop {
                    let next = queue.lock().map(|mut q| q.pop()).unwrap_or(None);
                    let Some(index) = next else { break };
                    let dir = out.join(&ids[index]);
                    // Another sweep or a run by hand may have finished it since the start.
                    if super::is_finished(&dir) {
                        let _ = tx.send(Event::Done(index, Outcome::Skipped));
                        continue;
                    }
                    let _ = tx.send(Event::Started(index));
                    let t0 = Instant::now();
                    let outcome = run_one(&exe, &dir, threads);
                    let outcome = match outcome {
                        Ok(()) => Outcome::Finished {
                            seconds: t0.elapsed().as_secs_f64(),
                        },
                        Err(o) => o,
                    };
                    let _ = tx.send(Event::Done(index, outcome));
                }
            })
        })
        .collect();
    drop(tx);
    let mut done = 0;
    let todo = outcomes.iter().filter(|o| o.is_none()).count();
    for ev in rx {
        match ev {
            Event::Started(i) => {
                progress(&format!("[{}/{total}] {} started", i + 1, sweep.runs[i].id))
            }
            Event::Done(i, o) => {
                done += 1;
                let id = &sweep.runs[i].id;
                progress(&match &o {
                    Outcome::Finished { seconds } => {
                        format!(
                            "[{}/{total}] {id} finished in {seconds:.1} s ({done}/{todo} done)",
                            i + 1
                        )
                    }
                    Outcome::Failed { log, reason, .. } => format!(
                        "[{}/{total}] {id} failed: {reason}; see {}",
                        i + 1,
                        log.display()
                    ),
                    Outcome::Skipped => format!("[{}/{total}] {id} skipped", i + 1),
                });
                outcomes[i] = Some(o);
            }
        }
    }
    for w in workers {
        w.join()
            .map_err(|_| Error::Other("sweep: a runner thread panicked".into()))?;
    }
    Ok(LocalSummary {
        outcomes: sweep
            .runs
            .iter()
            .zip(outcomes)
            .map(|(r, o)| {
                (
                    r.id.clone(),
                    o.unwrap_or(Outcome::Failed {
                        code: None,
                        log: out.join(&r.id).join(super::RUN_LOG),
                        reason: "never ran".into(),
                    }),
                )
            })
            .collect(),
        jobs,
        threads_per_run: threads,
    })
}

enum Event {
    Started(usize),
    Done(usize, Outcome),
}

fn run_one(exe: &Path, dir: &Path, threads: usize) -> std::result::Result<(), Outcome> {
    let log = dir.join(super::RUN_LOG);
    let fail = |code, reason: String| Outcome::Failed {
        code,
        log: log.clone(),
        reason,
    };
    let file = std::fs::File::create(&log)
        .map_err(|e| fail(None, format!("cannot create the log: {e}")))?;
    let file2 = file
        .try_clone()
        .map_err(|e| fail(None, format!("cannot share the log: {e}")))?;
    let status = Command::new(exe)
        .arg("run")
        .arg(dir.join(super::PIPELINE_TOML))
        .arg("--out")
        .arg(dir)
        .arg("--quiet")
        .env("RAYON_NUM_THREADS", threads.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::from(file))
        .stderr(Stdio::from(file2))
        .status()
        .map_err(|e| fail(None, format!("cannot start {}: {e}", exe.display())))?;
    if !status.success() {
        let reason = match status.code() {
            Some(c) => format!("exit code {c}"),
            None => "killed by a signal".into(),
        };
        return Err(fail(status.code(), reason));
    }
    if !super::is_finished(dir) {
        return Err(fail(
            Some(0),
            "exit code 0 but run.mcap or a parsable report.json is missing".into(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cores_are_shared_not_oversubscribed() {
        assert_eq!(share_cores(1, 8), (1, 8));
        assert_eq!(share_cores(2, 8), (2, 4));
        assert_eq!(share_cores(3, 8), (3, 2));
        assert_eq!(share_cores(4, 2), (2, 1));
        assert_eq!(share_cores(0, 2), (1, 2));
        for j in 1..10 {
            for c in 1..10 {
                let (jj, t) = share_cores(j, c);
                assert!(jj * t <= c && t >= 1 && jj >= 1);
            }
        }
    }
}
