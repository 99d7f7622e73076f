//! A real one-node Slurm cluster on localhost (Debian's `slurm-wlm` and `munge`), started and
//! stopped by the test itself: the Mini scan as a 4-task job array plus a dependent merge job,
//! whose outputs must equal the unsharded scan's (grid cell for cell, images, optima).
//!
//! Without Slurm (or not as root) the test prints a notice and passes, unless
//! `DRIVESPACE_REQUIRE_SLURM=1` (CI sets it, and `.ci/run` installs the packages).

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn which(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/sbin"), PathBuf::from("/sbin")])
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

fn sh(cmd: &str) -> (bool, String) {
    let o = Command::new("bash").arg("-c").arg(cmd).output().expect("bash");
    (o.status.success(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
}

fn pid_of(file: &Path) -> Option<i32> {
    std::fs::read_to_string(file).ok()?.trim().parse().ok()
}

fn stop(pid: i32) {
    // SAFETY: kill(2) on a pid this test started (read from its own pid file).
    unsafe {
        libc::kill(pid, libc::SIGTERM);
    }
    let t0 = Instant::now();
    while Path::new(&format!("/proc/{pid}")).exists() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// munged (when not already running) and the two Slurm daemons; stopped on drop, by the pids
/// they wrote, and nothing broader.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    munged: Option<i32>,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for f in ["slurmd.pid", "slurmctld.pid"] {
            if let Some(p) = pid_of(&self.dir.join(f)) {
                stop(p);
            }
        }
        if let Some(p) = self.munged {
            stop(p);
        }
    }
}

impl Cluster {
    fn start(dir: &Path) -> Result<Cluster, String> {
        // munge: a key, its folders, the daemon (reused when one already answers).
        let (ok, _) = sh("munge -n | unmunge");
        let mut munged = None;
        if !ok {
            let (ok, out) = sh("set -e; mkdir -p /etc/munge /run/munge /var/log/munge /var/lib/munge; \
                 [ -s /etc/munge/munge.key ] || mungekey --create --keyfile=/etc/munge/munge.key; \
                 chown munge:munge /etc/munge/munge.key /run/munge /var/log/munge /var/lib/munge /etc/munge; \
                 chmod 400 /etc/munge/munge.key; chmod 700 /etc/munge; \
                 runuser -u munge -- munged --force");
            if !ok {
                return Err(format!("munged did not start: {out}"));
            }
            munged = pid_of(Path::new("/run/munge/munged.pid"));
            let (ok, out) = sh("munge -n | unmunge");
            if !ok {
                return Err(format!("munge does not authenticate: {out}"));
            }
        }
        let host = sh("hostname -s").1.trim().to_string();
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        // The node's memory as Slurm should see it: MemTotal less a tenth, in MB (the
        // deployment file asks for 4 GB per task and 8 GB for the merge).
        let mem_mb = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|m| m.lines().find(|l| l.starts_with("MemTotal:")).map(str::to_string))
            .and_then(|l| l.split_whitespace().nth(1).and_then(|k| k.parse::<u64>().ok()))
            .map_or(8192, |kb| kb / 1024 * 9 / 10);
        let d = dir.display();
        let conf = dir.join("slurm.conf");
        for sub in ["state", "spool"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| e.to_string())?;
        }
        let text = format!(
            "ClusterName=drivespace-test\nSlurmctldHost={host}\nSlurmUser=root\nSlurmdUser=root\n\
             AuthType=auth/munge\nSlurmctldPort=16817\nSlurmdPort=16818\n\
             StateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
             SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
             SlurmctldLogFile={d}/slurmctld.log\nSlurmdLogFile={d}/slurmd.log\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nSelectType=select/cons_tres\n\
             ReturnToService=2\nMpiDefault=none\nJobAcctGatherType=jobacct_gather/none\n\
             NodeName={host} CPUs={cpus} RealMemory={mem_mb} State=UNKNOWN\n\
             PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP\n"
        );
        std::fs::write(&conf, text).map_err(|e| e.to_string())?;
        let cluster = Cluster { dir: dir.to_path_buf(), conf: conf.clone(), munged };
        for daemon in ["slurmctld", "slurmd"] {
            let (ok, out) = sh(&format!("{daemon} -f {}", conf.display()));
            if !ok {
                let log = std::fs::read_to_string(dir.join(format!("{daemon}.log"))).unwrap_or_default();
                return Err(format!("{daemon} did not start: {out}\n{log}"));
            }
            std::thread::sleep(Duration::from_millis(500));
        }
        // The node comes up idle after a few seconds.
        let t0 = Instant::now();
        loop {
            let (_, state) = sh(&format!("SLURM_CONF={} sinfo -h -o %T", conf.display()));
            if state.trim() == "idle" {
                break;
            }
            if t0.elapsed() > Duration::from_secs(60) {
                return Err(format!("the node did not come up idle: {state}"));
            }
            std::thread::sleep(Duration::from_millis(500));
        }
        Ok(cluster)
    }

    fn sbatch(&self, args: &str) -> (bool, String) {
        sh(&format!("SLURM_CONF={} sbatch --parsable {args}", self.conf.display()))
    }
}

#[test]
fn a_slurm_job_array_and_merge_reproduce_the_unsharded_scan() {
    let required = std::env::var("DRIVESPACE_REQUIRE_SLURM").as_deref() == Ok("1");
    let missing: Vec<&str> = ["slurmctld", "slurmd", "sbatch", "sinfo", "munged", "munge"]
        .into_iter()
        .filter(|c| which(c).is_none())
        .collect();
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    if !missing.is_empty() || !root {
        let why = if root { format!("missing {}", missing.join(", ")) } else { "not root".to_string() };
        assert!(!required, "DRIVESPACE_REQUIRE_SLURM=1 but Slurm cannot run here: {why}");
        eprintln!("notice: the Slurm test is skipped ({why}; install slurm-wlm and munge, run as root)");
        return;
    }
    let dir = common::tmp("slurm");
    let cluster = Cluster::start(&dir).unwrap_or_else(|e| panic!("{e}"));
    let bin = env!("CARGO_BIN_EXE_drivespace");
    let repo = common::repo("");
    let out = dir.join("out");
    // The shipped deployment file, as a user submits it: a 4-task array whose first task
    // submits the merge job with a dependency on the array.
    let (ok, id) = cluster.sbatch(&format!(
        "--wait --array=0-3 --chdir={repo} --output={d}/task-%a.log \
         --export=ALL,SCAN=scans/mini-cooper-se.toml,OUT={out},DRIVESPACE={bin},BACKEND=cpu,LOGDIR={d} \
         {repo}/deploy/slurm/scan-array.sbatch",
        repo = repo.display(),
        d = dir.display(),
        out = out.display(),
    ));
    let logs = || -> String {
        std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().ends_with(".log"))
            .map(|e| format!("--- {}\n{}", e.path().display(), std::fs::read_to_string(e.path()).unwrap_or_default()))
            .collect()
    };
    assert!(ok, "sbatch array: {id}\n{}", logs());
    // The merge job runs after the array: wait until the queue is empty.
    let t0 = Instant::now();
    loop {
        let (_, q) = sh(&format!("SLURM_CONF={} squeue -h", cluster.conf.display()));
        if q.trim().is_empty() {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "jobs still queued: {q}\n{}", logs());
        std::thread::sleep(Duration::from_millis(500));
    }
    assert!(out.join("summary.json").exists(), "the merge job wrote no summary\n{}", logs());
    for i in 0..4 {
        let log = std::fs::read_to_string(dir.join(format!("task-{i}.log"))).unwrap_or_default();
        assert!(log.contains(&format!("shard {i} of 4")), "task {i}: {log}");
    }
    // The same scan unsharded, then the outputs side by side.
    let whole = dir.join("whole");
    let o = common::bin()
        .args(["scan", "scans/mini-cooper-se.toml", "--backend", "cpu", "--out"])
        .arg(&whole)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["grid.csv", "grid.parquet", "heatmap_j1.png", "heatmap_j3.png", "pareto_t100_s_p_n_w.png"] {
        assert_eq!(std::fs::read(out.join(f)).unwrap(), std::fs::read(whole.join(f)).unwrap(), "{f} differs");
    }
    let optima = |d: &Path| {
        let s: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap();
        s["objectives"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v["best"]["x"].clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(optima(&out), optima(&whole));
    drop(cluster);
}
