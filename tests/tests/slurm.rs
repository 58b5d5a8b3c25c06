//! `hil/cluster/sweep.sbatch` on a real Slurm: `hil/slurm-node` starts a
//! one-node cluster (Debian's slurm-wlm and munge, installed by
//! `hil/install-deps`), the commands of hil/cluster/README.md's SLURM
//! section submit the array job and its dependent merge as they stand on
//! the page, and the merged file must equal the one-process run of the same
//! campaign byte for byte: the drop campaign of the script (`AMB_CAMPAIGN=drop`)
//! and a bifurcation sweep (`AMB_SWEEP_ARGS`; the script's own 261-point
//! sweep takes minutes).
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use amb_integration_tests::{bin_dir, root};

/// The longest a campaign may take on the cluster before the test gives up.
const CAMPAIGN_TIMEOUT: Duration = Duration::from_secs(900);

/// A small bifurcation sweep of the seed 001 rig (8 speeds, one per task).
const SWEEP_ARGS: &str = "--system rig --rig configs/rigs/seed001.toml \
    --ctrl configs/controllers/seed001.toml --param speed_rpm --from 1500 --to 8000 \
    --steps 8 --coord tdb1_x --transient 50 --samples 30 --lyapunov-intervals 50";

/// The running node; stopped when dropped (also when the test panics).
struct Node {
    dir: PathBuf,
    conf: String,
}

impl Node {
    fn up(dir: &Path) -> Node {
        let o = Command::new(root().join("hil/slurm-node"))
            .arg("up")
            .arg(dir)
            .output()
            .expect("run hil/slurm-node");
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "hil/slurm-node up failed: {}{}",
            out,
            String::from_utf8_lossy(&o.stderr)
        );
        let conf = out
            .lines()
            .find_map(|l| l.strip_prefix("export SLURM_CONF="))
            .unwrap_or_else(|| panic!("no `export SLURM_CONF=` in: {out}"))
            .to_string();
        Node {
            dir: dir.to_path_buf(),
            conf,
        }
    }

    /// A Slurm client command with this node's configuration.
    fn cmd(&self, prog: &str) -> Command {
        let mut c = Command::new(prog);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn log_tail(&self, name: &str) -> String {
        let text = std::fs::read_to_string(self.dir.join("log").join(name)).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(30)..].join("\n")
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        let _ = Command::new(root().join("hil/slurm-node"))
            .arg("down")
            .arg(&self.dir)
            .status();
    }
}

/// The lines of the `sh` block under "## SLURM" in hil/cluster/README.md,
/// without the `cargo` build (the test has the binaries) and comments.
fn readme_commands() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("hil/cluster/README.md")).unwrap();
    let section = text
        .split("\n## SLURM\n")
        .nth(1)
        .expect("hil/cluster/README.md has a \"## SLURM\" section");
    let block = section
        .split("```sh\n")
        .nth(1)
        .and_then(|b| b.split("\n```").next())
        .expect("a ```sh block in the SLURM section");
    block
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#') && !l.starts_with("cargo "))
        .map(String::from)
        .collect()
}

/// The `DROP=( ... )` arguments of the script.
fn script_drop_args() -> Vec<String> {
    let s = std::fs::read_to_string(root().join("hil/cluster/sweep.sbatch")).unwrap();
    let body = s
        .split("\nDROP=(")
        .nth(1)
        .and_then(|b| b.split(')').next())
        .expect("DROP=( ... ) in sweep.sbatch");
    body.split_whitespace().map(String::from).collect()
}

/// Submit one campaign as the README says, wait for the merge, and return
/// the merged file's bytes.
fn run_on_cluster(node: &Node, out: &Path, env: (&str, &str)) -> Vec<u8> {
    let amb = bin_dir().join("amb");
    let script: Vec<String> = readme_commands()
        .into_iter()
        .map(|l| {
            l.replace("$PWD/target/release/amb", amb.to_str().unwrap())
                .replace("/shared/sweeps/rho", out.to_str().unwrap())
        })
        .collect();
    assert!(
        script
            .iter()
            .any(|l| l.contains("sbatch --dependency=afterok:$jid --array=0")),
        "the README's SLURM commands submit a dependent merge of one task: {script:?}"
    );
    let o = node
        .cmd("bash")
        .arg("-c")
        .arg(format!("set -euo pipefail\n{}", script.join("\n")))
        .current_dir(root())
        .env(env.0, env.1)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "the README's commands failed: {stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let merge_job = stdout.trim().rsplit(' ').next().unwrap().to_string();
    println!("{}: submitted, merge job {merge_job}", env.1);
    let t0 = Instant::now();
    loop {
        let q = node
            .cmd("squeue")
            .args(["-h", "-o", "%i %T %r"])
            .output()
            .unwrap();
        let queue = String::from_utf8_lossy(&q.stdout).into_owned();
        if queue.trim().is_empty() {
            break;
        }
        let stuck = queue.contains("DependencyNeverSatisfied");
        if stuck || t0.elapsed() > CAMPAIGN_TIMEOUT {
            let _ = node.cmd("scancel").arg("--user=root").status();
            let logs: Vec<String> = std::fs::read_dir(out)
                .map(|d| {
                    d.filter_map(|e| e.ok())
                        .filter(|e| e.file_name().to_string_lossy().ends_with(".log"))
                        .map(|e| {
                            format!(
                                "--- {}\n{}",
                                e.path().display(),
                                std::fs::read_to_string(e.path()).unwrap_or_default()
                            )
                        })
                        .collect()
                })
                .unwrap_or_default();
            panic!(
                "{} after {:.0} s: the queue is\n{queue}\n{}\nslurmctld:\n{}",
                if stuck { "a task failed" } else { "timed out" },
                t0.elapsed().as_secs_f64(),
                logs.join("\n"),
                node.log_tail("slurmctld.log")
            );
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    println!(
        "{}: 8 tasks and the merge done in {:.1} s",
        env.1,
        t0.elapsed().as_secs_f64()
    );
    // One log per array task and one of the merge, where it was submitted.
    let logs = std::fs::read_dir(out)
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            let n = n.to_string_lossy();
            n.starts_with("amb-sweep-") && n.ends_with(".log")
        })
        .count();
    assert_eq!(logs, 9, "8 task logs and the merge's in {}", out.display());
    let merged = out.join("sweep.json");
    std::fs::read(&merged).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; merge log: {}",
            merged.display(),
            std::fs::read_to_string(out.join(format!("amb-sweep-{merge_job}_0.log")))
                .unwrap_or_default()
        )
    })
}

/// The same campaign in one process, without shards.
fn run_locally(args: &[String], out_flag: &str, file: &Path) -> Vec<u8> {
    let o = Command::new(bin_dir().join("amb"))
        .args(args)
        .arg(out_flag)
        .arg(file)
        .current_dir(root())
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "amb {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read(file).unwrap()
}

#[test]
fn sweep_sbatch_on_a_one_node_slurm_merges_to_the_local_run() {
    let work = std::env::temp_dir().join(format!("amb-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    let node = Node::up(&work.join("node"));

    // The script's drop campaign.
    let out = work.join("drop");
    let cluster = run_on_cluster(&node, &out, ("AMB_CAMPAIGN", "drop"));
    let mut args = vec!["drop".to_string()];
    args.extend(script_drop_args());
    let local = run_locally(&args, "--campaign-out", &work.join("drop-local.json"));
    assert!(
        cluster == local,
        "the merged drop campaign ({} bytes) differs from the one-process run ({} bytes)",
        cluster.len(),
        local.len()
    );
    assert!(
        out.join("whirl-map.png").exists(),
        "the merge drew the whirl map"
    );
    println!(
        "drop campaign: merged file == one-process run, {} bytes",
        local.len()
    );

    // A bifurcation sweep, given to the script in AMB_SWEEP_ARGS.
    let out = work.join("sweep");
    let cluster = run_on_cluster(&node, &out, ("AMB_SWEEP_ARGS", SWEEP_ARGS));
    let mut args = vec!["sweep".to_string(), "--no-progress".to_string()];
    args.extend(SWEEP_ARGS.split_whitespace().map(String::from));
    let local = run_locally(&args, "--out", &work.join("sweep-local.json"));
    assert!(
        cluster == local,
        "the merged sweep ({} bytes) differs from the one-process run ({} bytes)",
        cluster.len(),
        local.len()
    );
    let plots = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            let n = n.to_string_lossy();
            n.starts_with("bifurcation-") && n.ends_with(".png")
        })
        .count();
    assert!(plots > 0, "the merge drew the bifurcation diagram");
    println!(
        "sweep: merged file == one-process run, {} bytes",
        local.len()
    );

    drop(node);
    let _ = std::fs::remove_dir_all(&work);
}
