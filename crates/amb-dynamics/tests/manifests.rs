//! The cluster manifests in hil/cluster cannot drift: the SLURM array range
//! matches the shard count its tasks pass, and the Kubernetes Indexed Job's
//! AMB_SHARD_COUNT equals its completions (and the merge Job waits for that
//! many).
use std::path::PathBuf;
use std::process::Command;

fn cluster(file: &str) -> (PathBuf, String) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../hil/cluster")
        .join(file);
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    (p, text)
}

/// The value after `key` on the first line (trimmed) starting with `key`.
fn after<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.lines()
        .map(str::trim)
        .find_map(|l| l.strip_prefix(key))
        .map(|v| v.trim().trim_matches('"'))
}

#[test]
fn sbatch_array_range_matches_its_shard_count() {
    let (path, s) = cluster("sweep.sbatch");
    let range = after(&s, "#SBATCH --array=").expect("#SBATCH --array=");
    let (lo, hi) = range.split_once('-').expect("--array=A-B");
    let (lo, hi): (usize, usize) = (lo.parse().unwrap(), hi.parse().unwrap());
    let shards: usize = after(&s, "SHARDS=").expect("SHARDS=").parse().unwrap();
    assert_eq!(lo, 0, "the array starts at 0 (shard indices are 0-based)");
    assert_eq!(hi - lo + 1, shards, "--array={range} but SHARDS={shards}");
    assert!(s.contains("--shard \"${SLURM_ARRAY_TASK_ID}/${SHARDS}\""));

    // Run it with `echo` as amb: the command each task runs.
    let out = std::env::temp_dir().join(format!("amb-sbatch-{}", std::process::id()));
    let run_as = |args: &[&str], task: Option<&str>, campaign: &str| {
        let mut c = Command::new("bash");
        c.arg(&path)
            .args(args)
            .env("AMB", "echo")
            .env("AMB_CAMPAIGN", campaign)
            .env("AMB_SWEEP_DIR", &out);
        c.env("SLURM_CPUS_PER_TASK", "4");
        match task {
            Some(t) => c.env("SLURM_ARRAY_TASK_ID", t),
            None => c.env_remove("SLURM_ARRAY_TASK_ID"),
        };
        let o = c.output().unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
        )
    };
    let run = |args: &[&str], task: Option<&str>| run_as(args, task, "sweep");
    // A drop campaign: the same shards, its own flags.
    let (ok, line) = run_as(&[], Some("5"), "drop");
    assert!(ok, "{line}");
    assert!(
        line.starts_with("drop --rig configs/rigs/seed001.toml")
            && line.contains(&format!(
                "--shard 5/{shards} --jobs 4 --campaign-out {}/shard-5.json",
                out.display()
            )),
        "{line}"
    );
    let (ok, line) = run(&[], Some("5"));
    assert!(ok, "{line}");
    let want = format!(
        "--shard 5/{shards} --jobs 4 --no-progress --out {}/shard-5.json",
        out.display()
    );
    assert!(
        line.starts_with("sweep --system rig --rig configs/rigs/seed001.toml")
            && line.contains(&want),
        "{line}"
    );
    let (ok, line) = run(&["merge"], None);
    assert!(ok, "{line}");
    let last = format!("{}/shard-{}.json --out", out.display(), shards - 1);
    assert!(
        line.starts_with("sweep merge ") && line.contains(&last),
        "{line}"
    );
    assert_eq!(line.matches("/shard-").count(), shards, "{line}");
    // Outside an array job it refuses.
    assert!(!run(&[], None).0);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn indexed_job_shard_count_equals_completions() {
    let (_, y) = cluster("sweep-job.yaml");
    let docs: Vec<&str> = y.split("\n---\n").collect();
    let job = docs
        .iter()
        .find(|d| d.contains("completionMode:"))
        .expect("an Indexed Job");
    assert_eq!(after(job, "completionMode:"), Some("Indexed"));
    assert_eq!(after(job, "kind:"), Some("Job"));
    let completions: usize = after(job, "completions:").unwrap().parse().unwrap();
    let parallelism: usize = after(job, "parallelism:").unwrap().parse().unwrap();
    assert!(parallelism >= 1 && parallelism <= completions);
    let count = |doc: &str| -> usize {
        let l: Vec<&str> = doc.lines().map(str::trim).collect();
        let i = l
            .iter()
            .position(|x| *x == "- name: AMB_SHARD_COUNT")
            .expect("env AMB_SHARD_COUNT");
        l[i + 1]
            .strip_prefix("value:")
            .expect("value: on the next line")
            .trim()
            .trim_matches('"')
            .parse()
            .unwrap()
    };
    assert_eq!(count(job), completions, "AMB_SHARD_COUNT vs completions");
    assert!(job.contains("--out /data/shard-${JOB_COMPLETION_INDEX}.json"));
    let merge = docs
        .iter()
        .find(|d| d.contains("sweep merge"))
        .expect("a merge Job");
    assert_eq!(count(merge), completions, "the merge Job's AMB_SHARD_COUNT");
    // Both Jobs mount the same claim.
    let claim = after(job, "claimName:").unwrap();
    assert_eq!(after(merge, "claimName:"), Some(claim));
    assert!(docs
        .iter()
        .any(|d| d.contains("kind: PersistentVolumeClaim") && after(d, "name:") == Some(claim)));
}
